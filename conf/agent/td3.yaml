# Stable-Baselines3's TD3, a peer on real actions: use with env.actions=continuous
# (docs/design.md §8; corridor_rl/learn/peers.py). Needs the `peers` extra: `make peers`.
# Every key and its default (SB3's): corridor_rl/learn/config.py, TD3Config.
defaults:
  - base_td3
  - _self_
