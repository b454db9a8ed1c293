# @package _global_
# The best preset with real actions (conf/experiment/best_continuous.yaml, chosen on seeds 0-19)
# on seeds 20-39, which its search never saw.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: best_continuous
      seed: range(20,40)
