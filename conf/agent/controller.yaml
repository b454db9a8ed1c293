# A fixed controller evaluated exactly as a learner is, learning nothing
# (corridor_rl/learn/controllers.py): agent.controller=supplied (the report's teacher) or scripted
# (heads for the target).
defaults:
  - base_controller
  - _self_
