"""Why the learner plateaus: measurements on finished runs, for the study's diagnosis section.

Three questions, each answered from what a run wrote (train.csv, paths.csv, hedger.npz):
- how often HEDGER refuses to predict, by reason, over training (`fallback_rates`);
- along the last evaluation's paths, how the learned Q compares with the optimal value
  Q*(s) = goal_reward · γ^(n−1), n the straight-line steps left, and how the gap between the best
  two actions compares with the local regression's own error (`path_states`);
- where the steps go: the forward component of each move, bumps, distance from the centre line;
- what orders the actions: the rank correlation, across the actions HEDGER predicts at a state,
  of their Q with how far forward each would move, and with how many training points support
  each prediction.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

from corridor_rl.common.schema import REASONS
from corridor_rl.report.analysis import Group, Run, load_paths, load_run_agent
from corridor_rl.sim.env import CorridorEnv, observe, turn

FALLBACKS = [f"fallback_{r}" for r in REASONS[1:]]


def fallback_rates(group: Group) -> pd.DataFrame:
    """Per training round, the share of training's predictions that fell back, by reason,
    pooled over the group's seeds."""
    frames = [pd.read_csv(run.path / "train.csv") for run in group.runs]
    pooled = pd.concat(frames).groupby("round")[[*FALLBACKS, "predictions"]].sum()
    return pooled[FALLBACKS].div(pooled["predictions"], axis=0)


def local_fit_error(agent, x: np.ndarray) -> tuple[float, float]:
    """(σ, SE) of HEDGER's local regression at x: the weighted RMS residual of its neighbours'
    values about the fit, and the standard error of the prediction at x under that noise,
    σ·sqrt(x̃ᵀ (XᵀWX)⁻¹ XᵀW²X (XᵀWX)⁻¹ x̃). NaN where it fell back."""
    prediction = agent.predict(x)
    if prediction.reason != "ok":
        return math.nan, math.nan
    X = np.c_[agent.points[prediction.neighbors], np.ones(len(prediction.neighbors))]
    q, w = agent.values[prediction.neighbors], prediction.weights
    xtwx = X.T @ (w[:, None] * X)
    beta = np.linalg.solve(xtwx, X.T @ (w * q))
    sigma = math.sqrt(float(np.sum(w * (q - X @ beta) ** 2) / np.sum(w)))
    xt = np.append(x, 1.0)
    inv = np.linalg.inv(xtwx)
    variance = xt @ inv @ (X.T @ ((w * w)[:, None] * X)) @ inv @ xt
    return sigma, sigma * math.sqrt(max(float(variance), 0.0))


def path_states(run: Run) -> pd.DataFrame:
    """One row per step of the run's last evaluation episodes: what the learned Q says there."""
    cfg = run.config
    geometry = CorridorEnv.from_config(cfg.env).geometry
    agent = load_run_agent(run)
    paths = load_paths(run)
    last = paths[paths["round"] == paths["round"].max()]
    gamma, reward = cfg.agent.gamma, cfg.env.goal_reward
    rows = []
    for _, episode in last.groupby("episode"):
        poses = episode[["x", "y", "heading"]].to_numpy()
        for (x, y, heading), (nx, ny, _) in zip(poses[:-1], poses[1:], strict=True):
            obs = observe(x, y, heading, geometry)
            q, reasons = agent.q_values_with_reasons(obs)
            ok = reasons == 0
            n_left = max(math.ceil((geometry.goal_y - y) / geometry.speed), 1)
            q_star = reward * gamma ** (n_left - 1)
            forward = [math.sin(turn(heading, a, geometry.n_actions)) for a in range(len(q))]
            best = int(np.argmax(q))
            top = np.sort(q[ok])[::-1]
            sigma, se = local_fit_error(agent, agent.query_input(obs, best))
            support = [
                len(agent.predict(agent.query_input(obs, a)).neighbors) for a in range(len(q))
            ]
            ranked = np.flatnonzero(ok)
            with_forward = with_support = math.nan
            if len(ranked) >= 3 and np.ptp(q[ranked]) > 0:
                with_forward = stats.spearmanr(q[ranked], np.take(forward, ranked)).statistic
                with_support = stats.spearmanr(q[ranked], np.take(support, ranked)).statistic
            rows.append(
                {
                    "y": y,
                    "ok_actions": int(ok.sum()),
                    "q_best": float(q[best]),
                    "q_star": q_star,
                    "gap": float(top[0] - top[1]) if len(top) > 1 else math.nan,
                    "sigma": sigma,
                    "se": se,
                    "greedy_forward": forward[best],
                    "best_forward": max(forward),
                    "move_forward": (ny - y) / geometry.speed,
                    "bumped": bool(math.hypot(nx - x, ny - y) < 1e-9),
                    "off_centre": abs(x - geometry.width / 2),
                    "rank_forward": with_forward,
                    "rank_support": with_support,
                }
            )
    return pd.DataFrame(rows)


def summarize_paths(states: pd.DataFrame) -> dict:
    """The diagnosis numbers of a set of path states (pooled over seeds)."""
    valid = states.dropna(subset=["gap", "se"])
    return {
        "states": len(states),
        "q_over_q_star": float((states["q_best"] / states["q_star"]).median()),
        "relative_gap": float((valid["gap"] / valid["q_best"]).median()),
        "relative_se": float((valid["se"] / valid["q_best"]).median()),
        "relative_sigma": float((valid["sigma"] / valid["q_best"]).median()),
        "gap_below_2se": float((valid["gap"] < 2 * valid["se"]).mean()),
        "greedy_forward": float(states["greedy_forward"].mean()),
        "best_forward": float(states["best_forward"].mean()),
        "move_forward": float(states["move_forward"].mean()),
        "bumps": float(states["bumped"].mean()),
        "off_centre": float(states["off_centre"].mean()),
        "ok_actions": float(states["ok_actions"].mean()),
        "rank_forward": float(states["rank_forward"].median()),
        "rank_support": float(states["rank_support"].median()),
    }
