# @package _global_
# The teacher question asked of the peers (docs/design.md §8): peers_dqn's budget and settings
# with no supplied controller, all rounds under the peer's own control from an empty buffer
# (schedule.phase1_rounds=0). Needs the `peers` extra (`make peers`).
defaults:
  - peers_dqn
  - _self_
hydra:
  sweeper:
    params:
      seed: range(0,5)
schedule:
  phase1_rounds: 0
  phase2_rounds: 1000
