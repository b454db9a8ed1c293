# @package _global_
# Slow (hours on one core): the obstacle tasks learned from scratch, all 80 rounds under learned
# control (the report's settings and the tuned ones), over seeds 20 to 39 (80 jobs). A scratch
# run collects about 150,000 training points and takes minutes; a learner stuck against an
# obstacle can take ten. Compare with sweep/obstacles.yaml, the two-phase half.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      env: pillar,slalom
      +experiment: no_supplied,tuned_obstacles_scratch
      seed: range(20,40)
