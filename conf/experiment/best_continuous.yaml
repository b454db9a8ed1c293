# @package _global_
# The best continuous-action learner found: the tuned continuous preset (agent.alpha=1.0).
# Neither learning-rule option of issue 18 takes real actions (afterstates and the direction
# input look ahead over or input the 12 lattice turns), so nothing beat it (docs/study.md
# section 9); reported on seeds 20-39 by the continuous_study sweep.
defaults:
  - tuned_continuous
