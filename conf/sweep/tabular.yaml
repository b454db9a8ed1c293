# @package _global_
# The plain baseline: tabular Q-learning over a grid of (d, w, θ) through the report's schedule
# and teacher, at two grid sizes, seeds 0-19.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      agent: tabular
      agent.bins_d: 8,16
      seed: range(0,20)
