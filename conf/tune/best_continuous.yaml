# The search behind conf/experiment/best_continuous.yaml: HEDGER over afterstates with real
# actions (agent.values=afterstate env.actions=continuous, docs/design.md §6.6) with a bandwidth
# per input (§3.2: [h_d, h_w], along and across the corridor), over the space of the afterstate
# search (conf/tune/best.yaml), on seeds 0-19 only (the preset is reported on seeds 20-39,
# `corridor-rl train +sweep=best_continuous`). Trial 0 is the afterstate preset of before with
# real actions (α 0.9, one h of 0.04), trial 1 the discrete search's best (conf/experiment/
# best.yaml), whose h_w sat near the top of that search's range, so h_w goes up to 0.2 here.
# 30 trials of 4, 10, then 20 seeds: a run costs about five default runs.
#
#   corridor-rl tune tune=best_continuous      # then copy outputs/tune/best_continuous/best.yaml
defaults:
  - best
  - _self_

trials: 30
timeout_s: 1800
overrides:
  - agent.values=afterstate
  - env.actions=continuous
  - agent.alpha=0.9
  - agent.bandwidth=[0.04,0.04]
enqueue:  # trial 1: conf/experiment/best.yaml's settings
  - agent.alpha: 0.78
    agent.gamma: 0.97
    agent.bandwidth.0: 0.028
    agent.bandwidth.1: 0.117
    agent.kappa: 0.007980555637874028
    agent.min_points: 6
    policy.epsilon: 0.085
    schedule: {phase1_rounds: 30, phase2_rounds: 50}
space:
  agent.bandwidth.1: {type: float, low: 0.04, high: 0.2, step: 0.001}  # h_w, across
