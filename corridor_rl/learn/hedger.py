"""HEDGER: Q-learning with locally weighted regression that refuses to extrapolate.

Smart and Kaelbling, "Practical reinforcement learning in continuous spaces" (ICML 2000) and
"Effective reinforcement learning for mobile robots" (ICRA 2002); the independent variable hull
is Boyan and Moore's "Generalization in reinforcement learning: safely approximating the value
function" (NIPS 1994). docs/design.md §3 states the rules.

Algorithm 1 is `kernels._lwr` (and `kernels.predict_low` for two or three inputs) and
Algorithm 2 is `kernels.learn` (and its twins for the other value models), each written step by
step with the spec's numbers; they run compiled because they run 13 times per training step.
This class owns the training set, the index and the settings, hands them to the kernels as one
`kernels.Model` bundle, and makes room before a kernel appends points; what it learns over, and
how it acts on it, is its value model (`learn.values`), chosen once when it is built.
"""

from __future__ import annotations

import math

import numpy as np

from corridor_rl import kernels
from corridor_rl.common.checks import is_int, require
from corridor_rl.common.schema import REASONS
from corridor_rl.common.signals import held
from corridor_rl.learn.agent import Agent, Episode
from corridor_rl.learn.config import N_INPUTS, HedgerConfig
from corridor_rl.learn.neighbors import NeighborIndex
from corridor_rl.learn.values import Prediction, ValueModel, bandwidth_scales, model_for
from corridor_rl.sim.config import ACTIONS

__all__ = ["Hedger", "Prediction"]


class Hedger(Agent):
    """HEDGER's training set with its value model (`value_model`: what it learns, over which
    inputs; `learn.values`). Its counters (`n`, `reason_counts`, the reward range) live in the
    compiled store, so it does not call `Agent.__init__`. `task` is the corridor the model acts
    in (the registry passes the run's; the afterstate model needs it)."""

    saved_as = "hedger.npz"

    def __init__(
        self,
        config: HedgerConfig,
        n_actions: int,
        actions: str = "discrete",
        task: kernels.Task | None = None,
    ):
        require(
            is_int(n_actions) and n_actions >= 2, "n_actions", n_actions, "must be an integer >= 2"
        )
        require(actions in ACTIONS, "actions", actions, f"must be one of {', '.join(ACTIONS)}")
        self.config = config
        self.n_actions = n_actions
        kind = model_for(config.values, config.action_input, actions)
        scales = bandwidth_scales(config, kind)
        self.value_model: ValueModel = kind(self, n_actions, task)
        self.index = NeighborIndex(config.index, config.radius, scales)  # owns D and D²
        inputs = self.value_model.action_inputs
        inv_spacing, reach = kernels.action_reach(inputs, self.index.radius2 / scales[3])
        self.params = kernels.Params(
            action_inputs=inputs,
            lattice_u=self.value_model.lattice_u,
            inv_spacing=inv_spacing,
            reach=reach,
            radius2=self.index.radius2,
            h2=config.h2,
            scales=scales,
            min_points=config.min_points,
            rcond=config.rcond,
            use_ivh=config.ivh,
            use_bounds=config.q_bounds,
            q_default=config.q_default,
            alpha=config.alpha,
            gamma=config.gamma,
        )
        self.store = kernels.Store(
            points=np.empty((1024, N_INPUTS)),
            values=np.empty(1024),
            size=np.zeros(1, dtype=np.int64),
            rewards=np.zeros(2),  # r_min, r_max: both start at 0
            reason_counts=np.zeros(len(REASONS), dtype=np.int64),
        )

    @property
    def action_inputs(self) -> np.ndarray:
        """The action inputs of the lattice (`kernels.Params.action_inputs`)."""
        return self.value_model.action_inputs

    @property
    def lattice_u(self) -> np.ndarray:
        """Real actions: the lattice's u, ascending; else empty."""
        return self.value_model.lattice_u

    # -- the training set ---------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self.store.size[0])

    @property
    def points(self) -> np.ndarray:
        return self.store.points[: self.n]

    @property
    def values(self) -> np.ndarray:
        return self.store.values[: self.n]

    @property
    def reason_counts(self) -> np.ndarray:
        """Predictions that training made, per reason code (an index into REASONS)."""
        return self.store.reason_counts

    @property
    def r_min(self) -> float:
        return float(self.store.rewards[0])

    @r_min.setter
    def r_min(self, value: float) -> None:
        self.store.rewards[0] = value

    @property
    def r_max(self) -> float:
        return float(self.store.rewards[1])

    @r_max.setter
    def r_max(self, value: float) -> None:
        self.store.rewards[1] = value

    @property
    def q_bounds(self) -> tuple[float, float]:
        with held():
            return kernels.q_bounds(self.store, self.params)

    @property
    def model(self) -> kernels.Model:
        """Everything the kernels need, as one bundle (rebuilt when an array grows)."""
        return kernels.Model(self.store, self.index.bundle, self.params)

    def add(self, x, q: float) -> None:
        """Append one raw training point; x = (d, w, θ, a), each in [0, 1]."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (N_INPUTS,) or not np.all(np.isfinite(x)) or x.min() < 0 or x.max() > 1:
            raise ValueError(f"x={x.tolist()}: must be 4 finite numbers in [0, 1]")
        if not math.isfinite(q):
            raise ValueError(f"q={q}: must be finite")
        self.reserve(1)
        with held():
            kernels.append_point(self.model, tuple(float(v) for v in x), float(q))

    def reserve(self, new_points: int) -> None:
        """Room for `new_points` more training points, in the set and in the index."""
        n, size = self.n, self.n + new_points
        if size > len(self.store.values):
            cap = max(size, 2 * len(self.store.values))
            points, values = np.empty((cap, N_INPUTS)), np.empty(cap)
            points[:n] = self.store.points[:n]
            values[:n] = self.store.values[:n]
            self.store = self.store._replace(points=points, values=values)
        self.index.reserve(n, new_points)

    # -- what the value model answers (or refuses, in one line naming its kind) ---------------
    def query_input(self, obs, action) -> np.ndarray:
        """HEDGER's input x at observation obs for an action (e.g. (d, w, θ, a))."""
        return self.value_model.query_input(obs, action)

    def predict(self, x) -> Prediction:
        """Algorithm 1: the safe value at the raw input x, with the neighbours and weights."""
        return self.value_model.predict(x)

    def batch(self, obs) -> kernels.Batch:
        """Predictions of every action at one state, with what `update` needs to reuse them."""
        return self.value_model.batch(obs)

    def q_values(self, obs) -> np.ndarray:
        """Predicted Q of every action at one state, as one batched query (real actions: of the
        lattice points `lattice_u`, in ascending u)."""
        return self.value_model.q_values_with_reasons(obs)[0]

    def q_values_with_reasons(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """The batched query, with each action's reason code (an index into REASONS)."""
        return self.value_model.q_values_with_reasons(obs)

    def action_values(self, pose, task=None) -> tuple[np.ndarray, np.ndarray]:
        """Q of every action at `pose` (afterstates: r(s, a) + γ·V̂(p'(s, a))), with reasons;
        `task` defaults to the corridor the model was built for."""
        return self.value_model.action_values(pose, task)

    def state_value(self, pose, task=None) -> tuple[float, bool]:
        """The greedy value at `pose` and whether every prediction behind it fell back."""
        return self.value_model.state_value(pose, task)

    def best_action(self, obs) -> kernels.Best:
        """Real actions: the maximiser at obs (docs/design.md §6.1)."""
        return self.value_model.best_action(obs)

    def best_move(self, pose, task=None) -> tuple[float, float, bool]:
        """Afterstates with real actions: the maximiser of r + γ·V̂(p'(s, u)) at `pose`, as
        (u, its value, whether a lattice point was `ok`)."""
        return self.value_model.best_move(pose, task)

    def greedy_value(self, obs) -> tuple[float, bool]:
        """Real actions: max over u of Q(obs, u), and whether it is an `ok` prediction."""
        return self.value_model.greedy_value(obs)

    def update(
        self, obs, action, reward: float, next_obs, terminal: bool, batch=None
    ) -> Prediction:
        """Algorithm 2 on one transition; returns the prediction used for q_t. `batch`, if
        given, is `self.batch(obs)` (discrete) or `self.best_action(obs).scope` (real actions)
        made just before: it stands in for q_t's query when it still holds (same set, same
        bounds), bit for bit. `action` is the discrete action's index, or the real u."""
        if not math.isfinite(reward):
            raise ValueError(f"reward={reward}: must be finite")
        return self.value_model.update(obs, action, reward, next_obs, terminal, batch)

    # -- the agent interface --------------------------------------------------------------------
    def explore(self, obs, pose, geometry, epsilon, rng):
        return self.value_model.explore(obs, pose, geometry, epsilon, rng)

    def greedy(self, obs, pose, geometry, rng):
        return self.value_model.greedy(obs, pose, geometry, rng)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None):
        return self.value_model.learn(obs, action, reward, next_obs, terminal, pose)

    def train_episode(self, env, teacher, epsilon, rng, k=0) -> Episode:
        return self.value_model.train_episode(env, teacher, epsilon, rng, k)

    def eval_episode(self, env, noise, rng, record) -> Episode:
        return self.value_model.eval_episode(env, noise, rng, record)

    def save(self, path) -> None:
        """What the Q-value map and the ladder need: the training set, the reward range and
        which value model learned them."""
        np.savez_compressed(
            path,
            points=self.points,
            values=self.values,
            reward_range=np.array([self.r_min, self.r_max]),
            value_model=np.array(self.value_model.key),
        )

    def restore(self, data) -> None:
        """The training set and reward range that `save` wrote (arrays by name); a file of
        another value model is refused (files from before it was recorded are taken as is)."""
        if "value_model" in getattr(data, "files", data):
            kept = str(data["value_model"])
            if kept != self.value_model.key:
                raise ValueError(
                    f"restore: the file holds the {kept} model's points, not "
                    f"{self.value_model.label()}'s"
                )
        points = np.ascontiguousarray(data["points"], dtype=np.float64)
        values = np.ascontiguousarray(data["values"], dtype=np.float64)
        self.reserve(len(points))
        with held():
            kernels.append_points(self.model, points, values)
        self.r_min, self.r_max = (float(v) for v in data["reward_range"])
