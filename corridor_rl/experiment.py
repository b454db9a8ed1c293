"""The two-phase experiment of SPEC.md section 4, and what it writes (section 5)."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from corridor_rl import kernels
from corridor_rl.checks import ConfigError
from corridor_rl.config import HedgerConfig, TrainConfig
from corridor_rl.controllers import ControllerConfig, FixedController
from corridor_rl.env import CorridorEnv, optimal_steps
from corridor_rl.hedger import Hedger
from corridor_rl.policies import (
    avoid_bump,
    avoid_bump_u,
    epsilon_greedy_action,
    greedy_action,
    random_u,
    supplied_u,
)
from corridor_rl.results import CsvLog
from corridor_rl.schema import EVAL_COLUMNS, PATH_COLUMNS, TRAIN_COLUMNS, final_steps
from corridor_rl.signals import held
from corridor_rl.tabular import TabularConfig, TabularQ
from corridor_rl.teachers import Supplied, Teacher, make_teacher

__all__ = ["EVAL_COLUMNS", "PATH_COLUMNS", "TRAIN_COLUMNS", "run_experiment"]

# Agent kinds by config dataclass: HEDGER is built as Hedger(config, n_actions, actions), the
# study's baselines (discrete actions only) as Agent(config, n_actions).
AGENTS: dict[type, type] = {
    HedgerConfig: Hedger,
    TabularConfig: TabularQ,
    ControllerConfig: FixedController,
}


def make_agent(cfg: TrainConfig):
    """The learner that `cfg.agent` describes."""
    for config_type, agent_type in AGENTS.items():
        if isinstance(cfg.agent, config_type):
            if agent_type is Hedger:
                return Hedger(cfg.agent, cfg.env.n_actions, cfg.env.actions)
            return agent_type(cfg.agent, cfg.env.n_actions)
    raise ConfigError("agent", type(cfg.agent).__name__, "no agent is built from this config")


@dataclass
class Episode:
    steps: int
    success: bool
    ret: float
    poses: list | None = None


@dataclass
class Streams:
    """Independent random streams from one seed, so evaluating more or less often, or not at
    all, never changes what is learned."""

    train_env_seed: int
    policy: np.random.Generator
    eval_env_seed: int
    evaluation: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> Streams:
        train_ss, policy_ss, eval_env_ss, eval_ss = np.random.SeedSequence(seed).spawn(4)
        return cls(
            train_env_seed=int(train_ss.generate_state(1)[0]),
            policy=np.random.default_rng(policy_ss),
            eval_env_seed=int(eval_env_ss.generate_state(1)[0]),
            evaluation=np.random.default_rng(eval_ss),
        )


def train_episode(
    env: CorridorEnv,
    agent,
    teacher: Teacher | None,
    epsilon: float,
    rng: np.random.Generator,
    k: int = 0,
) -> Episode:
    """One training round from the start pose: the learner learns from every transition.
    `teacher` drives in phase one (its k-th round); None: the learner drives, epsilon-greedy.
    HEDGER runs the whole episode compiled (with the supplied teacher or none); any other agent
    or teacher goes through the Python loop, which draws the same numbers in the same order."""
    if isinstance(agent, Hedger) and (teacher is None or type(teacher) is Supplied):
        return train_episode_compiled(env, agent, teacher is not None, epsilon, rng)
    if env.continuous:  # real actions: supplied control or none (TrainConfig checks)
        return train_episode_python_u(env, agent, teacher is not None, epsilon, rng)
    return train_episode_python(env, agent, teacher, epsilon, rng, k)


def eval_episode(
    env: CorridorEnv, agent, noise: float, rng: np.random.Generator, record: bool
) -> Episode:
    """Greedy control with action noise; nothing is learned. Compiled for HEDGER."""
    if isinstance(agent, Hedger):
        return eval_episode_compiled(env, agent, noise, rng, record)
    if env.continuous:
        return eval_episode_python_u(env, agent, noise, rng, record)
    return eval_episode_python(env, agent, noise, rng, record)


# -- any agent: `q_values(obs)` over the discrete actions, `update(obs, action, r, obs', done)` --
def train_episode_python(env, agent, teacher, epsilon, rng, k) -> Episode:
    learns = not isinstance(agent, FixedController)
    obs, info = env.reset() if teacher is None or not learns else teacher.start(env, k)
    ret, steps = 0.0, 0
    while True:
        pose = info["pose"]
        if not learns:
            action = agent.act(pose, env.geometry, rng)  # a fixed controller drives every round
        elif teacher is not None:
            action = teacher.action(pose, env.geometry, rng)  # bump avoidance included
            if action is None:  # a demonstration that ended short of the goal
                return Episode(steps, False, ret)
        else:
            action = epsilon_greedy_action(agent.q_values(obs), epsilon, rng)
            action = avoid_bump(action, pose, env.geometry, rng)  # the action actually taken
        next_obs, reward, terminated, truncated, info = env.step(action)
        if learns:
            agent.update(obs, action, reward, next_obs, terminated)
        ret += reward
        steps += 1
        obs = next_obs
        if terminated or truncated:
            return Episode(steps, bool(terminated), ret)


def eval_episode_python(env, agent, noise, rng, record) -> Episode:
    obs, info = env.reset()
    ret, steps = 0.0, 0
    poses = [info["pose"]] if record else None
    while True:
        pose = info["pose"]
        if rng.random() < noise:
            action = int(rng.integers(env.n_actions))
        elif isinstance(agent, FixedController):
            action = agent.act(pose, env.geometry, rng)  # the controller's own choice
        else:
            action = greedy_action(agent.q_values(obs), rng)
        action = avoid_bump(action, pose, env.geometry, rng)
        obs, reward, terminated, truncated, info = env.step(action)
        ret += reward
        steps += 1
        if record:
            poses.append(info["pose"])
        if terminated or truncated:
            return Episode(steps, bool(terminated), ret, poses)


# -- any agent with real actions: `best_action(obs)` (u, reason, scope), `update` as above ----
def greedy_u(agent, obs, rng):
    """The maximiser's u, or a uniform u when no lattice point was `ok`; with its scope."""
    best = agent.best_action(obs)
    if best.reason == kernels.OK:
        return float(best.u), best.scope
    return random_u(rng), best.scope


def train_episode_python_u(env, agent, supplied, epsilon, rng) -> Episode:
    obs, info = env.reset()
    ret, steps = 0.0, 0
    while True:
        pose = info["pose"]
        scope = None
        if supplied:
            u = supplied_u(pose[2], rng)
        elif rng.random() < epsilon:
            u = random_u(rng)
        else:
            u, scope = greedy_u(agent, obs, rng)
        u = avoid_bump_u(u, pose, env.geometry, rng)  # the action actually taken
        next_obs, reward, terminated, truncated, info = env.step(np.array([u]))
        agent.update(obs, u, reward, next_obs, terminated, scope)
        ret += reward
        steps += 1
        obs = next_obs
        if terminated or truncated:
            return Episode(steps, bool(terminated), ret)


def eval_episode_python_u(env, agent, noise, rng, record) -> Episode:
    obs, info = env.reset()
    ret, steps = 0.0, 0
    poses = [info["pose"]] if record else None
    while True:
        pose = info["pose"]
        if rng.random() < noise:
            u = random_u(rng)
        else:
            u, _ = greedy_u(agent, obs, rng)
        u = avoid_bump_u(u, pose, env.geometry, rng)
        obs, reward, terminated, truncated, info = env.step(np.array([u]))
        ret += reward
        steps += 1
        if record:
            poses.append(info["pose"])
        if terminated or truncated:
            return Episode(steps, bool(terminated), ret, poses)


# -- HEDGER: the same loops in kernels.py, drawing the same random numbers in the same order ----
def train_episode_compiled(env, agent: Hedger, supplied, epsilon, rng) -> Episode:
    _, info = env.reset()  # the start heading comes from the environment's own generator
    agent.reserve(env.max_steps)  # the kernel appends one point per step
    loop = kernels.train_episode_u if agent.continuous else kernels.train_episode
    with held():  # a Ctrl-C waits for the episode's end (see signals.py)
        steps, terminated, ret = loop(
            agent.model, env.task, info["pose"], rng, bool(supplied), float(epsilon)
        )
    return Episode(int(steps), bool(terminated), float(ret))


def eval_episode_compiled(env, agent: Hedger, noise, rng, record) -> Episode:
    _, info = env.reset()
    buffer = np.empty((env.max_steps + 1 if record else 0, 3))
    loop = kernels.eval_episode_u if agent.continuous else kernels.eval_episode
    with held():
        steps, terminated, ret = loop(
            agent.model, env.task, info["pose"], rng, float(noise), buffer
        )
    poses = [tuple(p) for p in buffer[: steps + 1].tolist()] if record else None
    return Episode(int(steps), bool(terminated), float(ret), poses)


def run_experiment(cfg: TrainConfig, out_dir: Path, progress: bool | None = None) -> dict:
    """Run both phases with evaluations, writing eval.csv, train.csv, paths.csv, then the
    learned Q-function (hedger.npz); returns the summary, which the caller writes last."""
    out_dir = Path(out_dir)
    start = time.perf_counter()
    streams = Streams.from_seed(cfg.seed)
    train_env, eval_env = cfg.env.make(), cfg.env.make()
    train_env.reset(seed=streams.train_env_seed)
    eval_env.reset(seed=streams.eval_env_seed)
    agent = make_agent(cfg)
    teacher = make_teacher(cfg)
    schedule = cfg.schedule
    eval_rounds = {0, schedule.total} | set(
        range(cfg.eval.every, schedule.total + 1, cfg.eval.every)
    )
    show = cfg.progress if progress is None else progress
    bar = tqdm(
        total=schedule.total, desc="train", unit="round", disable=not (show and sys.stderr.isatty())
    )
    eval_rows = []  # (round, steps) of every evaluation episode, for the final steps
    with (
        CsvLog(out_dir / "eval.csv", EVAL_COLUMNS) as eval_log,
        CsvLog(out_dir / "train.csv", TRAIN_COLUMNS) as train_log,
        CsvLog(out_dir / "paths.csv", PATH_COLUMNS) as path_log,
    ):

        def evaluate(round_: int) -> None:
            record = round_ in (0, schedule.total)  # Figure 5's early and late paths
            for episode in range(cfg.eval.episodes):
                ep = eval_episode(eval_env, agent, cfg.eval.noise, streams.evaluation, record)
                eval_log.write(
                    (round_, schedule.phase(round_), episode, ep.steps, int(ep.success), ep.ret)
                )
                if record:
                    path_log.write_many(
                        (round_, episode, i, x, y, h) for i, (x, y, h) in enumerate(ep.poses)
                    )
                eval_rows.append((round_, ep.steps))

        evaluate(0)
        for round_ in range(1, schedule.total + 1):
            phase = schedule.phase(round_)
            reasons_before = agent.reason_counts.copy()
            ep = train_episode(
                train_env,
                agent,
                teacher if phase == 1 and not isinstance(agent, FixedController) else None,
                cfg.policy.epsilon,
                streams.policy,
                k=round_ - 1,
            )
            reasons = agent.reason_counts - reasons_before
            train_log.write(
                (
                    round_,
                    phase,
                    ep.steps,
                    int(ep.success),
                    ep.ret,
                    agent.n,
                    int(reasons[1:].sum()),
                    *(int(c) for c in reasons[1:]),
                    int(reasons.sum()),
                    round(time.perf_counter() - start, 6),
                )
            )
            if round_ in eval_rounds:
                evaluate(round_)
            bar.set_postfix(phase=phase, steps=ep.steps, points=agent.n)
            bar.update()
    bar.close()

    if isinstance(agent, Hedger):
        save_agent(agent, out_dir / "hedger.npz")
    if isinstance(agent, TabularQ):
        np.savez_compressed(out_dir / "tabular.npz", table=agent.table)
    summary = {
        "agent": cfg.agent.name,
        "rounds": schedule.total,
        "seed": cfg.seed,
        "final_steps": final_steps(*zip(*eval_rows, strict=True)),
        "optimal_steps": optimal_steps(train_env.geometry, cfg.env.start_y, cfg.env.start_x),
        "training_points": agent.n,
        "fallbacks": agent.fallbacks,
        "predictions": int(agent.reason_counts.sum()),
        "q_bounds": list(agent.q_bounds),
        "wall_s": time.perf_counter() - start,
    }
    return summary


def save_agent(agent: Hedger, path: Path) -> None:
    """What the Q-value map needs: the training set and the reward range seen."""
    np.savez_compressed(
        path,
        points=agent.points,
        values=agent.values,
        reward_range=np.array([agent.r_min, agent.r_max]),
    )


def load_agent(path: Path, cfg: TrainConfig) -> Hedger:
    data = np.load(path)
    agent = make_agent(cfg)
    for x, q in zip(data["points"], data["values"], strict=True):
        agent.add(x, float(q))
    agent.r_min, agent.r_max = (float(v) for v in data["reward_range"])
    return agent


def write_summary(path: Path, summary: dict) -> None:
    """Written last and atomically: its presence means the run completed."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
