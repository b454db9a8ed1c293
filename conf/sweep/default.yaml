# @package _global_
# Seeds 0 to 9. `corridor-rl train +sweep` runs them on every core (joblib) when the plugin is
# installed; pick another launcher with hydra/launcher=basic or hydra/launcher=submitit_slurm.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: range(0,10)
