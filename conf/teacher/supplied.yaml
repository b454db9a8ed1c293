# Phase one's controller (docs/design.md §6.2): the report's random forward controller.
defaults:
  - base_teacher
  - _self_

name: supplied
