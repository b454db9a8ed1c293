# Learned control in phase two: epsilon-greedy (docs/design.md §2).
# Every key and its default: corridor_rl/run/config.py (policy); set only what differs here.
defaults:
  - base_policy
  - _self_
