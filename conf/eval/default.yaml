# Evaluate before training and after every `every` rounds (docs/design.md §4).
# Every key and its default: corridor_rl/run/config.py (eval); set only what differs here.
defaults:
  - base_eval
  - _self_
