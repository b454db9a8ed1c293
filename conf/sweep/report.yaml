# @package _global_
# The report's settings (the defaults) over seeds 0 to 19: the study's reference row.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: range(0,20)
