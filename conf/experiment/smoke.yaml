# @package _global_
# A run of a second or two for CI and quick checks: a few rounds of each phase, short episodes.
# Quiet, for scripts and tests: add progress=true for the bar and the closing line.
schedule:
  phase1_rounds: 4
  phase2_rounds: 4
env:
  max_steps: 300
eval:
  every: 2
  episodes: 2
progress: false
