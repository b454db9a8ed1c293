# @package _global_
# The best preset (conf/experiment/best.yaml, chosen on seeds 0-19) on seeds 20-39, which the
# search never saw.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: best
      seed: range(20,40)
