# @package _global_
# Safe approximation on and off: the hull test (agent.ivh) and the Q bounds (agent.q_bounds),
# each combination over seeds 0 to 19 (80 jobs; the study's first claim).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      agent.ivh: true,false
      agent.q_bounds: true,false
      seed: range(0,20)
