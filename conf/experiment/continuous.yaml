# @package _global_
# The report's setup (30 + 50 rounds, its learning and evaluation settings) with continuous
# actions: u in [-1, 1], turn by pi*u, HEDGER's greedy action from the lattice then Brent's
# bounded method (docs/design.md §6.1). Compare with +experiment=report (discrete, 12 actions).
env:
  actions: continuous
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
