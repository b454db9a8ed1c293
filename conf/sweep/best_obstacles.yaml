# @package _global_
# The best preset (conf/experiment/best.yaml) on the obstacle tasks, the pillar and the slalom,
# seeds 20-39 (40 jobs).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: best
      env: pillar,slalom
      seed: range(20,40)
