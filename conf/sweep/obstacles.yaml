# @package _global_
# The obstacle study (docs/design.md §6.3): pillar and slalom, the report's settings and the tuned ones,
# two-phase (30 + 50 rounds), over seeds 20 to 39 (80 jobs, a few minutes; the tuned settings
# were searched on seeds 0 to 19). Learning from scratch is in sweep/obstacles_scratch.yaml.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      env: pillar,slalom
      +experiment: report,tuned_obstacles
      seed: range(20,40)
