# @package _global_
# Phase one's teacher (docs/design.md §6.2): the report's supplied controller, the scripted one, and
# recorded demonstrations, over seeds 0 to 19 (60 jobs). The demonstrations are by the scripted
# controller with noise 0.2, not by a person; make them (or your own) first with
#   corridor-rl demos record --teacher scripted --noise 0.2 --episodes 30 --seed 0 \
#       --out demos/scripted-noise0.2.npz
# and point teacher.path elsewhere to use others (teacher.path is read only by teacher=demos).
teacher:
  path: demos/scripted-noise0.2.npz
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      teacher: supplied,scripted,demos
      seed: range(0,20)
