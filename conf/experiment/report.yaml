# @package _global_
# The report's setup: 30 rounds of supplied control, 50 of learned control (the defaults, spelled
# out so that a run's overrides name it).
schedule:
  phase1_rounds: 30
  phase2_rounds: 50
eval:
  every: 5
  episodes: 5
  noise: 0.05
agent:
  alpha: 0.2
  gamma: 0.99
  bandwidth: 0.06
