# The search behind conf/experiment/tuned_continuous.yaml: continuous actions (env.actions=
# continuous) over the grid that preset was chosen from (alpha, epsilon, min_points, bandwidth
# and 30 or 50 supplied rounds of 80), on seeds 0-19; the preset is reported on 20-39.
#
#   corridor-rl tune tune=continuous
defaults:
  - base_tune
  - _self_

trials: 40
stages: [4, 10, 20]
first_seed: 0
seed: 2026
baseline: true  # the report's settings with continuous actions are trial 0
timeout_s: 1200  # at a small alpha some seeds turn on the spot to the step limit, for minutes
overrides: [env.actions=continuous]
space:
  agent.alpha: {type: categorical, choices: [0.2, 0.5, 0.8, 1.0]}
  policy.epsilon: {type: categorical, choices: [0.05, 0.1, 0.3]}
  agent.min_points: {type: categorical, choices: [5, 15]}
  agent.bandwidth: {type: categorical, choices: [0.06, 0.08]}
  schedule:
    type: categorical
    choices:
      - {phase1_rounds: 30, phase2_rounds: 50}
      - {phase1_rounds: 50, phase2_rounds: 30}
