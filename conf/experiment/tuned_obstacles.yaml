# @package _global_
# Tuned for the obstacle tasks (env=pillar, env=slalom): the report's setup with a larger
# learning rate. Found by the former scripts/obstacles_search.py on seeds 0-19 (one factor at a
# time on seeds 0-4: bandwidth 0.04 and 0.08, gamma 0.9 and 0.95, epsilon 0.02, alpha 0.5, and
# pairs; the best two on seeds 0-19), whose space `corridor-rl tune tune=obstacles` searches
# (conf/tune/obstacles.yaml); reported on seeds 20-39 (conf/sweep/obstacles.yaml).
schedule:
  phase1_rounds: 30
  phase2_rounds: 50
agent:
  alpha: 0.5
