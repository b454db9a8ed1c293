"""What a run writes, defined once: the CSV columns, HEDGER's fallback reasons, "final steps
to goal" and "reached the goal late", for the runner (experiment.py), the search (run/tune/)
and `corridor-rl plot` (analysis.py) alike."""

from __future__ import annotations

import numpy as np

from corridor_rl import kernels

EVAL_COLUMNS = (
    "round",
    "phase",
    "episode",
    "steps",
    "success",
    "return",
    "env_steps",  # training transitions taken before this evaluation (the usual RL x-axis)
)
# eval.csv of runs made before env_steps: still read (the column then comes from train.csv)
EVAL_COLUMNS_BEFORE_ENV_STEPS = EVAL_COLUMNS[:-1]
TRAIN_COLUMNS = (
    "round",
    "phase",
    "steps",
    "success",
    "return",
    "training_points",
    "fallbacks",
    "fallback_too_few",
    "fallback_singular",
    "fallback_outside_hull",
    "fallback_out_of_bounds",
    "predictions",  # all of training's predictions that round, fallen back or not
    "wall_s",
    "cpu_s",  # the run's own CPU seconds since the start (process time, not the machine's load)
)
PATH_COLUMNS = ("round", "episode", "step", "x", "y", "heading")

# A prediction's reason, by the code the kernels return: "ok", or why HEDGER fell back.
_REASON_NAMES = {
    kernels.OK: "ok",
    kernels.TOO_FEW: "too_few",
    kernels.SINGULAR: "singular",
    kernels.OUTSIDE_HULL: "outside_hull",
    kernels.OUT_OF_BOUNDS: "out_of_bounds",
}
REASONS = tuple(_REASON_NAMES[code] for code in range(len(_REASON_NAMES)))

FINAL_EVALS = 3  # final steps to goal: over the episodes of this many last evaluations


def final_steps(rounds, steps) -> float:
    """Final steps to goal of one run: the mean steps over every episode of its last
    FINAL_EVALS evaluations (fewer if it made fewer), from eval.csv's round and steps."""
    rounds, steps = np.asarray(rounds), np.asarray(steps, dtype=np.float64)
    last = np.unique(rounds)[-FINAL_EVALS:]
    return float(steps[np.isin(rounds, last)].mean())


def reached_goal_late(rounds, success, total_rounds: int) -> bool:
    """Whether every evaluation episode after the middle of training (round > total_rounds / 2)
    reached the goal, from eval.csv's round and success: the study's late-goal test."""
    rounds, success = np.asarray(rounds), np.asarray(success)
    return bool(np.all(success[rounds > total_rounds / 2] != 0))
