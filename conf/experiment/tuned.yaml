# @package _global_
# The best settings of the study's search (scripts/tune.py: 40 candidates by successive halving
# on seeds 0-19; docs/study.md section 4). The same algorithm and evaluation as the report's;
# report it on seeds 20-39 with `corridor-rl train +sweep=tuned`.
agent:
  alpha: 0.929
  gamma: 0.99
  bandwidth: 0.0562
  kappa: 0.0062
  min_points: 6
policy:
  epsilon: 0.014
schedule:
  phase1_rounds: 20
  phase2_rounds: 60
