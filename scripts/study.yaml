# The study (docs/study.md, `make study`): its sweeps in the order they start, what each is, and
# the sections that read them. scripts/study.py reads this file; a sweep's own settings are
# conf/sweep/NAME.yaml, and its words are scripts/study.md.j2.
command: corridor-rl train +sweep={name} hydra.sweep.dir=outputs/study/{name}
plot: corridor-rl plot outputs/study/{name} --out docs/study/{name}
tune: corridor-rl tune tune=default  # the search behind conf/experiment/tuned.yaml

sweeps:  # `make study`, the costliest first (two run at a time: scripts/study_runs.py)
  best_scratch: the best learner without a teacher
  obstacles: the obstacle tasks
  report: the report's settings
  phases: phase splits
  ablation: safe approximation on and off
  tuned: the tuned preset on unseen seeds
  direction: the direction-input learner on unseen seeds
  best_obstacles: the best learner on the obstacle tasks
  best_continuous: the best learner with real actions on unseen seeds
  continuous_study: continuous actions against discrete
  best: the best learner on unseen seeds
  controllers: fixed controllers
  teachers: phase one's teachers
  best_scripted: the best learner taught by the scripted controller
  tabular: tabular Q-learning

peers:  # `make study-peers`, run apart (hours): Stable-Baselines3's learners, docs/design.md §8
  peers_sac: Stable-Baselines3's SAC on real actions, taught
  peers_dqn: Stable-Baselines3's DQN, taught
  peers_sac_scratch: SAC with no teacher
  peers_dqn_scratch: DQN with no teacher
peers_reference: [report, tuned, best, best_continuous]  # HEDGER's arms beside them

ladders: [report, tuned, best, best_continuous]  # the sweeps whose every seed climbs the ladder
ladder_fqi_seeds:  # Rung 2 (fitted Q or V iteration, the slow rung) on the lowest seeds of each
  report: 5
  tuned: 5
  best: 0  # fitted V iteration over afterstates: 12 lookahead predictions a point a sweep, minutes
  best_continuous: 0  # a seed (with real u, Brent's too); the afterstate ladders stop at Rung 1

sections:  # in the page's order: the template's macro, its title, the sweeps it needs
  - {macro: ablation, title: 1. Safe approximation works, needs: [ablation]}
  - {macro: phases, title: 2. Two-phase learning, needs: [phases]}
  - {macro: baselines, title: "3. Close to optimal, and better than its teacher?",
     needs: [report, tuned, controllers, tabular]}
  - {macro: tuned, title: 4. The tuned preset, needs: [tuned]}
  - {macro: ladder, title: "5. Where the steps are lost: the value ladder",
     needs: [report, tuned, best, best_continuous]}
  - {macro: teachers, title: "6. Teachers: does a better teacher make a better learner?",
     needs: [teachers, controllers]}
  - {macro: obstacles, title: "7. Harder tasks: obstacles", needs: [obstacles]}
  - {macro: continuous, title: 8. Continuous actions, needs: [continuous_study]}
  - {macro: learner, title: 9. A learner near the optimum,
     needs: [best, direction, tuned, controllers, best_obstacles, best_scripted, best_continuous,
             best_scratch]}

names:  # readers' names
  ladders:  # the ladders' arms, in their table's order
    report: the report's settings
    tuned: tuned
    best: "best: afterstates"
    best_continuous: "best continuous: afterstates, real u"
  teachers:
    supplied: supplied (random forward)
    scripted: scripted (heads for the target)
    demos: demonstrations (the scripted controller with noise 0.2, not a person)

lab:  # the learning-rule lab (scripts/lab/): its sweeps, and its flags in words
  results: scripts/lab/results.jsonl
  command: python scripts/lab/lab_run.py SEEDS key=value ...
  commit: 7d427a4  # the lab's code was removed after it; scripts/lab/README.md
  options:
    mode: {1: direction input}
    ep_replay: {1: reverse episode replay}
    ep_alg2: {true: (Algorithm 2 form)}
    cap_target: {true: targets ≤ G}
    lower: {true: values ≥ observed return}
    double: {true: double estimator}
    tval: {true: steps-to-go values}
searches:  # the searches behind the best presets, on seeds 0-19 (outputs/tune/NAME, copied beside
  # docs/study.md into study/tuning_NAME by the report)
  best: corridor-rl tune tune=best
  best_continuous: corridor-rl tune tune=best_continuous
