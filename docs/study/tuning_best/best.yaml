# @package _global_
# Written by `corridor-rl tune tune=best tune.out=/work/main/outputs/tune/best tune.jobs=2`:
# trial 22 of study 'best' in
# sqlite:////work/main/outputs/tune/best/study.db, the best of 10 complete trials
# (30 pruned) on seeds 0-19:
# score 1.0822 = median final steps / optimum + 0.1 per seed
# missing the goal after the middle of training.
agent:
  values: afterstate
  alpha: 0.78
  bandwidth:
  - 0.028
  - 0.117
  gamma: 0.97
  kappa: 0.007980555637874028
  min_points: 6
policy:
  epsilon: 0.085
schedule:
  phase1_rounds: 30
  phase2_rounds: 50
