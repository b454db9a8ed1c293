"""HEDGER: Q-learning with locally weighted regression that refuses to extrapolate.

Smart and Kaelbling, "Practical reinforcement learning in continuous spaces" (ICML 2000) and
"Effective reinforcement learning for mobile robots" (ICRA 2002); the independent variable hull
is Boyan and Moore's "Generalization in reinforcement learning: safely approximating the value
function" (NIPS 1994). SPEC.md section 3 states the rules this file follows: Algorithm 1
(`predict`) and Algorithm 2 (`update`).

The arithmetic lives in numba kernels (`kernels.py`) because it runs 13 times per training
step; this class keeps the training set, the Q bounds and the counters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from corridor_rl.checks import is_int, is_number, require
from corridor_rl.kernels import predict_kernel, q_values_kernel, train_step_kernel
from corridor_rl.neighbors import INDEX_KINDS, NeighborIndex

REASONS = ("ok", "too_few", "singular", "outside_hull", "out_of_bounds")
N_INPUTS = 4  # (d, w, θ, a)


@dataclass
class HedgerConfig:
    """The `agent` config group: HEDGER's settings (SPEC.md section 3), checked on creation."""

    name: str = "hedger"
    alpha: float = 0.2
    gamma: float = 0.99
    bandwidth: float = 0.06
    kappa: float = 0.01
    min_points: int = 5
    q_default: float = 0.0
    rcond: float = 1e-10
    ivh: bool = True
    q_bounds: bool = True
    index: str = "grid"

    def __post_init__(self):
        require(self.name == "hedger", "agent.name", self.name, "must be hedger here (agent=NAME)")
        require(
            is_number(self.alpha) and 0 < self.alpha <= 1,
            "agent.alpha",
            self.alpha,
            "must be in (0, 1]",
        )
        require(
            is_number(self.gamma) and 0 <= self.gamma < 1,
            "agent.gamma",
            self.gamma,
            "must be in [0, 1)",
        )
        require(
            is_number(self.bandwidth) and self.bandwidth > 0,
            "agent.bandwidth",
            self.bandwidth,
            "must be > 0",
        )
        require(
            is_number(self.kappa) and 0 < self.kappa < 1,
            "agent.kappa",
            self.kappa,
            "must be in (0, 1)",
        )
        require(
            is_int(self.min_points) and self.min_points >= N_INPUTS + 1,
            "agent.min_points",
            self.min_points,
            f"must be an integer >= {N_INPUTS + 1} (4 inputs + intercept)",
        )
        require(
            is_number(self.q_default), "agent.q_default", self.q_default, "must be a finite number"
        )
        require(is_number(self.rcond) and self.rcond > 0, "agent.rcond", self.rcond, "must be > 0")
        require(
            self.index in INDEX_KINDS,
            "agent.index",
            self.index,
            f"must be one of {', '.join(INDEX_KINDS)}",
        )

    @property
    def radius(self) -> float:
        """D = h·sqrt(ln(1/κ)): beyond it a neighbour's weight would fall below κ."""
        return self.bandwidth * math.sqrt(math.log(1.0 / self.kappa))


class Prediction(NamedTuple):
    q: float
    neighbors: np.ndarray  # indices into the training set; empty when HEDGER fell back
    weights: np.ndarray
    reason: str


_NO_BATCH = (False, 0, np.empty(0), np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64),
             np.empty((0, 4)), np.empty(0))  # fmt: skip


class Hedger:
    """The HEDGER Q-function over (observation, action) with its training set."""

    def __init__(self, config: HedgerConfig, n_actions: int):
        require(
            is_int(n_actions) and n_actions >= 2, "n_actions", n_actions, "must be an integer >= 2"
        )
        self.config = config
        self.n_actions = n_actions
        self.action_inputs = (np.arange(n_actions, dtype=np.float64) + 1.0) / n_actions
        self.index = NeighborIndex(config.index, config.radius)
        self._points = np.empty((1024, N_INPUTS), dtype=np.float64)
        self._values = np.empty(1024, dtype=np.float64)
        self.n = 0
        self.r_min = 0.0
        self.r_max = 0.0
        self.reason_counts = np.zeros(len(REASONS), dtype=np.int64)  # over update()'s predictions
        self._last_batch = None

    # -- the training set ---------------------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        return self._points[: self.n]

    @property
    def values(self) -> np.ndarray:
        return self._values[: self.n]

    @property
    def q_bounds(self) -> tuple[float, float]:
        scale = 1.0 / (1.0 - self.config.gamma)
        return self.r_min * scale, self.r_max * scale

    @property
    def fallbacks(self) -> dict[str, int]:
        """How often each refusal happened among the predictions that training made."""
        return {name: int(c) for name, c in zip(REASONS[1:], self.reason_counts[1:], strict=True)}

    def add(self, x, q: float) -> None:
        """Append one raw training point; x = (d, w, θ, a), each in [0, 1]."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (N_INPUTS,) or not np.all(np.isfinite(x)) or x.min() < 0 or x.max() > 1:
            raise ValueError(f"x={x.tolist()}: must be 4 finite numbers in [0, 1]")
        if not math.isfinite(q):
            raise ValueError(f"q={q}: must be finite")
        self._reserve(self.n + 1)
        self._points[self.n] = x
        self._values[self.n] = q
        self._commit_point()

    def query_input(self, obs, action: int) -> np.ndarray:
        return np.array([obs[0], obs[1], obs[2], self.action_inputs[action]], dtype=np.float64)

    # -- Algorithm 1 --------------------------------------------------------------------------
    def predict(self, x) -> Prediction:
        """The safe Q-value at x = (d, w, θ, a), with the neighbours and weights it used."""
        x = np.asarray(x, dtype=np.float64)
        q, reason, idx, w = predict_kernel(
            self._points, self._values, self.n, x, *self._index_args(), *self._predict_args(),
            self.action_inputs,
        )  # fmt: skip
        return Prediction(float(q), idx, w, REASONS[reason])

    def q_values(self, obs) -> np.ndarray:
        """Predicted Q of every action at one state, as one batched query."""
        q, _ = self.q_values_with_reasons(obs)
        return q

    def q_values_with_reasons(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """The batched query, with each action's reason code (an index into REASONS)."""
        state = (float(obs[0]), float(obs[1]), float(obs[2]))
        q, reasons, cand, cx, part = q_values_kernel(
            self._points, self._values, self.n, *state, self.action_inputs,
            *self._index_args(), *self._predict_args(),
        )  # fmt: skip
        # Kept for `update`: learning from this state next, on this same training set and
        # bounds, it takes q_t from this batch instead of querying again (the same bits).
        self._last_batch = ((self.n, state, self.q_bounds), q, reasons, cand, cx, part)
        return q, reasons

    # -- Algorithm 2 --------------------------------------------------------------------------
    def update(self, obs, action: int, reward: float, next_obs, terminal: bool) -> Prediction:
        """Learn from one transition; returns the prediction used for q_t."""
        if not math.isfinite(reward):
            raise ValueError(f"reward={reward}: must be finite")
        self.r_min = min(self.r_min, float(reward))  # step 1, before any prediction
        self.r_max = max(self.r_max, float(reward))
        self._reserve(self.n + 1)
        x = self.query_input(obs, action)
        nx = np.asarray(next_obs, dtype=np.float64)
        q_t, reason, idx, w = train_step_kernel(
            self._points,
            self._values,
            self.n,
            x,
            float(nx[0]),
            float(nx[1]),
            float(nx[2]),
            bool(terminal),
            float(reward),
            self.config.alpha,
            self.config.gamma,
            self.action_inputs,
            self.reason_counts,
            self._batch_for(x, action),
            *self._index_args(),
            *self._predict_args(),
        )
        self._commit_point()
        return Prediction(float(q_t), idx, w, REASONS[reason])

    # -- plumbing -----------------------------------------------------------------------------
    def _batch_for(self, x: np.ndarray, action: int) -> tuple:
        """The last batch, if it was made at x's state on the current set and bounds."""
        key = (self.n, (float(x[0]), float(x[1]), float(x[2])), self.q_bounds)
        last = self._last_batch
        if last is not None and last[0] == key and self.index.use_grid:
            return (True, action, *last[1:])
        return _NO_BATCH

    def _predict_args(self):
        c = self.config
        q_min, q_max = self.q_bounds
        return (
            self.index.radius2,
            c.bandwidth * c.bandwidth,
            c.min_points,
            c.rcond,
            q_min,
            q_max,
            c.ivh,
            c.q_bounds,
            c.q_default,
        )

    def _index_args(self):
        return (self.index.use_grid, *self.index.arrays())

    def _reserve(self, size: int) -> None:
        if size <= len(self._values):
            return
        cap = max(size, 2 * len(self._values))
        points = np.empty((cap, N_INPUTS), dtype=np.float64)
        values = np.empty(cap, dtype=np.float64)
        points[: self.n] = self._points[: self.n]
        values[: self.n] = self._values[: self.n]
        self._points, self._values = points, values

    def _commit_point(self) -> None:
        """The row at index n is written: make it part of the set and of the index."""
        self.index.insert(self.n, self._points[self.n])
        self.n += 1
