# The search behind conf/experiment/best_continuous.yaml: HEDGER over afterstates with real
# actions (agent.values=afterstate env.actions=continuous, docs/design.md §6.6) with a bandwidth
# per input (§3.2: [h_d, h_w], along and across the corridor), over the space of the afterstate
# search (conf/tune/best.yaml), on seeds 0-19 only (the preset is reported on seeds 20-39,
# `corridor-rl train +sweep=best_continuous`). Trial 0 is the afterstate preset of before with
# real actions (α 0.9, one h of 0.04). 30 trials of 4, 10, then 20 seeds: a run costs about five
# default runs.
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
