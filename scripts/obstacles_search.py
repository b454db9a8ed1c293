"""A modest tuning search for the obstacle tasks: each setting on pillar and slalom over a few
seeds, one `corridor-rl train` at a time (one core), each with a time limit.

A run that is still going after --timeout seconds counts as failed (final steps = env.max_steps):
on these tasks a learner that gets stuck against an obstacle piles thousands of training points
into one spot, and each step then costs more than a whole good run.

    .venv/bin/python scripts/obstacles_search.py --seeds 0-4 --out outputs/obstacles-search \
        default= bw0.04=agent.bandwidth=0.04 ...

Each setting is NAME=OVERRIDE[,OVERRIDE...]; results (one row per run) go to OUT/results.csv,
and a table of median final steps (mean of the last three evaluations) per setting and task is
printed.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

TASKS = ("pillar", "slalom")
FINAL_EVALS = 3


def final_steps(run_dir: Path) -> float:
    per_eval = pd.read_csv(run_dir / "eval.csv").groupby("round")["steps"].mean()
    return float(per_eval.iloc[-FINAL_EVALS:].mean())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("settings", nargs="+", help="NAME=OVERRIDE[,OVERRIDE...]")
    parser.add_argument("--seeds", default="0-19", help="first-last, inclusive")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--timeout", type=float, default=90.0)
    parser.add_argument("--common", default="", help="overrides for every run, comma-separated")
    args = parser.parse_args()
    first, last = (int(s) for s in args.seeds.split("-"))
    settings = {}
    for spec in args.settings:
        name, _, overrides = spec.partition("=")
        settings[name] = [o for o in overrides.split(",") if o]
    common = [o for o in args.common.split(",") if o]
    args.out.mkdir(parents=True, exist_ok=True)
    results = args.out / "results.csv"
    done = set()
    if results.exists():
        done = {(r["setting"], r["task"], int(r["seed"])) for r in csv.DictReader(results.open())}
    jobs = [
        (name, task, seed)
        for name in settings
        for task in TASKS
        for seed in range(first, last + 1)
        if (name, task, seed) not in done
    ]
    new = not results.exists()
    with results.open("a", newline="") as f:
        writer = csv.writer(f)
        if new:
            writer.writerow(["setting", "task", "seed", "final_steps", "optimal_steps", "wall_s"])
        for name, task, seed in tqdm(jobs, desc="search", unit="run"):
            run_dir = args.out / name / task / str(seed)
            cmd = [
                sys.executable,
                "-m",
                "corridor_rl.cli.main",
                "train",
                f"env={task}",
                f"seed={seed}",
                "progress=false",
                *common,
                *settings[name],
                f"hydra.run.dir={run_dir}",
            ]
            try:
                subprocess.run(cmd, check=True, capture_output=True, timeout=args.timeout)
                summary = json.loads((run_dir / "summary.json").read_text())
                row = [final_steps(run_dir), summary["optimal_steps"], summary["wall_s"]]
            except subprocess.TimeoutExpired:
                row = [2000.0, 72, args.timeout]  # stuck: counted as never reaching the goal
            writer.writerow([name, task, seed, *row])
            f.flush()
    df = pd.read_csv(results)
    df = df[df["setting"].isin(settings) & df["seed"].between(first, last)]
    table = df.groupby(["setting", "task"]).agg(
        seeds=("seed", "count"),
        median=("final_steps", "median"),
        mean=("final_steps", "mean"),
        optimum=("optimal_steps", "first"),
        stuck=("wall_s", lambda w: int((w >= args.timeout).sum())),
    )
    table["ratio"] = table["median"] / table["optimum"]
    table["within_1.3x"] = df.groupby(["setting", "task"]).apply(
        lambda g: int(np.sum(g["final_steps"] <= 1.3 * g["optimal_steps"]))
    )
    print(table.round(2).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
