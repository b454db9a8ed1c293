# The corridor and the robot (docs/design.md §1), in pixels.
# Every key and its default: corridor_rl/sim/config.py (EnvConfig); set only what differs here.
defaults:
  - base_env
  - _self_
