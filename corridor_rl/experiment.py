"""The two-phase experiment of SPEC.md section 4, and what it writes (section 5)."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from corridor_rl.config import TrainConfig
from corridor_rl.env import CorridorEnv, optimal_steps
from corridor_rl.hedger import Hedger
from corridor_rl.policies import avoid_bump, epsilon_greedy_action, greedy_action, supplied_action
from corridor_rl.results import CsvLog

EVAL_COLUMNS = ("round", "phase", "episode", "steps", "success", "return")
TRAIN_COLUMNS = (
    "round",
    "phase",
    "steps",
    "success",
    "return",
    "training_points",
    "fallbacks",
    "wall_s",
)
PATH_COLUMNS = ("round", "episode", "step", "x", "y", "heading")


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
    env: CorridorEnv, agent: Hedger, supplied: bool, epsilon: float, rng: np.random.Generator
) -> Episode:
    """One training round from the start pose: the learner learns from every transition."""
    obs, info = env.reset()
    ret, steps = 0.0, 0
    while True:
        pose = info["pose"]
        if supplied:
            action = supplied_action(pose[2], env.geometry, rng)
        else:
            action = epsilon_greedy_action(agent.q_values(obs), epsilon, rng)
        action = avoid_bump(action, pose, env.geometry, rng)  # the action actually taken
        next_obs, reward, terminated, truncated, info = env.step(action)
        agent.update(obs, action, reward, next_obs, terminated)
        ret += reward
        steps += 1
        obs = next_obs
        if terminated or truncated:
            return Episode(steps, bool(terminated), ret)


def eval_episode(
    env: CorridorEnv, agent: Hedger, noise: float, rng: np.random.Generator, record: bool
) -> Episode:
    """Greedy control with action noise; nothing is learned."""
    obs, info = env.reset()
    ret, steps = 0.0, 0
    poses = [info["pose"]] if record else None
    while True:
        pose = info["pose"]
        if rng.random() < noise:
            action = int(rng.integers(env.n_actions))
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


def run_experiment(cfg: TrainConfig, out_dir: Path, progress: bool | None = None) -> dict:
    """Run both phases with evaluations, writing eval.csv, train.csv, paths.csv, then the
    learned Q-function (hedger.npz); returns the summary, which the caller writes last."""
    out_dir = Path(out_dir)
    start = time.perf_counter()
    streams = Streams.from_seed(cfg.seed)
    train_env, eval_env = cfg.env.make(), cfg.env.make()
    train_env.reset(seed=streams.train_env_seed)
    eval_env.reset(seed=streams.eval_env_seed)
    agent = Hedger(cfg.agent, cfg.env.n_actions)
    schedule = cfg.schedule
    eval_rounds = {0, schedule.total} | set(
        range(cfg.eval.every, schedule.total + 1, cfg.eval.every)
    )
    show = cfg.progress if progress is None else progress
    bar = tqdm(
        total=schedule.total, desc="train", unit="round", disable=not (show and sys.stderr.isatty())
    )
    last_eval_steps = []
    with (
        CsvLog(out_dir / "eval.csv", EVAL_COLUMNS) as eval_log,
        CsvLog(out_dir / "train.csv", TRAIN_COLUMNS) as train_log,
        CsvLog(out_dir / "paths.csv", PATH_COLUMNS) as path_log,
    ):

        def evaluate(round_: int) -> None:
            last_eval_steps.clear()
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
                last_eval_steps.append(ep.steps)

        evaluate(0)
        for round_ in range(1, schedule.total + 1):
            phase = schedule.phase(round_)
            fallbacks_before = int(agent.reason_counts[1:].sum())
            ep = train_episode(train_env, agent, phase == 1, cfg.policy.epsilon, streams.policy)
            train_log.write(
                (
                    round_,
                    phase,
                    ep.steps,
                    int(ep.success),
                    ep.ret,
                    agent.n,
                    int(agent.reason_counts[1:].sum()) - fallbacks_before,
                    round(time.perf_counter() - start, 6),
                )
            )
            if round_ in eval_rounds:
                evaluate(round_)
            bar.set_postfix(phase=phase, steps=ep.steps, points=agent.n)
            bar.update()
    bar.close()

    save_agent(agent, out_dir / "hedger.npz")
    summary = {
        "rounds": schedule.total,
        "seed": cfg.seed,
        "final_steps": float(np.mean(last_eval_steps)),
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
    agent = Hedger(cfg.agent, cfg.env.n_actions)
    for x, q in zip(data["points"], data["values"], strict=True):
        agent.add(x, float(q))
    agent.r_min, agent.r_max = (float(v) for v in data["reward_range"])
    return agent


def write_summary(path: Path, summary: dict) -> None:
    """Written last and atomically: its presence means the run completed."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
