# @package _global_
# HEDGER with the direction of motion as its action input (agent.action_input=direction,
# docs/design.md §6.5) at the settings the learning-rule lab found best on seeds 0-19 (median
# 1.10× the optimum, but worst seed 1.76× and failed late evaluations): the tuned preset's α, κ,
# k, ε and phase split with a narrow bandwidth h = 0.03 (about 11° of turn).
agent:
  action_input: direction
  alpha: 0.929
  bandwidth: 0.03
  kappa: 0.0062
  min_points: 6
policy:
  epsilon: 0.014
schedule:
  phase1_rounds: 20
  phase2_rounds: 60
