# @package _global_
# The teacher question asked of the best learner (conf/experiment/best.yaml): all 80 rounds under
# its own control from an empty training set (schedule.phase1_rounds=0), in the empty corridor
# and on the pillar, seeds 20-24, with the 500-step cut-off of the phases sweep (a learner from
# scratch wanders for most of 2,000 steps). Five seeds a task: a run that never finds the goal
# keeps every one of its 40,000 steps and costs about 220 CPU s, 45 default runs.
env:
  max_steps: 500
schedule:
  phase1_rounds: 0
  phase2_rounds: 80
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +experiment: best
      env: default,pillar
      seed: range(20,25)
