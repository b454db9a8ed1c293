"""Tabular Q-learning over a uniform grid of the observation: the plain baseline for HEDGER.

A user who does not want locally weighted regression would bin (d, w, θ) and run Watkins'
Q-learning (Sutton and Barto, section 6.5) through the same schedule, teacher and evaluation;
`agent=tabular` is that learner, so HEDGER's gain over it is measured, not assumed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from corridor_rl.checks import is_int, is_number, require
from corridor_rl.schema import REASONS


@dataclass
class TabularConfig:
    """The `agent=tabular` config group: Q-learning on a bins_d × bins_w × bins_theta grid."""

    # Coarse bins and a large step: the best of a small search (3 seeds, report schedule) over
    # α in {0.5, 1} and 8×3, 16×6, 32×6 bins of (d, w); finer grids never reach the goal.
    name: str = "tabular"
    alpha: float = 0.5
    gamma: float = 0.99
    bins_d: int = 8
    bins_w: int = 3
    bins_theta: int = 12
    q_init: float = 0.0

    def __post_init__(self):
        require(self.name == "tabular", "agent.name", self.name, "must be tabular here")
        require(
            is_number(self.alpha) and 0 < self.alpha <= 1, "agent.alpha", self.alpha,
            "must be in (0, 1]",
        )  # fmt: skip
        require(
            is_number(self.gamma) and 0 <= self.gamma < 1, "agent.gamma", self.gamma,
            "must be in [0, 1)",
        )  # fmt: skip
        for key in ("bins_d", "bins_w", "bins_theta"):
            value = getattr(self, key)
            require(is_int(value) and value >= 1, f"agent.{key}", value, "must be an integer >= 1")
        require(is_number(self.q_init), "agent.q_init", self.q_init, "must be a finite number")


class TabularQ:
    """Q[d bin, w bin, θ bin, action], updated by one-step Q-learning."""

    def __init__(self, config: TabularConfig, n_actions: int):
        self.config = config
        self.shape = (config.bins_d, config.bins_w, config.bins_theta)
        self.table = np.full((*self.shape, n_actions), float(config.q_init))
        self.n = 0  # transitions learned from, reported as training points
        self.reason_counts = np.zeros(len(REASONS), dtype=np.int64)  # a table never refuses
        self.r_min = self.r_max = 0.0

    def cell(self, obs) -> tuple[int, int, int]:
        """The grid cell of an observation; 1.0 falls in the last bin."""
        return tuple(min(int(v * n), n - 1) for v, n in zip(obs, self.shape, strict=True))

    def q_values(self, obs) -> np.ndarray:
        return self.table[self.cell(obs)].copy()

    def update(self, obs, action: int, reward: float, next_obs, terminal: bool) -> float:
        """Q(s, a) += α (r + γ max_a' Q(s', a') − Q(s, a)); max_a' Q is 0 past a terminal."""
        c = self.config
        q_next = 0.0 if terminal else float(self.table[self.cell(next_obs)].max())
        index = (*self.cell(obs), action)
        self.table[index] += c.alpha * (reward + c.gamma * q_next - self.table[index])
        self.r_min, self.r_max = min(self.r_min, reward), max(self.r_max, reward)
        self.n += 1
        return float(self.table[index])

    @property
    def fallbacks(self) -> dict[str, int]:
        return {}

    @property
    def q_bounds(self) -> tuple[float, float]:
        scale = 1.0 / (1.0 - self.config.gamma)
        return self.r_min * scale, self.r_max * scale
