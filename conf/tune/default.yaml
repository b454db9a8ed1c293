# The search behind conf/experiment/tuned.yaml (it replaces scripts/tune.py, with the same
# space and budget): HEDGER's settings, the exploration rate and the phase split of the default
# experiment (80 rounds in all), searched on seeds 0-19 only (the preset is reported on 20-39).
# 40 trials, the report's settings first and the previous search's preset (scripts/tune.py's
# best, the tuned.yaml of before) second, so that a setting must beat it on seeds 0-19 to replace
# it; the rest drawn by TPE. Each trial runs 4 seeds, then 10, then 20, and successive halving
# keeps the best third at each stage (scripts/tune.py kept 12 of 40, then 4 of 12).
#
#   corridor-rl tune tune=default      # then copy outputs/tune/default/best.yaml
defaults:
  - base_tune
  - _self_

trials: 40
stages: [4, 10, 20]
first_seed: 0
seed: 2026
baseline: true  # the report's settings (the config defaults) are trial 0
enqueue:  # trial 1: scripts/tune.py's best of 40 random candidates (seed 2026)
  - agent.alpha: 0.929
    agent.gamma: 0.99
    agent.bandwidth: 0.0562
    agent.kappa: 0.0062
    agent.min_points: 6
    policy.epsilon: 0.014
    schedule: {phase1_rounds: 20, phase2_rounds: 60}
timeout_s: 600  # a working learner's 20 seeds take 30-60 s; a lost one runs to the step limit
space:
  agent.alpha: {type: float, low: 0.4, high: 1.0, step: 0.001}
  agent.gamma: {type: categorical, choices: [0.95, 0.97, 0.98, 0.99, 0.995]}
  agent.bandwidth: {type: float, low: 0.045, high: 0.08, step: 0.0001}
  agent.kappa: {type: float, low: 0.003, high: 0.03, log: true}
  agent.min_points: {type: categorical, choices: [5, 6, 8]}
  policy.epsilon: {type: float, low: 0.0, high: 0.12, step: 0.001}
  schedule:
    type: categorical
    choices:
      - {phase1_rounds: 10, phase2_rounds: 70}
      - {phase1_rounds: 20, phase2_rounds: 60}
      - {phase1_rounds: 30, phase2_rounds: 50}
      - {phase1_rounds: 40, phase2_rounds: 40}
