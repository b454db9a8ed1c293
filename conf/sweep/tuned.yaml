# @package _global_
# The tuned preset (conf/experiment/tuned.yaml, written by `corridor-rl tune tune=default` from
# seeds 0-19) on seeds 20-39, which the search never saw.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: tuned
      seed: range(20,40)
