# Tabular Q-learning over a uniform grid of (d, w, θ): the plain baseline (corridor_rl/learn/tabular.py).
# Keys and defaults: TabularConfig (alpha, gamma, bins_d, bins_w, bins_theta, q_init).
defaults:
  - base_tabular
  - _self_
