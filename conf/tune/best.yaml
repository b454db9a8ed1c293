# The search behind conf/experiment/best.yaml: HEDGER over afterstates (agent.values=afterstate,
# docs/design.md §6.4) with a bandwidth per input (§3.2: [h_d, h_w], along and across the
# corridor), its learning settings, the exploration rate and the phase split (80 rounds in all),
# on seeds 0-19 only (the preset is reported on seeds 20-39, `corridor-rl train +sweep=best`).
# Trial 0 is the previous preset (α 0.9, one h of 0.04 for both inputs, the report's settings
# otherwise), so a setting must beat it on seeds 0-19 to replace it; the rest drawn by TPE. Each
# trial runs 4 seeds, then 10, then 20; successive halving keeps the best third at each stage.
#
#   corridor-rl tune tune=best      # then copy outputs/tune/best/best.yaml
defaults:
  - base_tune
  - _self_

trials: 40
stages: [4, 10, 20]
first_seed: 0
seed: 2026
baseline: true  # the overrides below (the previous preset) are trial 0
timeout_s: 900  # a working learner's 20 seeds take about a minute; a lost one runs to the limit
overrides: [agent.values=afterstate, agent.alpha=0.9, "agent.bandwidth=[0.04,0.04]"]
space:
  agent.alpha: {type: float, low: 0.5, high: 1.0, step: 0.01}
  agent.gamma: {type: categorical, choices: [0.97, 0.98, 0.99, 0.995]}
  agent.bandwidth.0: {type: float, low: 0.02, high: 0.08, step: 0.001}  # h_d, along
  agent.bandwidth.1: {type: float, low: 0.02, high: 0.12, step: 0.001}  # h_w, across
  agent.kappa: {type: float, low: 0.003, high: 0.03, log: true}
  agent.min_points: {type: categorical, choices: [5, 6, 8]}
  policy.epsilon: {type: float, low: 0.0, high: 0.12, step: 0.001}
  schedule:
    type: categorical
    choices:
      - {phase1_rounds: 20, phase2_rounds: 60}
      - {phase1_rounds: 30, phase2_rounds: 50}
      - {phase1_rounds: 40, phase2_rounds: 40}
