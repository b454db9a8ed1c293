# @package _global_
# No supplied controller: all 80 rounds under learned (epsilon-greedy) control from an empty
# training set, to measure how much the supplied controller shortens learning [report, 4].
schedule:
  phase1_rounds: 0
  phase2_rounds: 80
