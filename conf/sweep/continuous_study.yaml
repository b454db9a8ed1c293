# @package _global_
# The study's continuous-against-discrete section: the report's settings with discrete actions
# against the tuned continuous preset, seeds 20-39 (40 jobs, about a minute). The report's
# settings with continuous actions (`+sweep=continuous`) are left out: most of those seeds get
# stuck turning on the spot and run for minutes each.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: report,tuned_continuous
      seed: range(20,40)
