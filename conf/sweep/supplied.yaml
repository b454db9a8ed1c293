# @package _global_
# With the supplied controller (the report's 30 + 50 rounds) and without it (80 rounds of learned
# control), over seeds 0 to 9 (20 jobs).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: report,no_supplied
      seed: range(0,10)
