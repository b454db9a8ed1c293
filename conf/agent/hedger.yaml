# HEDGER (docs/design.md §3). Every key and its default: corridor_rl/learn/config.py, HedgerConfig.
# index: grid (fast) or brute (the reference).
defaults:
  - base_hedger
  - _self_
