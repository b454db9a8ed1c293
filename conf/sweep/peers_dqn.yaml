# @package _global_
# The study's peers (docs/design.md §8): Stable-Baselines3's DQN through the same experiment,
# the supplied teacher for 30 rounds, then up to 1,000 rounds in all: the run stops at the first
# evaluation from round 80 on within 1.5× the optimum, or once training has taken 100,000
# environment steps (cost: a failed round takes 2,000). Its first 80 rounds are the 80-round row
# (nothing in them depends on the budget). Needs the `peers` extra (`make peers`).
defaults:
  - override /agent: dqn
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: range(0,10)
schedule:
  phase2_rounds: 970
  stop_within: 1.5
  stop_after: 80
  max_env_steps: 100000
