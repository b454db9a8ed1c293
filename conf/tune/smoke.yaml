# A search of a few seconds for tests and quick checks: the smoke experiment, 3 trials of 2
# seeds (1, then 2).
#
#   corridor-rl tune tune=smoke tune.out=/tmp/tune-smoke
defaults:
  - base_tune
  - _self_

trials: 3
stages: [1, 2]
first_seed: 0
seed: 0
sampler: random
jobs: 1
timeout_s: 120
overrides: [+experiment=smoke]
space:
  agent.alpha: {type: float, low: 0.2, high: 1.0}
  agent.kappa: {type: float, low: 0.005, high: 0.03, log: true}
  agent.min_points: {type: int, low: 5, high: 8}
  policy.epsilon: {type: categorical, choices: [0.0, 0.1]}
