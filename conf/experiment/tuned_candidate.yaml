# @package _global_
# Written by `corridor-rl tune tune=default`:
# trial 6 of study 'default' (sqlite:///outputs/tune/default/study.db), the best of
# 7 complete trials (33 pruned) on seeds 0-19:
# score 1.3789 = median final steps / optimum + 0.1 per seed
# missing the goal after the middle of training.
agent:
  alpha: 0.974
  gamma: 0.95
  bandwidth: 0.0585
  kappa: 0.020397964170053736
  min_points: 8
policy:
  epsilon: 0.102
schedule:
  phase1_rounds: 40
  phase2_rounds: 40
