# @package _global_
# The plain baseline: tabular Q-learning over a grid of (d, w, θ) through the report's schedule
# and teacher, at three grid sizes (4, 8 or 16 bins of d), seeds 0-19.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      agent: tabular
      agent.bins_d: 4,8,16
      seed: range(0,20)
