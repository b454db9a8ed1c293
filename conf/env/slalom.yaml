# Two buttresses of radius 100 from opposite walls, at (60, 300) and (240, 550). Each reaches
# past the centre line, so neither the straight line nor a robot hugging a wall gets through: it
# must weave right, then left (docs/design.md §6.3).
defaults:
  - base_env
  - _self_

obstacles:
  - [60.0, 300.0, 100.0]
  - [240.0, 550.0, 100.0]
