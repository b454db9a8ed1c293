# @package _global_
# Continuous actions (docs/design.md §6.1) at the report's settings except the learning rate: alpha = 1,
# so that each new point takes its full target r + gamma*q' and the goal's value spreads back
# along the paths within the 80 rounds. Chosen on seeds 0-19 among alpha in {0.2, 0.5, 0.8, 1},
# epsilon in {0.05, 0.1, 0.3}, min_points in {5, 15}, bandwidth in {0.06, 0.08} and 30 or 50
# supplied rounds (docs/continuous.md), the grid `corridor-rl tune tune=continuous` searches
# (conf/tune/continuous.yaml); reported on seeds 20-39.
env:
  actions: continuous
agent:
  alpha: 1.0
