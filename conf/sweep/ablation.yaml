# @package _global_
# Safe approximation on and off: the hull test (agent.ivh) and the Q bounds (agent.q_bounds),
# each combination over seeds 0 to 19 (80 jobs; the study's first claim). Episodes are cut off
# after 500 steps instead of 2,000: a learner without the hull never reaches the goal, and its
# 2,000-step episodes grow a training set of 90,000 points that cost 7 minutes a run.
env:
  max_steps: 500
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      agent.ivh: true,false
      agent.q_bounds: true,false
      seed: range(0,20)
