# The search behind conf/experiment/tuned_obstacles.yaml (it replaces scripts/obstacles_search.py):
# one setting for both obstacle tasks, scored by the mean over env=pillar and env=slalom of each
# task's score, over the values that search tried (bandwidth 0.04 and 0.08, gamma 0.9 and 0.95,
# epsilon 0.02, alpha 0.5 and 0.8, beside the report's), 5 seeds then 20 (seeds 0-19).
#
#   corridor-rl tune tune=obstacles
defaults:
  - base_tune
  - _self_

trials: 24
stages: [5, 20]
first_seed: 0
seed: 2026
baseline: true  # the report's settings are trial 0
timeout_s: 3600  # a learner stuck against an obstacle piles up points and slows to minutes a run
tasks:
  pillar: [env=pillar]
  slalom: [env=slalom]
space:
  agent.alpha: {type: categorical, choices: [0.2, 0.5, 0.8]}
  agent.bandwidth: {type: categorical, choices: [0.04, 0.06, 0.08]}
  agent.gamma: {type: categorical, choices: [0.9, 0.95, 0.99]}
  policy.epsilon: {type: categorical, choices: [0.02, 0.1]}
