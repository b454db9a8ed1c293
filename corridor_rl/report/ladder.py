"""The value ladder (docs/design.md §7): where a learner's steps are lost, with the data fixed.

A run's training set holds one point x_i = (s_i, a_i) per training transition. Each rung is a
Q-function over those very points, evaluated by the learner's own evaluation (the same start
headings, noise draws and bump avoidance, from the run's own seed streams):

- Rung 0, no approximator: the greedy policy on Q*_ideal itself (a planner);
- Rung 1, the approximator's limit: the stored points, their values replaced by Q*_ideal;
- Rung 2, batch backups: fitted Q iteration over the stored transitions;
- Rung 3, the learner: the values Algorithm 2 learned online.

Q*_ideal(s, a) = r if the move ends the episode, else γ·G·γ^(m−1), m = max(1, ℓ(p')/v) in
fractional steps, ℓ(p') the shortest collision-free distance from the pose after the move to the
reward area. Each rung reports its final steps, the median ratio of its values to Q*_ideal at the
stored points, and how often its greedy action is one of Rung 0's along its evaluation paths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from corridor_rl import kernels
from corridor_rl.common.signals import held
from corridor_rl.learn.agent import Agent
from corridor_rl.learn.hedger import Hedger
from corridor_rl.learn.registry import hedger_model
from corridor_rl.run.experiment import Streams
from corridor_rl.run.files import load_agent
from corridor_rl.sim.actions import greedy_action
from corridor_rl.sim.env import CorridorEnv, observe
from corridor_rl.sim.obstacles import optimum

RUNGS = ("planner", "exact values", "fitted Q iteration", "learned")
LADDER_FILE = "ladder.csv"
LADDER_COLUMNS = (
    "rung",
    "name",
    "final_steps",
    "ratio",
    "success",
    "value_ratio",
    "agreement",
    "sweeps",
    "converged",
)
FQI_TOL = 1e-3  # Rung 2 stops when no value moves by more than this ...
FQI_SWEEPS = 100  # ... or after this many sweeps
EPISODES = 30  # evaluation episodes per rung


# -- Q*_ideal --------------------------------------------------------------------------------
def pose_of(obs, geometry) -> tuple[float, float, float]:
    """The pose (x, y, heading) that an observation (d, w, θ) was made at: observe inverted."""
    d, w, theta = (float(v) for v in obs[:3])
    y = geometry.length * (1.0 - d)
    x = geometry.width * w
    bearing = math.atan2(geometry.length - y, geometry.width / 2.0 - x)
    return x, y, (bearing + math.pi - kernels.TWO_PI * theta) % kernels.TWO_PI


class IdealValue:
    """Q*_ideal over the corridor of one environment, for its goal reward and a discount γ."""

    def __init__(self, env: CorridorEnv, gamma: float):
        self.geometry, self.goal_reward, self.gamma = env.geometry, env.goal_reward, gamma
        self.continuous = env.continuous

    def distance(self, x: float, y: float) -> float:
        """ℓ: the shortest collision-free distance from (x, y) to the reward area."""
        g = self.geometry
        if len(g.obstacles) == 0:
            return g.goal_y - y
        return optimum(g.width, g.length, g.robot_radius, g.reward_depth, g.obstacles, x, y).length

    def after(self, pose, action) -> float:
        """Q*_ideal of taking `action` (an index, or u with real actions) at `pose`."""
        g = self.geometry
        step = kernels.move_u if self.continuous else kernels.move
        x, y, _, bumped = step(pose[0], pose[1], pose[2], action, g)
        if not bumped and y >= g.goal_y:
            return self.goal_reward
        m = max(1.0, self.distance(x, y) / g.speed)
        return self.gamma * self.goal_reward * self.gamma ** (m - 1.0)

    def of_actions(self, pose) -> np.ndarray:
        return np.array([self.after(pose, a) for a in range(self.geometry.n_actions)])

    def at_points(self, points: np.ndarray) -> np.ndarray:
        """Q*_ideal at stored points x = (d, w, θ, a)."""
        n = self.geometry.n_actions
        out = np.empty(len(points))
        for i, x in enumerate(points):
            pose = pose_of(x, self.geometry)
            action = 2.0 * x[3] - 1.0 if self.continuous else int(round(x[3] * n)) - 1
            out[i] = self.after(pose, action)
        return out


class Planner(Agent):
    """Rung 0: greedy on Q*_ideal itself, ties broken uniformly (discrete actions)."""

    def __init__(self, ideal: IdealValue):
        super().__init__()
        self.ideal = ideal

    def greedy(self, obs, pose, geometry, rng):
        return greedy_action(self.ideal.of_actions(pose), rng)


# -- the rungs ---------------------------------------------------------------------------------
@dataclass
class Rung:
    name: str
    steps: list[int]
    success: float
    value_ratio: float
    agreement: float
    sweeps: int = 0
    converged: bool = True


class Watched(Agent):
    """An agent whose every greedy choice is checked against Rung 0's (one of the actions
    with the largest Q*_ideal), through the agents' own Python evaluation loop."""

    def __init__(self, inner, ideal: IdealValue):
        super().__init__()
        self.inner, self.ideal = inner, ideal
        self.agree = self.asked = 0

    def greedy(self, obs, pose, geometry, rng):
        action = self.inner.greedy(obs, pose, geometry, rng)
        q = self.ideal.of_actions(pose)
        self.agree += bool(q[action] >= q.max() - 1e-12)
        self.asked += 1
        return action


def evaluate(agent, cfg, episodes: int, ideal: IdealValue) -> tuple[list[int], float, float]:
    """The learner's evaluation from the run's own evaluation streams (start headings, noise
    draws): (steps per episode, share reaching the goal, agreement with Rung 0)."""
    streams = Streams.from_seed(cfg.seed)
    env = CorridorEnv.from_config(cfg.env)
    env.reset(seed=streams.eval_env_seed)
    watched = Watched(agent, ideal)
    runs = [
        Agent.eval_episode(watched, env, cfg.eval.noise, streams.evaluation, False)
        for _ in range(episodes)
    ]
    agreement = watched.agree / max(watched.asked, 1)
    return [r.steps for r in runs], float(np.mean([r.success for r in runs])), agreement


def with_values(agent: Hedger, values: np.ndarray) -> Hedger:
    """The same learner (points, index, reward range) with other values at its points."""
    agent.store.values[: agent.n] = values
    return agent


def next_states(agent: Hedger, ideal: IdealValue) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s', reward, terminal) of every stored transition, re-run through the simulator: moves
    are deterministic, so the stored (s, a) fixes what followed."""
    g, n = ideal.geometry, ideal.geometry.n_actions
    states = np.empty((agent.n, 3))
    rewards, terminal = np.zeros(agent.n), np.zeros(agent.n, dtype=bool)
    for i, x in enumerate(agent.points):
        px, py, heading = pose_of(x, g)
        action = int(round(x[3] * n)) - 1
        nx, ny, nh, bumped = kernels.move(px, py, heading, action, g)
        states[i] = observe(nx, ny, nh, g)
        if not bumped and ny >= g.goal_y:
            rewards[i], terminal[i] = ideal.goal_reward, True
    return states, rewards, terminal


def fitted_q_iteration(agent: Hedger, ideal: IdealValue, gamma: float) -> tuple[int, bool]:
    """Rung 2: every value at once becomes r + γ·max_a' Q̂(s', a') (r at a terminal), until no
    value moves by more than FQI_TOL or FQI_SWEEPS sweeps; returns (sweeps, converged)."""
    states, rewards, terminal = next_states(agent, ideal)
    for sweep in range(1, FQI_SWEEPS + 1):
        with held():
            targets = kernels.backups(agent.model, states, rewards, terminal, float(gamma))
        change = float(np.max(np.abs(targets - agent.values)))
        with_values(agent, targets)
        if change < FQI_TOL:
            return sweep, True
    return FQI_SWEEPS, False


def ladder(run_dir: Path, cfg, episodes: int = EPISODES, fqi: bool = True) -> list[Rung]:
    """Rungs 0-3 of one completed HEDGER run with discrete actions."""
    env = CorridorEnv.from_config(cfg.env)
    ideal = IdealValue(env, cfg.agent.gamma)
    learned = load_agent(run_dir, cfg)
    exact = ideal.at_points(learned.points)
    learned_values = learned.values.copy()

    def rung(name, agent, values, **extra) -> Rung:
        with held():
            steps, success, agreement = evaluate(agent, cfg, episodes, ideal)
        ratio = float(np.median(values / exact)) if values is not None else 1.0
        return Rung(name, steps, success, ratio, agreement, **extra)

    rungs = [rung(RUNGS[0], Planner(ideal), None)]
    rungs.append(rung(RUNGS[1], with_values(load_agent(run_dir, cfg), exact), exact))
    if fqi:
        batch = load_agent(run_dir, cfg)
        sweeps, converged = fitted_q_iteration(batch, ideal, cfg.agent.gamma)
        rungs.append(rung(RUNGS[2], batch, batch.values.copy(), sweeps=sweeps, converged=converged))
    rungs.append(rung(RUNGS[3], learned, learned_values))
    return rungs


def table(rungs: list[Rung], optimal_steps: float) -> pd.DataFrame:
    """One row per rung, as ladder.csv holds it."""
    rows = []
    for rung in rungs:
        final = float(np.mean(rung.steps))
        rows.append(
            (
                RUNGS.index(rung.name),
                rung.name,
                final,
                final / optimal_steps,
                rung.success,
                rung.value_ratio,
                rung.agreement,
                rung.sweeps,
                int(rung.converged),
            )
        )
    return pd.DataFrame(rows, columns=list(LADDER_COLUMNS))


# -- every run of a sweep ---------------------------------------------------------------------
def ladder_of_run(run, episodes: int = EPISODES, fqi: bool = True, fresh: bool = False):
    """ladder.csv of one completed run: read if it is there (and not `fresh`), else made."""
    path = Path(run.path) / LADDER_FILE
    if path.is_file() and not fresh:
        kept = pd.read_csv(path)
        if not fqi or 2 in set(kept["rung"]):  # asked for fitted Q iteration: it must be there
            return kept
    frame = table(ladder(run.path, run.config, episodes, fqi), run.optimal_steps)
    tmp = path.with_suffix(".csv.tmp")
    frame.to_csv(tmp, index=False)
    tmp.replace(path)  # whole or not at all
    return frame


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
    95% bootstrap interval, the median value/Q*_ideal and agreement with Rung 0, and how many
    seeds' fitted Q iteration converged. `frames`: {run path: its ladder table}."""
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
                    "converged": int(part["converged"].sum()),
                }
            )
    return pd.DataFrame(rows)


def markdown_ladder(summary: pd.DataFrame) -> str:
    """The ladder summary as a Markdown table."""
    lines = [
        "| group | rung | seeds | median × optimum | mean × optimum [95% CI] "
        "| median value / Q*_ideal | agreement with Rung 0 | FQI converged |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in summary.to_dict("records"):
        converged = f"{row['converged']} of {row['seeds']}" if row["rung"] == 2 else ""
        lines.append(
            f"| {row['group']} | {row['rung']}: {row['name']} | {row['seeds']} "
            f"| {row['median_ratio']:.2f} | {row['mean_ratio']:.2f} [{row['mean_low']:.2f}, "
            f"{row['mean_high']:.2f}] | {row['value_ratio']:.3g} | {row['agreement']:.0%} "
            f"| {converged} |"
        )
    return "\n".join(lines)
