# One pillar of radius 50 in the middle of the corridor, at y = 400: it blocks the straight line,
# so the robot must swerve round it (docs/design.md §6.3). Optimum: 72 steps (715.0 px).
defaults:
  - base_env
  - _self_

obstacles:
  - [150.0, 400.0, 50.0]
