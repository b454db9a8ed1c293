# HEDGER (SPEC.md section 3). index: grid (fast) or brute (the reference).
defaults:
  - base_hedger
  - _self_

alpha: 0.2
gamma: 0.99
bandwidth: 0.06
kappa: 0.01
min_points: 5
q_default: 0.0
rcond: 1.0e-10
ivh: true
q_bounds: true
index: grid
