# Evaluate before training and after every `every` rounds (SPEC.md section 4).
# Every key and its default: corridor_rl/config.py (eval); set only what differs here.
defaults:
  - base_eval
  - _self_
