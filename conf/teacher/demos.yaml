# Phase one's controller (docs/design.md §6.2): replays recorded demonstrations. Set teacher.path to a
# file (corridor-rl drive --out FILE, corridor-rl demos record --out FILE) or a folder of them.
defaults:
  - base_teacher
  - _self_

name: demos
