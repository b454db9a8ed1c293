# @package _global_
# The study's peers (docs/design.md §8): Stable-Baselines3's SAC on real actions through the same
# experiment, the supplied teacher for 30 rounds, then up to 1,000 rounds in all: the run stops
# at the first evaluation from round 80 on within 1.5× the optimum, or once training has taken
# 40,000 environment steps (each costs a gradient step, 30-60 ms on this loaded machine). Its
# first 80 rounds are the 80-round row. Needs the `peers` extra (`make peers`).
defaults:
  - override /agent: sac
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: range(0,10)
env:
  actions: continuous
schedule:
  phase2_rounds: 970
  stop_within: 1.5
  stop_after: 80
  max_env_steps: 40000
