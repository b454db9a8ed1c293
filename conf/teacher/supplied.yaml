# Phase one's controller (SPEC.md 6.2): the report's random forward controller.
name: supplied
path: null
