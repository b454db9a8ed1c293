# @package _global_
# Discrete against continuous actions at the report's settings, and the tuned continuous preset,
# over seeds 20 to 39 (unseen by the tuning, which used seeds 0 to 19): 60 jobs.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: report,continuous,tuned_continuous
      seed: range(20,40)
