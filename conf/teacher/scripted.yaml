# Phase one's controller (docs/design.md §6.2): heads for the middle of the far end, with bump avoidance.
defaults:
  - base_teacher
  - _self_

name: scripted
