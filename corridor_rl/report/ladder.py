"""The value ladder (docs/design.md §7): where a learner's steps are lost, with the data fixed.

A run's training set holds one point per training transition. Each rung is a value function over
those very points, evaluated by the learner's own evaluation (the same start headings, noise
draws and bump avoidance, from the run's own seed streams):

- Rung 0, no approximator: the planner on Q*_ideal itself (with real actions, the maximiser over
  u of §6.1 on Q*_ideal);
- Rung 1, the approximator's limit: the stored points, their values replaced by the exact ones
  (Q*_ideal, or V*_ideal over afterstates), predicted and chosen by the kind's own rules;
- Rung 2, batch backups: fitted Q iteration over the stored transitions (fitted V iteration with
  the known moves over afterstates);
- Rung 3, the learner: the values Algorithm 2 learned online.

report/ideal.py holds the exact values, report/ladder_kinds.py what differs by HEDGER kind. Each
rung reports its final steps, the median ratio of its values to the exact ones at the stored
points, how often its greedy choice agrees with Rung 0's along its evaluation paths (discrete:
one of Rung 0's best actions; real u: within half a lattice step, π/n, of Rung 0's turn) and the
mean turn between the two choices.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from corridor_rl.common.checks import one_line
from corridor_rl.common.signals import held
from corridor_rl.learn.agent import Agent
from corridor_rl.learn.registry import hedger_model
from corridor_rl.report import ladder_kinds as kinds
from corridor_rl.report.ideal import TIE, IdealValue, turn_gap
from corridor_rl.report.ladder_kinds import LadderError, kind_of
from corridor_rl.run.experiment import Streams
from corridor_rl.run.files import load_agent
from corridor_rl.sim.actions import greedy_action
from corridor_rl.sim.env import CorridorEnv

RUNGS = ("planner", "exact values", "fitted Q iteration", "learned")
LADDER_FILE = "ladder.csv"
LADDER_OPTIONS = "ladder.json"  # beside ladder.csv: the options it was made with, its sha256
NEW, UNKNOWN = "new", "options not recorded: an older ladder.csv"  # why a ladder.csv is made
LADDER_COLUMNS = (
    "rung",
    "name",
    "final_steps",
    "ratio",
    "success",
    "value_ratio",
    "agreement",
    "turn_error",
    "sweeps",
    "converged",
)
FQI_TOL = 1e-3  # Rung 2 stops when no value moves by more than this ...
FQI_SWEEPS = 100  # ... or after this many sweeps
EPISODES = 30  # evaluation episodes per rung


class Planner(Agent):
    """Rung 0: greedy on Q*_ideal itself; discrete ties broken uniformly, real u by the
    maximiser (no draw)."""

    def __init__(self, ideal: IdealValue):
        super().__init__()
        self.ideal = ideal

    def greedy(self, obs, pose, geometry, rng):
        if self.ideal.continuous:
            return self.ideal.best_u(pose)[0]
        return greedy_action(self.ideal.of_actions(pose), rng)


# -- the rungs ---------------------------------------------------------------------------------
@dataclass
class Rung:
    number: int
    name: str
    steps: list[int]
    success: float
    value_ratio: float
    agreement: float
    turn_error: float  # degrees, mean over the greedy choices
    sweeps: int = 0
    converged: bool = True


class Watched(Agent):
    """An agent whose every greedy choice is checked against Rung 0's, through the agents' own
    Python evaluation loop. Discrete: it agrees when it is one of the actions with the largest
    Q*_ideal; real u: when its turn is within π/n (half a lattice step) of Rung 0's u. `gap` adds
    up the turn between the two (to the nearest of Rung 0's best actions), in radians."""

    def __init__(self, inner, ideal: IdealValue):
        super().__init__()
        self.inner, self.ideal = inner, ideal
        self.agree = self.asked = 0
        self.gap = 0.0

    def greedy(self, obs, pose, geometry, rng):
        action = self.inner.greedy(obs, pose, geometry, rng)
        n = geometry.n_actions
        if self.ideal.continuous:
            gap = turn_gap(math.pi * action, math.pi * self.ideal.best_u(pose)[0])
            agrees = gap <= math.pi / n
        else:
            q = self.ideal.of_actions(pose)
            best = np.flatnonzero(q >= q.max() - TIE)
            agrees = bool(q[action] >= q.max() - TIE)
            step = 2.0 * math.pi / n
            gap = min(turn_gap((action + 1) * step, (b + 1) * step) for b in best)
        self.agree += bool(agrees)
        self.gap += gap
        self.asked += 1
        return action


def evaluate(agent, cfg, episodes: int, ideal: IdealValue):
    """The learner's evaluation from the run's own evaluation streams (start headings, noise
    draws): (steps per episode, share reaching the goal, agreement with Rung 0, mean turn off
    Rung 0's choice in degrees)."""
    streams = Streams.from_seed(cfg.seed)
    env = CorridorEnv.from_config(cfg.env)
    env.reset(seed=streams.eval_env_seed)
    watched = Watched(agent, ideal)
    runs = [
        Agent.eval_episode(watched, env, cfg.eval.noise, streams.evaluation, False)
        for _ in range(episodes)
    ]
    asked = max(watched.asked, 1)
    steps, success = [r.steps for r in runs], float(np.mean([r.success for r in runs]))
    return steps, success, watched.agree / asked, math.degrees(watched.gap / asked)


def with_values(agent, values: np.ndarray):
    """The same learner (points, index, reward range) with other values at its points."""
    agent.store.values[: agent.n] = values
    return agent


def fitted_iteration(agent, kind, data, task, gamma: float):
    """Rung 2: every value at once becomes its kind's backup (r + γ·max_a' Q̂(s', a'), or r at a
    terminal; over afterstates max_a [r + γ·V̂(p')]) over the stored transitions `data`
    (`kind.transitions`), until no value moves by more than FQI_TOL or FQI_SWEEPS sweeps;
    returns (sweeps, converged)."""
    backups = kind.sweeps(agent, data, gamma, task)
    for sweep in range(1, FQI_SWEEPS + 1):
        targets = backups()
        change = float(np.max(np.abs(targets - agent.values), initial=0.0))
        with_values(agent, targets)
        if change < FQI_TOL:
            return sweep, True
    return FQI_SWEEPS, False


def ladder(run_dir: Path, cfg, episodes: int = EPISODES, fqi: bool = True) -> list[Rung]:
    """Rungs 0-3 (2 only with `fqi`) of one completed HEDGER run, of any kind the ladder knows
    (ladder_kinds.refusal says which it does not)."""
    reason = kinds.refusal(cfg)
    if reason is not None:
        raise LadderError(f"{run_dir}: {reason}")
    env = CorridorEnv.from_config(cfg.env)
    task = env.task  # passed to the kinds' lookahead explicitly
    ideal = IdealValue(env, cfg.agent.gamma)
    learned = load_agent(run_dir, cfg)
    kind = kind_of(learned)
    exact = kind.exact(ideal, learned.points)
    learned_values = learned.values.copy()
    data = kind.transitions(learned, ideal, run_dir) if fqi else None  # a bad set fails first

    def rung(number, agent, values, **extra) -> Rung:
        with held():
            steps, success, agreement, gap = evaluate(agent, cfg, episodes, ideal)
        ratio = float(np.median(values / exact)) if values is not None and len(exact) else 1.0
        names = (*RUNGS[:2], kind.fitted, RUNGS[3])
        return Rung(number, names[number], steps, success, ratio, agreement, gap, **extra)

    rungs = [rung(0, Planner(ideal), None)]
    rungs.append(rung(1, kind.greedy(with_values(load_agent(run_dir, cfg), exact), task), exact))
    if fqi:
        batch = load_agent(run_dir, cfg)
        sweeps, converged = fitted_iteration(batch, kind, data, task, cfg.agent.gamma)
        fitted = batch.values.copy()
        rungs.append(rung(2, kind.greedy(batch, task), fitted, sweeps=sweeps, converged=converged))
    rungs.append(rung(3, kind.greedy(learned, task), learned_values))
    return rungs


def table(rungs: list[Rung], optimal_steps: float) -> pd.DataFrame:
    """One row per rung, as ladder.csv holds it."""
    rows = []
    for rung in rungs:
        final = float(np.mean(rung.steps))
        rows.append(
            (
                rung.number,
                rung.name,
                final,
                final / optimal_steps,
                rung.success,
                rung.value_ratio,
                rung.agreement,
                rung.turn_error,
                rung.sweeps,
                int(rung.converged),
            )
        )
    return pd.DataFrame(rows, columns=list(LADDER_COLUMNS))


# -- every run of a sweep ---------------------------------------------------------------------
def ladder_of_run(run, episodes: int = EPISODES, fqi: bool = True, fresh: bool = False):
    """ladder.csv of one completed run, reused only if made with these options (and not
    `fresh`), else made: (its table, None when reused, else why it was made)."""
    path = Path(run.path) / LADDER_FILE
    frame, why = (None, "fresh") if fresh else kept_ladder(path, episodes, fqi)
    if frame is not None:
        return frame, None
    try:
        frame = table(ladder(run.path, run.config, episodes, fqi), run.optimal_steps)
        write_ladder(path, frame, episodes, fqi)
    except OSError as ex:  # the run's folder moved or removed meanwhile: one line, not a trace
        raise LadderError(f"{run.path}: {one_line(ex)}") from None
    return frame, why


def kept_ladder(path: Path, episodes: int, fqi: bool):
    """(path's table, None) if its record (LADDER_OPTIONS) says it was made with these options,
    else (None, why not). Its record must name this very file (its sha256): a ladder.csv
    without one, from an older corridor-rl, is made again rather than trusted. One made with
    Rung 2 serves a run asked without it, its Rung 2 row left out: each rung is evaluated from
    the run's own streams, so Rungs 0, 1 and 3 are the same either way."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, NEW
    try:
        made = json.loads((path.parent / LADDER_OPTIONS).read_text())
    except (OSError, ValueError):
        made = None
    if not isinstance(made, dict) or made.get("sha256") != hashlib.sha256(data).hexdigest():
        return None, UNKNOWN
    changed = [f"with --episodes {made.get('episodes')}"] * (made.get("episodes") != episodes)
    changed += ["without Rung 2"] * (fqi and not made.get("fqi"))
    if changed:
        return None, "made " + " and ".join(changed)
    frame = pd.read_csv(io.BytesIO(data))
    if list(frame.columns) != list(LADDER_COLUMNS):
        return None, UNKNOWN
    return frame if fqi else frame[frame["rung"] != 2].reset_index(drop=True), None


def write_ladder(path: Path, frame: pd.DataFrame, episodes: int, fqi: bool) -> None:
    """ladder.csv, then its record, each whole or not at all: stopped between the two (or an
    older corridor-rl rewriting ladder.csv), the record names another file, so options unknown."""
    data = frame.to_csv(index=False).encode()
    record = {"episodes": episodes, "fqi": fqi, "sha256": hashlib.sha256(data).hexdigest()}
    options = json.dumps(record).encode()
    for target, content in ((path, data), (path.parent / LADDER_OPTIONS, options)):
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_bytes(content)
        tmp.replace(target)


def reuse_line(whys: list) -> str | None:
    """How many runs' rungs were reused and how many made again, and why, in one line; None
    where that says nothing (every run new, or --fresh). `whys`: ladder_of_run's, per run."""
    reused, new = whys.count(None), whys.count(NEW)
    again = Counter(w for w in whys if w not in (None, NEW, "fresh"))
    if not reused and not again:
        return None
    parts = [f"reused {runs(reused)} rungs (same options)"] if reused else []
    if again:
        n = sum(again.values())
        reasons = ", ".join(f"{k} {why}" if len(again) > 1 else why for why, k in again.items())
        parts.append(f"recomputed {n if parts else runs(n) + ' rungs'} ({reasons})")
    return "ladder: " + "; ".join(parts + [f"made {new} new"] * bool(new))


def runs(n: int) -> str:
    return f"{n} run's" if n == 1 else f"{n} runs'"


def can_climb(run) -> bool:
    """The ladder stands on HEDGER's training set, for the value models that say it climbs
    them (`ValueModel.ladder`)."""
    cfg = run.config
    return cfg.agent.name == "hedger" and hedger_model(cfg.agent, cfg.env).ladder


def no_ladder(run) -> str | None:
    """Why a HEDGER run cannot be climbed, in one line (None: it can, or it is no HEDGER run)."""
    if run.config.agent.name != "hedger" or can_climb(run):
        return None
    return f"{hedger_model(run.config.agent, run.config.env).label()} has no ladder yet"


def summarize_ladder(groups, frames: dict) -> pd.DataFrame:
    """Per group and rung, over seeds: the median and mean ratio to the optimum with the mean's
    95% bootstrap interval, the medians of value / exact value, of agreement with Rung 0 and of
    the turn off Rung 0's choice, and how many seeds' Rung 2 converged. `frames`: {run path:
    its ladder table}."""
    from corridor_rl.report.analysis import bootstrap_ci

    rows = []
    for group in groups:
        tables = [frames[run.path] for run in group.runs if run.path in frames]
        if not tables:
            continue
        stacked = pd.concat(tables)
        for rung, part in stacked.groupby("rung", sort=True):
            ratios = part["ratio"].to_numpy()
            low, high = bootstrap_ci(ratios)
            rows.append(
                {
                    "group": group.label,
                    "rung": int(rung),
                    "name": part["name"].iloc[0],
                    "seeds": len(part),
                    "median_ratio": float(np.median(ratios)),
                    "mean_ratio": float(ratios.mean()),
                    "mean_low": float(low),
                    "mean_high": float(high),
                    "value_ratio": float(part["value_ratio"].median()),
                    "agreement": float(part["agreement"].median()),
                    # a ladder.csv made before the column: unknown, shown as "–"
                    "turn_error": float(part["turn_error"].median())
                    if "turn_error" in part
                    else float("nan"),
                    "converged": int(part["converged"].sum()),
                }
            )
    return pd.DataFrame(rows)


def markdown_ladder(summary: pd.DataFrame) -> str:
    """The ladder summary as a Markdown table."""
    lines = [
        "| group | rung | seeds | median × optimum | mean × optimum [95% CI] "
        "| median value / exact | agreement with Rung 0 | turn off Rung 0 (°) "
        "| Rung 2 converged |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in summary.to_dict("records"):
        converged = f"{row['converged']} of {row['seeds']}" if row["rung"] == 2 else ""
        turn = "–" if np.isnan(row["turn_error"]) else f"{row['turn_error']:.1f}"
        ci = (  # none from one seed
            f" [{row['mean_low']:.2f}, {row['mean_high']:.2f}]" if row["seeds"] > 1 else ""
        )
        lines.append(
            f"| {row['group']} | {row['rung']}: {row['name']} | {row['seeds']} "
            f"| {row['median_ratio']:.2f} | {row['mean_ratio']:.2f}{ci} "
            f"| {row['value_ratio']:.3g} | {row['agreement']:.0%} | {turn} | {converged} |"
        )
    return "\n".join(lines)
