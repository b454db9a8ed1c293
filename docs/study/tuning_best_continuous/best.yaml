# @package _global_
# Written by `corridor-rl tune tune=best_continuous tune.out=/work/main/outputs/tune/best_continuous tune.jobs=2`:
# trial 22 of study 'best_continuous' in
# sqlite:////work/main/outputs/tune/best_continuous/study.db, the best of 5 complete trials
# (25 pruned) on seeds 0-19:
# score 1.0610 = median final steps / optimum + 0.1 per seed
# missing the goal after the middle of training.
agent:
  values: afterstate
  alpha: 0.69
  bandwidth:
  - 0.047
  - 0.184
  gamma: 0.995
  kappa: 0.016275599213457767
  min_points: 8
env:
  actions: continuous
policy:
  epsilon: 0.113
schedule:
  phase1_rounds: 40
  phase2_rounds: 40
