"""The search behind `conf/experiment/tuned.yaml`: random search, then successive halving.

HEDGER's settings (α, γ, h, κ, k), the exploration rate ε and the phase split (80 rounds in all)
are drawn from a seeded generator; every candidate runs the default experiment's protocol on the
search seeds 0-19 only (the tuned preset is reported on seeds 20-39, which this never sees):

  stage 1: N_CANDIDATES candidates on seeds 0-3
  stage 2: the best STAGE2 of them on seeds 0-9
  stage 3: the best STAGE3 of those on seeds 0-19

A candidate's score is the median over seeds of its final steps to goal as a ratio to the optimum
(final steps = mean of the last three evaluations, as `corridor-rl plot` defines it), plus a
penalty for every seed that misses the goal in an evaluation after round 40. Every run's result
goes to outputs/tune/trials.csv, so each number in docs/tuning.md traces back to a config and seed.

    .venv/bin/python scripts/tune.py    # about 15 minutes on 2 cores; resumes if interrupted
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import tempfile
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from corridor_rl.common.schema import final_steps
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.run.config import PolicyConfig, ScheduleConfig, TrainConfig
from corridor_rl.run.experiment import run_experiment

SEARCH_SEED = 2026
N_CANDIDATES = 40
STAGES = ((N_CANDIDATES, range(0, 4)), (12, range(0, 10)), (4, range(0, 20)))
TRIAL_SECONDS = 120  # a trial still running after this is scored as failed (an 80-round run of a
# working learner takes 1-3 s; the slow ones are learners lost at the 2,000-step cut-off)
ROUNDS = 80
LATE_ROUND = 40  # a tuned learner must reach the goal in every evaluation after this round
OPTIMUM = 71


def report_settings() -> dict:
    """The report's settings as a candidate (the config defaults)."""
    a, p, s = HedgerConfig(), PolicyConfig(), ScheduleConfig()
    return {
        "alpha": a.alpha,
        "gamma": a.gamma,
        "bandwidth": a.bandwidth,
        "kappa": a.kappa,
        "min_points": a.min_points,
        "epsilon": p.epsilon,
        "phase1_rounds": s.phase1_rounds,
    }


def draw_candidate(rng: np.random.Generator) -> dict:
    """One point of the search space; ranges cover the report's settings and the quick sweep
    that found larger α, slightly smaller h and less exploration better."""
    return {
        "alpha": round(float(rng.uniform(0.4, 1.0)), 3),
        "gamma": float(rng.choice([0.95, 0.97, 0.98, 0.99, 0.995])),
        "bandwidth": round(float(rng.uniform(0.045, 0.08)), 4),
        "kappa": round(float(np.exp(rng.uniform(np.log(0.003), np.log(0.03)))), 4),
        "min_points": int(rng.choice([5, 6, 8])),
        "epsilon": round(float(rng.uniform(0.0, 0.12)), 3),
        "phase1_rounds": int(rng.choice([10, 20, 30, 40])),
    }


def config_of(candidate: dict, seed: int) -> TrainConfig:
    agent_keys = ("alpha", "gamma", "bandwidth", "kappa", "min_points")
    return TrainConfig(
        agent=HedgerConfig(**{k: candidate[k] for k in agent_keys}),
        policy=PolicyConfig(epsilon=candidate["epsilon"]),
        schedule=ScheduleConfig(
            phase1_rounds=candidate["phase1_rounds"],
            phase2_rounds=ROUNDS - candidate["phase1_rounds"],
        ),
        seed=seed,
        progress=False,
    )


class TrialTimeout(Exception):
    pass


def _timeout(signum, frame):
    raise TrialTimeout


def timed_out(ex: BaseException | None) -> bool:
    """Whether `ex` is, or was raised from, a TrialTimeout (numba wraps it in SystemErrors)."""
    seen = set()
    while ex is not None and id(ex) not in seen:
        if isinstance(ex, TrialTimeout):
            return True
        seen.add(id(ex))
        ex = ex.__cause__ or ex.__context__
    return False


def run_trial(job: tuple[int, dict, int, Path]) -> dict:
    """One candidate on one seed: its final ratio and whether it failed late. Cached on disk,
    so an interrupted search resumes where it stopped."""
    cid, candidate, seed, cache = job
    cached = cache / f"{cid}-{seed}.json"
    if cached.is_file():
        return json.loads(cached.read_text())
    signal.signal(signal.SIGALRM, _timeout)
    signal.alarm(TRIAL_SECONDS)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            summary = run_experiment(config_of(candidate, seed), Path(tmp))
            evals = pd.read_csv(Path(tmp) / "eval.csv")
    except (TrialTimeout, SystemError) as ex:
        # The alarm can fire while numba calls back into Python; it then surfaces as a
        # SystemError raised from the TrialTimeout.
        if not timed_out(ex):
            raise
        row = {"candidate": cid, "seed": seed, **candidate, "final_steps": math.inf,
               "ratio": math.inf, "late_failures": 1, "wall_s": float(TRIAL_SECONDS)}  # fmt: skip
        cached.write_text(json.dumps(row))
        return row
    finally:
        signal.alarm(0)
    final = final_steps(evals["round"], evals["steps"])
    late = evals[evals["round"] > LATE_ROUND]
    row = {
        "candidate": cid,
        "seed": seed,
        **candidate,
        "final_steps": final,
        "ratio": final / OPTIMUM,
        "late_failures": int((late["success"] == 0).sum()),
        "wall_s": summary["wall_s"],
    }
    cached.write_text(json.dumps(row))
    return row


def score(trials: pd.DataFrame) -> pd.DataFrame:
    """Per candidate: median ratio + 0.1 per seed with a late failure (lower is better)."""
    g = trials.groupby("candidate")
    table = pd.DataFrame(
        {
            "seeds": g["seed"].count(),
            "median_ratio": g["ratio"].median(),
            "worst_ratio": g["ratio"].max(),
            "seeds_failing_late": g["late_failures"].apply(lambda s: int((s > 0).sum())),
        }
    )
    table["score"] = table["median_ratio"] + 0.1 * table["seeds_failing_late"]
    return table.sort_values("score")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/tune"))
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    cache = args.out / "trials"
    cache.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEARCH_SEED)
    candidates = {0: report_settings()}
    candidates.update({i: draw_candidate(rng) for i in range(1, N_CANDIDATES)})
    trials = pd.DataFrame()
    alive = list(candidates)
    with Pool(args.jobs) as pool:
        for stage, (keep, seeds) in enumerate(STAGES, start=1):
            ranked = score(trials) if len(trials) else None
            if ranked is not None:
                alive = [c for c in ranked.index if c in alive][:keep]
            done = set(zip(trials.get("candidate", []), trials.get("seed", []), strict=True))
            jobs = [
                (c, candidates[c], s, cache) for c in alive for s in seeds if (c, s) not in done
            ]
            rows = list(
                tqdm(
                    pool.imap_unordered(run_trial, jobs),
                    total=len(jobs),
                    desc=f"stage {stage}: {len(alive)} candidates x {len(seeds)} seeds",
                )
            )
            trials = pd.concat([trials, pd.DataFrame(rows)], ignore_index=True)
            trials.sort_values(["candidate", "seed"]).to_csv(args.out / "trials.csv", index=False)
    ranked = score(trials[trials["candidate"].isin(alive)])
    best = int(ranked.index[0])
    (args.out / "best.json").write_text(json.dumps(candidates[best], indent=2) + "\n")
    ranked.join(pd.DataFrame(candidates).T).to_csv(args.out / "finalists.csv")
    print(ranked.join(pd.DataFrame(candidates).T).to_string())
    print(f"best candidate {best}: {json.dumps(candidates[best])}")
    if not math.isfinite(ranked["score"].iloc[0]):
        raise SystemExit("no candidate finished")


if __name__ == "__main__":
    main()
