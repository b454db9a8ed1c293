# @package _global_
# The direction preset (conf/experiment/direction.yaml, chosen on seeds 0-19) on seeds 20-39, which the
# search never saw.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: direction
      seed: range(20,40)
