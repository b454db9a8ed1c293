# @package _global_
# The tuned obstacle settings (experiment/tuned_obstacles.yaml), but all 80 rounds under learned
# control from an empty training set: what the supplied controller is worth on these tasks.
defaults:
  - tuned_obstacles
  - _self_

schedule:
  phase1_rounds: 0
  phase2_rounds: 80
