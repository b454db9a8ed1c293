# @package _global_
# Two-phase learning: 0, 10, 30 (the report's) or 50 of the 80 rounds under supplied control,
# the rest learned, over seeds 0 to 19 (80 jobs; the study's second claim). Episodes are cut off
# after 500 steps instead of 2,000: a learner from scratch wanders for most of its 2,000 steps
# and costs minutes a run.
env:
  max_steps: 500
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      schedule: "{phase1_rounds:0,phase2_rounds:80},{phase1_rounds:10,phase2_rounds:70},\
        {phase1_rounds:30,phase2_rounds:50},{phase1_rounds:50,phase2_rounds:30}"
      seed: range(0,20)
