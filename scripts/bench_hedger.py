"""Benchmark of one `q_values` call (all actions, batched) with the grid index and brute force,
on training sets of real supplied-control trajectories. Writes outputs/bench/hedger.csv."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.sim.actions import avoid_bump, supplied_action
from corridor_rl.sim.env import CorridorEnv

SIZES = (1_000, 10_000, 100_000)


def supplied_training_set(n_points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, float]:
    """Learn from supplied-control rounds until the set holds n_points; returns points, values
    and the largest reward seen, as a real phase one would leave them."""
    env = CorridorEnv()
    rng = np.random.default_rng(seed)
    agent = Hedger(HedgerConfig(), env.n_actions)
    obs, info = env.reset(seed=seed)
    with tqdm(total=n_points, desc="supplied-control set", unit="pt", leave=False) as bar:
        while agent.n < n_points:
            pose = info["pose"]
            action = avoid_bump(supplied_action(pose[2], env.geometry, rng), pose, env.geometry,
                                rng)  # fmt: skip
            next_obs, reward, terminated, truncated, info = env.step(action)
            agent.update(obs, action, reward, next_obs, terminated)
            obs = next_obs
            if terminated or truncated:
                obs, info = env.reset()
            bar.update()
    return agent.points.copy(), agent.values.copy(), agent.r_max


def loaded_hedger(kind: str, points, values, r_max) -> Hedger:
    agent = Hedger(HedgerConfig(index=kind), 12)
    for x, q in zip(points, values, strict=True):
        agent.add(x, float(q))
    agent.r_max = r_max
    return agent


def time_per_call(agent: Hedger, states: np.ndarray, min_seconds: float = 0.5) -> float:
    """Median over repeats of the mean time of one q_values call over the query states."""
    for s in states[:5]:
        agent.q_values(s)  # warm
    samples = []
    start = time.perf_counter()
    while time.perf_counter() - start < min_seconds or len(samples) < 3:
        t0 = time.perf_counter()
        for s in states:
            agent.q_values(s)
        samples.append((time.perf_counter() - t0) / len(states))
    return float(np.median(samples))


def mean_neighbors(agent: Hedger, states: np.ndarray) -> float:
    counts = [len(agent.index.query(agent.points, agent.n, np.r_[s, a]))
              for s in states for a in agent.action_inputs]  # fmt: skip
    return float(np.mean(counts))


def run(out_dir: Path, n_queries: int = 200) -> list[dict]:
    points, values, r_max = supplied_training_set(max(SIZES))
    rng = np.random.default_rng(1)
    rows = []
    for size in SIZES:
        # Query where the robot really goes: states of the set itself.
        states = points[rng.integers(0, size, n_queries), :3]
        grid = loaded_hedger("grid", points[:size], values[:size], r_max)
        brute = loaded_hedger("brute", points[:size], values[:size], r_max)
        assert all(np.array_equal(grid.q_values(s), brute.q_values(s)) for s in states[:20])
        t_grid = time_per_call(grid, states)
        t_brute = time_per_call(brute, states)
        k = mean_neighbors(grid, states[:50])
        rows.append({
            "points": size, "grid_us": t_grid * 1e6, "brute_us": t_brute * 1e6,
            "speedup": t_brute / t_grid, "mean_neighbors": k,
            "grid_us_per_neighbor": t_grid * 1e6 / (1 + k),
        })  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    header = list(rows[0])
    lines = [",".join(header)] + [",".join(f"{r[h]:.6g}" for h in header) for r in rows]
    (out_dir / "hedger.csv").write_text("\n".join(lines) + "\n")
    return rows
