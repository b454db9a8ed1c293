# @package _global_
# The obstacle study (SPEC.md 6.3): pillar and slalom, the report's settings and the tuned ones,
# each two-phase (30 + 50 rounds) and from scratch (0 + 80), over seeds 20 to 39 (160 jobs; the
# tuned settings were searched on seeds 0 to 19).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      env: pillar,slalom
      +experiment: report,no_supplied,tuned_obstacles,tuned_obstacles_scratch
      seed: range(20,40)
