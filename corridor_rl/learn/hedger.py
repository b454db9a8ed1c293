"""HEDGER: Q-learning with locally weighted regression that refuses to extrapolate.

Smart and Kaelbling, "Practical reinforcement learning in continuous spaces" (ICML 2000) and
"Effective reinforcement learning for mobile robots" (ICRA 2002); the independent variable hull
is Boyan and Moore's "Generalization in reinforcement learning: safely approximating the value
function" (NIPS 1994). docs/design.md §3 states the rules.

Algorithm 1 is `kernels.predict_actions` and Algorithm 2 is `kernels.learn`, each written step
by step with the spec's numbers; they run compiled because they run 13 times per training step.
This class owns the training set, the index and the settings, hands them to the kernels as one
`kernels.Model` bundle, and makes room before a kernel appends points.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from corridor_rl import kernels
from corridor_rl.common.checks import is_int, require
from corridor_rl.common.schema import REASONS
from corridor_rl.common.signals import held
from corridor_rl.learn.agent import Episode, ValueAgent
from corridor_rl.learn.config import N_INPUTS, HedgerConfig
from corridor_rl.learn.neighbors import NeighborIndex
from corridor_rl.sim.actions import avoid_bump, epsilon_greedy_action, greedy_action
from corridor_rl.sim.config import ACTIONS

__all__ = ["Hedger", "Prediction"]


class Prediction(NamedTuple):
    q: float
    neighbors: np.ndarray  # indices into the training set; empty when HEDGER fell back
    weights: np.ndarray
    reason: str


class Hedger(ValueAgent):
    """The HEDGER Q-function over (observation, action) with its training set. Its counters
    (`n`, `reason_counts`, the reward range) live in the compiled store, so it does not call
    `Agent.__init__`."""

    saved_as = "hedger.npz"

    def __init__(self, config: HedgerConfig, n_actions: int, actions: str = "discrete"):
        require(
            is_int(n_actions) and n_actions >= 2, "n_actions", n_actions, "must be an integer >= 2"
        )
        require(actions in ACTIONS, "actions", actions, f"must be one of {', '.join(ACTIONS)}")
        self.config = config
        self.n_actions = n_actions
        self.continuous = actions == "continuous"
        self.afterstate = config.values == "afterstate"
        self.directions = config.action_input == "direction"
        if (self.afterstate or self.directions) and self.continuous:
            raise ValueError("agent.values and agent.action_input: take discrete actions")
        self.kind = (  # which episode loops: real u, afterstates, directions, or Q over (s, a)
            kernels.CONTINUOUS if self.continuous
            else kernels.AFTERSTATE if self.afterstate
            else kernels.DIRECTION if self.directions
            else kernels.DISCRETE
        )  # fmt: skip
        self.task: kernels.Task | None = None  # the corridor of the last episode (lookahead)
        if self.continuous:
            # docs/design.md §6.1: the lattice u_i, ascending; inputs a = (u+1)/2, evenly spaced.
            self.lattice_u = np.sort([kernels.lattice_u(i, n_actions) for i in range(n_actions)])
            self.action_inputs = np.array([kernels.action_input(u) for u in self.lattice_u])
        else:
            self.lattice_u = np.empty(0)
            self.action_inputs = (np.arange(n_actions, dtype=np.float64) + 1.0) / n_actions
        self.index = NeighborIndex(config.index, config.radius)  # owns D and D²
        inv_spacing, reach = kernels.action_reach(self.action_inputs, self.index.radius2)
        self.params = kernels.Params(
            action_inputs=self.action_inputs,
            lattice_u=self.lattice_u,
            inv_spacing=inv_spacing,
            reach=reach,
            radius2=self.index.radius2,
            h2=config.h2,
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

    def query_input(self, obs, action) -> np.ndarray:
        """HEDGER's input x = (d, w, θ, a) at observation obs: a = (i+1)/n_actions for discrete
        action i, a = (u+1)/2 for real action u."""
        a = kernels.action_input(float(action)) if self.continuous else self.action_inputs[action]
        return np.array([obs[0], obs[1], obs[2], a], dtype=np.float64)

    # -- Algorithm 1 --------------------------------------------------------------------------
    def predict(self, x) -> Prediction:
        """The safe Q-value at x = (d, w, θ, a), with the neighbours and weights it used."""
        x = np.asarray(x, dtype=np.float64)
        with held():
            batch = kernels.predict_actions(self.model, _state(x), x[3:4].copy())
        q, reason = float(batch.q[0]), int(batch.reasons[0])
        if reason != kernels.OK:
            return Prediction(q, np.empty(0, dtype=np.int64), np.empty(0), REASONS[reason])
        with held():
            ids, w = kernels.neighbours_and_weights(batch.cands, float(x[3]), self.params)
        return Prediction(q, ids, w, REASONS[reason])

    def batch(self, obs) -> kernels.Batch:
        """Predictions of every action at one state, with what `update` needs to reuse them."""
        with held():
            return kernels.predict_actions(self.model, _state(obs), self.action_inputs)

    def q_values(self, obs) -> np.ndarray:
        if self.afterstate:  # Q needs the pose to look ahead from, not the observation alone
            raise ValueError("agent.values=afterstate: use action_values(pose, task)")
        if self.directions:
            with held():
                return kernels.predict_directions(self.model, _state(obs), self.n_actions)[0]
        """Predicted Q of every action at one state, as one batched query (continuous: of the
        lattice points `lattice_u`, in ascending u)."""
        return self.batch(obs).q

    def q_values_with_reasons(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """The batched query, with each action's reason code (an index into REASONS)."""
        if self.directions:
            with held():
                return kernels.predict_directions(self.model, _state(obs), self.n_actions)
        b = self.batch(obs)
        return b.q, b.reasons

    # -- continuous actions (docs/design.md §6.1) --------------------------------------------------
    def best_action(self, obs) -> kernels.Best:
        """The maximiser at obs: the lattice, then Brent's bounded method around the best `ok`
        lattice point (`kernels.maximise`). Its `reason` is not OK when no lattice point is."""
        self._require_continuous("best_action")
        return kernels.maximise(self.model, _state(obs))

    def greedy_value(self, obs) -> tuple[float, bool]:
        """max over u of Q(obs, u) by the same maximiser, and whether it is an `ok` prediction."""
        best = self.best_action(obs)
        return float(best.q), bool(best.reason == kernels.OK)

    def _require_continuous(self, what: str) -> None:
        if not self.continuous:
            raise ValueError(f"{what}: only for actions='continuous'")

    # -- Algorithm 2 --------------------------------------------------------------------------
    def update(
        self, obs, action, reward: float, next_obs, terminal: bool, batch=None
    ) -> Prediction:
        """Learn from one transition; returns the prediction used for q_t. `batch`, if given,
        is `self.batch(obs)` (discrete) or `self.best_action(obs).scope` (continuous) made just
        before: it stands in for q_t's query when it still holds (same set, same bounds), bit
        for bit. `action` is the discrete action's index, or the real u."""
        if not math.isfinite(reward):
            raise ValueError(f"reward={reward}: must be finite")
        self.reserve(1)
        if self.continuous:
            u = float(action)
            if not (math.isfinite(u) and -1.0 <= u <= 1.0):
                raise ValueError(f"action={action}: must be a real u in [-1, 1]")
            transition = (_state(obs), u, float(reward), _state(next_obs), bool(terminal))
            scope = kernels.no_scope() if batch is None else batch
            q_t, reason, ids, w = kernels.learn_u(self.model, transition, scope)
            return Prediction(float(q_t), ids, w, REASONS[reason])
        transition = (_state(obs), int(action), float(reward), _state(next_obs), bool(terminal))
        if self.directions:
            with held():
                q_t, reason = kernels.learn_direction(self.model, transition, self.n_actions)
            return Prediction(float(q_t), np.empty(0, dtype=np.int64), np.empty(0), REASONS[reason])
        with held():
            q_t, reason, ids, w = kernels.learn(
                self.model, transition, kernels.no_batch() if batch is None else batch
            )
        return Prediction(float(q_t), ids, w, REASONS[reason])

    # -- afterstates (docs/design.md §6.4) ----------------------------------------------------
    def action_values(self, pose, task) -> tuple[np.ndarray, np.ndarray]:
        """r(s, a) + γ·V̂(p'(s, a)) of every action at `pose`, with each prediction's reason."""
        reasons = np.empty(task.geometry.n_actions, dtype=np.int64)
        with held():
            q = kernels.lookahead(self.model, tuple(float(v) for v in pose), task, reasons)
        return q, reasons

    def explore(self, obs, pose, geometry, epsilon, rng):
        if not self.afterstate:
            return super().explore(obs, pose, geometry, epsilon, rng)
        action = epsilon_greedy_action(self.action_values(pose, self.task)[0], epsilon, rng)
        return avoid_bump(action, pose, geometry, rng)

    def greedy(self, obs, pose, geometry, rng):
        if not self.afterstate:
            return super().greedy(obs, pose, geometry, rng)
        return greedy_action(self.action_values(pose, self.task)[0], rng)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None):
        if not self.afterstate:
            return super().learn(obs, action, reward, next_obs, terminal, pose)
        self.reserve(1)
        with held():
            kernels.learn_v(
                self.model,
                tuple(float(v) for v in pose),
                float(reward),
                self.task,
                kernels.NOTHING_MADE,
            )

    # -- the agent interface: compiled episodes where they apply -------------------------------
    def train_episode(self, env, teacher, epsilon, rng, k=0) -> Episode:
        """The whole episode runs compiled with the supplied teacher or none (continuous actions
        take only these); the scripted and demonstration teachers go through the Python loop,
        which draws the same numbers in the same order."""
        self.task = env.task
        if teacher is not None and teacher.name != "supplied":
            return super().train_episode(env, teacher, epsilon, rng, k)
        _, info = env.reset()  # the start heading comes from the environment's own generator
        self.reserve(env.max_steps)  # the kernel appends one point per step
        with held():  # a Ctrl-C waits for the episode's end (see signals.py)
            steps, terminated, ret = kernels.train_episode(
                self.model, env.task, info["pose"], rng, teacher is not None, float(epsilon),
                self.kind,
            )  # fmt: skip
        return Episode(int(steps), bool(terminated), float(ret))

    def eval_episode(self, env, noise, rng, record) -> Episode:
        self.task = env.task
        _, info = env.reset()
        buffer = np.empty((env.max_steps + 1 if record else 0, 3))
        with held():
            steps, terminated, ret = kernels.eval_episode(
                self.model, env.task, info["pose"], rng, float(noise), buffer, self.kind
            )
        poses = [tuple(p) for p in buffer[: steps + 1].tolist()] if record else None
        return Episode(int(steps), bool(terminated), float(ret), poses)

    def save(self, path) -> None:
        """What the Q-value map and the ladder need: the training set and the reward range."""
        np.savez_compressed(
            path,
            points=self.points,
            values=self.values,
            reward_range=np.array([self.r_min, self.r_max]),
        )

    def restore(self, data) -> None:
        """The training set and reward range that `save` wrote (arrays by name)."""
        points = np.ascontiguousarray(data["points"], dtype=np.float64)
        values = np.ascontiguousarray(data["values"], dtype=np.float64)
        self.reserve(len(points))
        with held():
            kernels.append_points(self.model, points, values)
        self.r_min, self.r_max = (float(v) for v in data["reward_range"])


def _state(obs) -> tuple[float, float, float]:
    return float(obs[0]), float(obs[1]), float(obs[2])
