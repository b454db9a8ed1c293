# Stable-Baselines3's DQN, a peer (docs/design.md §8; corridor_rl/learn/peers.py). Needs the
# `peers` extra: `make peers`. Every key and its default, and where they depart from RL Zoo's:
# corridor_rl/learn/config.py, DQNConfig.
defaults:
  - base_dqn
  - _self_
