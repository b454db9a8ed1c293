# @package _global_
# Written by `corridor-rl tune tune=default`:
# trial 1 (queued: tune.baseline or tune.enqueue) of study 'default' in
# sqlite:///outputs/tune/default/study.db, the best of 1 complete trial
# (39 pruned) on seeds 0-19:
# score 1.3423 = median final steps / optimum + 0.1 per seed
# missing the goal after the middle of training.
# The previous search's best (scripts/tune.py, 40 random candidates), queued as trial 1 and
# not beaten. The same algorithm and evaluation as the report's; report it on seeds 20-39 with
# `corridor-rl train +sweep=tuned` (docs/study.md section 4).
agent:
  alpha: 0.929
  gamma: 0.99
  bandwidth: 0.0562
  kappa: 0.0062
  min_points: 6
policy:
  epsilon: 0.014
schedule:
  phase1_rounds: 20
  phase2_rounds: 60
