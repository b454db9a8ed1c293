"""Tabular Q-learning over a uniform grid of the observation: the plain baseline for HEDGER.

A user who does not want locally weighted regression would bin (d, w, θ) and run Watkins'
Q-learning (Sutton and Barto, section 6.5) through the same schedule, teacher and evaluation;
`agent=tabular` is that learner, so HEDGER's gain over it is measured, not assumed.

Its episodes run compiled (`kernels.TABULAR`) with the supplied teacher or none, as HEDGER's do:
the same draws in the same order as the agents' Python loop, which the other teachers take.
"""

from __future__ import annotations

import numpy as np

from corridor_rl import kernels
from corridor_rl.common.signals import held
from corridor_rl.learn.agent import Agent, Episode, ValueAgent
from corridor_rl.learn.config import TabularConfig


def _state(obs) -> tuple[float, float, float]:
    return float(obs[0]), float(obs[1]), float(obs[2])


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
        return tuple(int(c) for c in kernels.table_cell(self.table, _state(obs)))

    def q_values(self, obs) -> np.ndarray:
        return self.table[self.cell(obs)].copy()

    def update(self, obs, action: int, reward: float, next_obs, terminal: bool) -> float:
        """Q(s, a) += α (r + γ max_a' Q(s', a') − Q(s, a)); max_a' Q is 0 past a terminal: the
        compiled episodes' own rule (kernels.table_learn), for the Python loop."""
        table = self._compiled()
        transition = (_state(obs), int(action), float(reward), _state(next_obs), bool(terminal))
        kernels.table_learn(table, transition)
        self._take_counters(table)
        return float(self.table[(*self.cell(obs), action)])

    def save(self, path) -> None:
        np.savez_compressed(path, table=self.table)

    def train_episode(self, env, teacher, epsilon, rng, k=0) -> Episode:
        if teacher is not None and teacher.name != "supplied":
            return Agent.train_episode(self, env, teacher, epsilon, rng, k)
        _, info = env.reset()
        table = self._compiled()
        with held():  # a Ctrl-C waits for the episode's end (see signals.py)
            steps, terminated, ret = kernels.train_episode(
                table, env.task, info["pose"], rng, teacher is not None, float(epsilon),
                kernels.TABULAR,
            )  # fmt: skip
        self._take_counters(table)
        return Episode(int(steps), bool(terminated), float(ret))

    def eval_episode(self, env, noise, rng, record) -> Episode:
        _, info = env.reset()
        buffer = np.empty((env.max_steps + 1 if record else 0, 3))
        with held():
            steps, terminated, ret = kernels.eval_episode(
                self._compiled(), env.task, info["pose"], rng, float(noise), buffer,
                kernels.TABULAR,
            )  # fmt: skip
        poses = [tuple(p) for p in buffer[: steps + 1].tolist()] if record else None
        return Episode(int(steps), bool(terminated), float(ret), poses)

    def _take_counters(self, table: kernels.Table) -> None:
        self.r_min, self.r_max = (float(r) for r in table.rewards)
        self.n = int(table.size[0])

    def _compiled(self) -> kernels.Table:
        """The table (shared, updated in place) with this agent's counters, for the kernels."""
        return kernels.Table(
            self.table, np.array([self.r_min, self.r_max]), np.array([self.n], dtype=np.int64),
            float(self.config.alpha), float(self.config.gamma),
        )  # fmt: skip

    @property
    def q_bounds(self) -> tuple[float, float]:
        return kernels.reward_bounds(self.r_min, self.r_max, self.config.gamma)
