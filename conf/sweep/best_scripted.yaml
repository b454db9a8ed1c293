# @package _global_
# The best preset (conf/experiment/best.yaml) with the scripted controller teaching phase one,
# seeds 20-39.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: best
      teacher: scripted
      seed: range(20,40)
