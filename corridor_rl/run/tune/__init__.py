"""`corridor-rl tune`: a hyperparameter search with Optuna, declared in `conf/tune/NAME.yaml`.

config.py composes the search (`tune/`) and the experiment it tunes (the same overrides as
`train`) and turns the YAML space into Optuna's distributions; study.py opens the storage, runs
trials (each a set of seeds, in stages, reported to the pruner) in worker processes, and
resumes; output.py writes trials.csv, runs.csv, best.yaml and Optuna's plots.

The search lives in the run wing because a trial is runs of `run_experiment`; the one piece of
the study's analysis it needs, the late-goal test, sits in `common.schema` beside final steps.
"""
