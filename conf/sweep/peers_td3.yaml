# @package _global_
# The study's third peer (docs/design.md §8, docs/peers.md): Stable-Baselines3's TD3 with SB3's
# defaults on real actions, peers_sac's budget and settings otherwise (seeds 0-9). Not in
# scripts/study.yaml's peers yet: add it there once its seeds are worth the machine's time.
# Needs the `peers` extra (`make peers`).
defaults:
  - peers_sac
  - override /agent: td3
  - _self_
