# Supplied control for phase1_rounds rounds, then learned control (docs/design.md §4).
# Every key and its default: corridor_rl/run/config.py (schedule); set only what differs here.
defaults:
  - base_schedule
  - _self_
