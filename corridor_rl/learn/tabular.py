"""Tabular Q-learning over a uniform grid of the observation: the plain baseline for HEDGER.

A user who does not want locally weighted regression would bin (d, w, θ) and run Watkins'
Q-learning (Sutton and Barto, section 6.5) through the same schedule, teacher and evaluation;
`agent=tabular` is that learner, so HEDGER's gain over it is measured, not assumed.
"""

from __future__ import annotations

import numpy as np

from corridor_rl import kernels
from corridor_rl.learn.agent import ValueAgent
from corridor_rl.learn.config import TabularConfig


class TabularQ(ValueAgent):
    """Q[d bin, w bin, θ bin, action], updated by one-step Q-learning. It never falls back: its
    reason counters stay at zero."""

    saved_as = "tabular.npz"

    def __init__(self, config: TabularConfig, n_actions: int):
        super().__init__()
        self.config = config
        self.shape = (config.bins_d, config.bins_w, config.bins_theta)
        self.table = np.full((*self.shape, n_actions), float(config.q_init))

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

    def save(self, path) -> None:
        np.savez_compressed(path, table=self.table)

    @property
    def q_bounds(self) -> tuple[float, float]:
        return kernels.reward_bounds(self.r_min, self.r_max, self.config.gamma)
