# @package _global_
# Fixed controllers evaluated exactly as the learner is, learning nothing: the supplied
# controller (the report's teacher) and the scripted one that heads for the target, seeds 0-19.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      agent: controller
      agent.controller: supplied,scripted
      seed: range(0,20)
