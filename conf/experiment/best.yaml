# @package _global_
# The best learner of the study's search for issue 18 (docs/study.md section 9): HEDGER over
# afterstates (agent.values=afterstate, docs/design.md §6.4) with α = 0.9 and h = 0.04, the
# report's settings otherwise. Chosen on seeds 0-19 among α in {0.5, 0.7, 0.9} × h in
# {0.04, 0.05, 0.06} (median 1.18× the optimum, worst seed 1.32×); reported on seeds 20-39 with
# `corridor-rl train +sweep=best`.
agent:
  values: afterstate
  alpha: 0.9
  bandwidth: 0.04
