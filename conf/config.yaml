# corridor-rl: the default experiment, the report's setup (docs/design.md). Every key is checked against
# corridor_rl/run/config.py's TrainConfig when Hydra composes it.
defaults:
  - base_config
  - env: default
  - agent: hedger
  - policy: default
  - schedule: default
  - eval: default
  - teacher: supplied
  - _self_

hydra:
  callbacks:
    # Checks every job's config and run directory before Hydra writes anything.
    preflight:
      _target_: corridor_rl.run.app.Preflight
    # Ends a run with one line (final steps, where it is, how to plot it), a sweep with a table.
    closing:
      _target_: corridor_rl.cli.closing.ClosingReport
    # A task that fails inside a cluster job names the job and its log on its error.
    job_report:
      _target_: corridor_rl.run.job_failure.JobReport
  # Hydra's console logging, quiet once a reader has left stdout (`train +sweep | head`).
  hydra_logging:
    handlers:
      console:
        class: corridor_rl.cli.main.ConsoleHandler
  job_logging:
    handlers:
      console:
        class: corridor_rl.cli.main.ConsoleHandler
  job:
    name: train
    chdir: false
  run:
    dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/sweeps/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
