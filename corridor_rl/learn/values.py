"""HEDGER's value models: one class per kind of value it learns, chosen once from the config.

Stable-Baselines3's policies are the model (one class per case, Box against Discrete decided
once): `Hedger` holds the training set, the index and the settings, and one `ValueModel`, which
owns the rest: its inputs, the compiled entry points it calls, what the agent interface asks
(explore, greedy, learn, the training and evaluation episodes) and its refusals. Each model
declares what selects it (`values`, `action_input`, `actions`: the config's agent.values,
agent.action_input and env.actions), which teachers it can learn from, and whether the value
ladder climbs it; the config check (`learn.registry.check_combination`) and the report read
those declarations. docs/design.md §3.1 lists the kinds and how to add one.

- `TurnQ`: Q over (s, a), a = (i+1)/n on the lattice of turns (the report's learner, §3);
- `RealQ`: Q over (s, u), real actions maximised by the lattice then Brent's method (§6.1);
- `AfterstateV`: V over the position after the move, actions chosen by lookahead (§6.4);
- `DirectionQ`: Q over (d, w, θ′), the direction of motion after the turn (§6.5);
- `RealAfterstateV`: V over afterstates with real actions, the maximiser on the lookahead (§6.6).
"""

from __future__ import annotations

import math
from typing import ClassVar, NamedTuple

import numpy as np

from corridor_rl import kernels
from corridor_rl.common.checks import ConfigError
from corridor_rl.common.schema import REASONS
from corridor_rl.common.signals import held
from corridor_rl.learn.agent import Agent, Episode
from corridor_rl.sim.actions import (
    avoid_bump,
    avoid_bump_u,
    epsilon_greedy_action,
    greedy_action,
    random_u,
)

__all__ = ["VALUE_MODELS", "Prediction", "ValueModel", "bandwidth_scales", "model_for", "same_task"]


class Prediction(NamedTuple):
    q: float
    neighbors: np.ndarray  # indices into the training set; empty when HEDGER fell back
    weights: np.ndarray
    reason: str


NO_NEIGHBOURS = (np.empty(0, dtype=np.int64), np.empty(0))


def _state(obs) -> tuple[float, float, float]:
    return float(obs[0]), float(obs[1]), float(obs[2])


def _pose(pose) -> tuple[float, float, float]:
    return float(pose[0]), float(pose[1]), float(pose[2])


def same_task(a: kernels.Task, b: kernels.Task) -> bool:
    """Whether two corridors give the same moves and rewards (the step limit aside)."""
    ga, gb = a.geometry, b.geometry
    return (
        ga[:6] == gb[:6]
        and np.array_equal(ga.obstacles, gb.obstacles)
        and a.goal_reward == b.goal_reward
    )


class ValueModel:
    """What one kind of HEDGER value learns and how the agent acts on it. A method a kind cannot
    answer refuses with one line naming the kind (`refuse`)."""

    key: ClassVar[str]  # its name in hedger.npz
    name: ClassVar[str]  # what it learns, in words
    values: ClassVar[str] = "action"  # selected by agent.values,
    action_input: ClassVar[str] = "turn"  # agent.action_input
    actions: ClassVar[str] = "discrete"  # and env.actions
    teachers: ClassVar[tuple[str, ...]] = ("supplied", "scripted", "demos")  # phase one's
    ladder: ClassVar[bool] = False  # whether report/ladder.py climbs its runs
    inputs: ClassVar[tuple[str, ...]]  # its regression inputs (one bandwidth each, at most)
    marker: ClassVar[object]  # the compiled episodes' kind (kernels.KINDS)
    needs_task: ClassVar[bool] = False  # whether it needs the corridor when built

    def __init__(self, hedger, n_actions: int, task: kernels.Task | None):
        if self.needs_task and task is None:
            raise ValueError(f"{self.label()}: needs the corridor it looks ahead in (task=...)")
        self.h = hedger
        self.n_actions = n_actions
        self.task = task
        self.lattice_u = np.empty(0)
        self.action_inputs = (np.arange(n_actions, dtype=np.float64) + 1.0) / n_actions

    @classmethod
    def label(cls) -> str:
        """The kind in words, with the config that selects it."""
        chosen = [f"env.actions={cls.actions}"] if cls.actions != "discrete" else []
        if cls.values != "action":
            chosen.insert(0, f"agent.values={cls.values}")
        if cls.action_input != "turn":
            chosen.insert(0, f"agent.action_input={cls.action_input}")
        return f"{cls.name} ({', '.join(chosen) or 'the default'})"

    def refuse(self, what: str, instead: str):
        raise ValueError(f"Hedger.{what}: not for {self.label()}; {instead}")

    def _task(self, task) -> kernels.Task:
        if task is None:
            if self.task is None:
                raise ValueError(f"{self.label()}: no corridor given (task=...)")
            return self.task
        return task

    # -- Algorithm 1 --------------------------------------------------------------------------
    def query_input(self, obs, action) -> np.ndarray:
        self.refuse("query_input", "it has no input per action")

    def predict(self, x) -> Prediction:
        self.refuse("predict", "no prediction at a raw input")

    def batch(self, obs) -> kernels.Batch:
        self.refuse("batch", "use q_values(obs)")

    def q_values_with_reasons(self, obs) -> tuple[np.ndarray, np.ndarray]:
        self.refuse("q_values", "use action_values(pose)")

    def action_values(self, pose, task=None) -> tuple[np.ndarray, np.ndarray]:
        """Q of every action at `pose`, with each prediction's reason."""
        g = self._task(task).geometry
        with held():
            obs = kernels.observe3(*_pose(pose), g)
        return self.q_values_with_reasons(obs)

    def best_action(self, obs) -> kernels.Best:
        self.refuse("best_action", "only real actions (env.actions=continuous) need a maximiser")

    def greedy_value(self, obs) -> tuple[float, bool]:
        self.refuse("greedy_value", "only real actions (env.actions=continuous) need a maximiser")

    def best_move(self, pose, task=None) -> tuple[float, float, bool]:
        self.refuse("best_move", "only afterstates with real actions maximise the lookahead")

    def state_value(self, pose, task=None) -> tuple[float, bool]:
        """max over the actions at `pose`, and whether every prediction fell back."""
        q, reasons = self.action_values(pose, task)
        return float(q.max()), bool(np.all(reasons != kernels.OK))

    # -- Algorithm 2 --------------------------------------------------------------------------
    def update(self, obs, action, reward, next_obs, terminal, batch=None) -> Prediction:
        self.refuse("update", "use learn(obs, action, reward, next_obs, terminal, pose)")

    # -- the agent interface ------------------------------------------------------------------
    def explore(self, obs, pose, geometry, epsilon, rng):
        action = epsilon_greedy_action(self.q_values_with_reasons(obs)[0], epsilon, rng)
        return avoid_bump(action, pose, geometry, rng)  # the action actually taken

    def greedy(self, obs, pose, geometry, rng):
        return greedy_action(self.q_values_with_reasons(obs)[0], rng)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None) -> None:
        self.update(obs, action, reward, next_obs, terminal)

    def train_episode(self, env, teacher, epsilon, rng, k=0) -> Episode:
        """The whole episode runs compiled with the supplied teacher or none; the scripted and
        demonstration teachers go through the Python loop, which draws the same numbers in the
        same order."""
        self._check_env(env)
        if teacher is not None and teacher.name != "supplied":
            return Agent.train_episode(self.h, env, teacher, epsilon, rng, k)
        _, info = env.reset()  # the start heading comes from the environment's own generator
        self.h.reserve(env.max_steps)  # the kernel appends one point per step
        with held():  # a Ctrl-C waits for the episode's end (see signals.py)
            steps, terminated, ret = kernels.train_episode(
                self.h.model, env.task, info["pose"], rng, teacher is not None, float(epsilon),
                self.marker,
            )  # fmt: skip
        return Episode(int(steps), bool(terminated), float(ret))

    def eval_episode(self, env, noise, rng, record) -> Episode:
        self._check_env(env)
        _, info = env.reset()
        buffer = np.empty((env.max_steps + 1 if record else 0, 3))
        with held():
            steps, terminated, ret = kernels.eval_episode(
                self.h.model, env.task, info["pose"], rng, float(noise), buffer, self.marker
            )
        poses = [tuple(p) for p in buffer[: steps + 1].tolist()] if record else None
        return Episode(int(steps), bool(terminated), float(ret), poses)

    def _check_env(self, env) -> None:
        """An episode in another corridor than the one the model was built for is refused."""
        if env.actions != self.actions:
            raise ValueError(f"{self.label()}: takes env.actions={self.actions}, not {env.actions}")
        if self.task is not None and not same_task(self.task, env.task):
            raise ValueError(
                f"{self.label()}: this episode's corridor is not the one it was built for"
            )


class TurnQ(ValueModel):
    """Q over (s, a), a = (i+1)/n: the report's learner (docs/design.md §3)."""

    key = "turn"
    name = "Q over (s, a)"
    ladder = True
    inputs = ("d", "w", "θ", "a")
    marker = kernels.TURN

    def query_input(self, obs, action) -> np.ndarray:
        """HEDGER's input x = (d, w, θ, a) at observation obs: a = (i+1)/n_actions."""
        return np.array([obs[0], obs[1], obs[2], self.action_inputs[action]], dtype=np.float64)

    def predict(self, x) -> Prediction:
        """The safe Q-value at x = (d, w, θ, a), with the neighbours and weights it used."""
        x = np.asarray(x, dtype=np.float64)
        with held():
            batch = kernels.predict_actions(self.h.model, _state(x), x[3:4].copy())
        q, reason = float(batch.q[0]), int(batch.reasons[0])
        if reason != kernels.OK:
            return Prediction(q, *NO_NEIGHBOURS, REASONS[reason])
        with held():
            ids, w = kernels.neighbours_and_weights(batch.cands, float(x[3]), self.h.params)
        return Prediction(q, ids, w, REASONS[reason])

    def batch(self, obs) -> kernels.Batch:
        """Predictions of every action at one state, with what `update` needs to reuse them."""
        with held():
            return kernels.predict_actions(self.h.model, _state(obs), self.action_inputs)

    def q_values_with_reasons(self, obs) -> tuple[np.ndarray, np.ndarray]:
        b = self.batch(obs)
        return b.q, b.reasons

    def update(self, obs, action, reward, next_obs, terminal, batch=None) -> Prediction:
        """Algorithm 2 (`kernels.learn`); `batch`, if given, is `batch(obs)` made just before."""
        self.h.reserve(1)
        transition = (_state(obs), int(action), float(reward), _state(next_obs), bool(terminal))
        with held():
            q_t, reason, ids, w = kernels.learn(
                self.h.model, transition, kernels.no_batch() if batch is None else batch
            )
        return Prediction(float(q_t), ids, w, REASONS[reason])


class RealQ(TurnQ):
    """Q over (s, u), u in [-1, 1], the input a = (u + 1)/2; the greedy u and Algorithm 2's q'
    by the lattice, then Brent's bounded method (docs/design.md §6.1)."""

    key = "real"
    name = "Q over (s, u)"
    actions = "continuous"
    teachers = ("supplied",)
    ladder = True
    marker = kernels.REAL

    def __init__(self, hedger, n_actions, task):
        super().__init__(hedger, n_actions, task)
        # the lattice u_i, ascending; inputs a = (u+1)/2, evenly spaced (the bins need it)
        self.lattice_u = np.sort([kernels.lattice_u(i, n_actions) for i in range(n_actions)])
        self.action_inputs = np.array([kernels.action_input(u) for u in self.lattice_u])

    def query_input(self, obs, action) -> np.ndarray:
        """x = (d, w, θ, a) with a = (u+1)/2 for real action u."""
        a = kernels.action_input(float(action))
        return np.array([obs[0], obs[1], obs[2], a], dtype=np.float64)

    def q_values_with_reasons(self, obs):
        """Q of the lattice points `lattice_u`, in ascending u."""
        return super().q_values_with_reasons(obs)

    def action_values(self, pose, task=None):
        self.refuse("action_values", "real actions are not a list: use best_action(obs)")

    def best_action(self, obs) -> kernels.Best:
        """The maximiser at obs: the lattice, then Brent's bounded method around the best `ok`
        lattice point (`kernels.maximise`). Its `reason` is not OK when no lattice point is."""
        with held():
            return kernels.maximise(self.h.model, _state(obs))

    def greedy_value(self, obs) -> tuple[float, bool]:
        """max over u of Q(obs, u) by the maximiser, and whether it is an `ok` prediction."""
        best = self.best_action(obs)
        return float(best.q), bool(best.reason == kernels.OK)

    def state_value(self, pose, task=None) -> tuple[float, bool]:
        with held():
            obs = kernels.observe3(*_pose(pose), self._task(task).geometry)
        best = self.best_action(obs)
        return float(best.q), bool(best.reason != kernels.OK)

    def update(self, obs, action, reward, next_obs, terminal, batch=None) -> Prediction:
        """Algorithm 2 with real u (`kernels.learn_u`); `batch`, if given, is
        `best_action(obs).scope` made just before."""
        u = float(action)
        if not (math.isfinite(u) and -1.0 <= u <= 1.0):
            raise ValueError(f"action={action}: must be a real u in [-1, 1]")
        self.h.reserve(1)
        transition = (_state(obs), u, float(reward), _state(next_obs), bool(terminal))
        scope = kernels.no_scope() if batch is None else batch
        with held():
            q_t, reason, ids, w = kernels.learn_u(self.h.model, transition, scope)
        return Prediction(float(q_t), ids, w, REASONS[reason])

    def explore(self, obs, pose, geometry, epsilon, rng):
        """As the compiled loop: a uniform u with probability ε, else greedy; then bumps."""
        u = random_u(rng) if rng.random() < epsilon else self.greedy(obs, pose, geometry, rng)
        return avoid_bump_u(u, pose, geometry, rng)

    def greedy(self, obs, pose, geometry, rng):
        with held():
            return float(kernels.greedy_u(self.h.model, _state(obs), rng)[0])


class AfterstateV(ValueModel):
    """V over (d, w) of the position after the move; Q(s, a) = r + γ·V̂(p'(s, a)) by lookahead
    through the robot's own motion (docs/design.md §6.4). Points are stored as (d, w, 0, 0)."""

    key = "afterstate"
    name = "V over afterstates"
    ladder = True
    values = "afterstate"
    inputs = ("d", "w")
    marker = kernels.AFTERSTATE
    learn_at = staticmethod(kernels.learn_v)  # Algorithm 2 at the pose the move started from
    needs_task = True

    def predict(self, x) -> Prediction:
        """V̂ at the position x = (d, w, ...) (the rest ignored), with its neighbours."""
        x = np.asarray(x, dtype=np.float64)
        with held():
            v, reason, cands = kernels.predict_low(
                self.h.model, (float(x[0]), float(x[1]), 0.0), 2, kernels._scratch_low(3)
            )
            ids, w = kernels._low_neighbours(cands, reason, self.h.params.h2)
        return Prediction(float(v), ids, w, REASONS[int(reason)])

    def action_values(self, pose, task=None) -> tuple[np.ndarray, np.ndarray]:
        """r(s, a) + γ·V̂(p'(s, a)) of every action at `pose`, with each prediction's reason."""
        task = self._task(task)
        reasons = np.empty(task.geometry.n_actions, dtype=np.int64)
        with held():
            q = kernels.lookahead(self.h.model, _pose(pose), task, reasons)
        return q, reasons

    def explore(self, obs, pose, geometry, epsilon, rng):
        action = epsilon_greedy_action(self.action_values(pose)[0], epsilon, rng)
        return avoid_bump(action, pose, geometry, rng)

    def greedy(self, obs, pose, geometry, rng):
        return greedy_action(self.action_values(pose)[0], rng)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None) -> None:
        if pose is None:
            self.refuse("learn", "it learns at the pose the move started from (pose=...)")
        self.h.reserve(1)
        with held():
            self.learn_at(self.h.model, _pose(pose), float(reward), self.task, kernels.NOTHING_MADE)


class DirectionQ(ValueModel):
    """Q over (d, w, θ′), θ′ = (θ − (i+1)/n) mod 1 the angle to the target after the turn
    (docs/design.md §6.5). Points are stored as (d, w, θ′, 0)."""

    key = "direction"
    name = "Q over the direction of motion"
    ladder = True
    action_input = "direction"
    inputs = ("d", "w", "θ′")
    marker = kernels.DIRECTION

    def query_input(self, obs, action) -> np.ndarray:
        """x = (d, w, θ′ of the action, 0)."""
        theta = kernels.direction(_state(obs), int(action), self.n_actions)
        return np.array([obs[0], obs[1], theta, 0.0], dtype=np.float64)

    def predict(self, x) -> Prediction:
        """Q̂ at x = (d, w, θ′, ...) (the rest ignored), with its neighbours."""
        x = np.asarray(x, dtype=np.float64)
        with held():
            q, reason, cands = kernels.predict_low(
                self.h.model, _state(x), 3, kernels._scratch_low(4)
            )
            ids, w = kernels._low_neighbours(cands, reason, self.h.params.h2)
        return Prediction(float(q), ids, w, REASONS[int(reason)])

    def q_values_with_reasons(self, obs) -> tuple[np.ndarray, np.ndarray]:
        with held():
            return kernels.predict_directions(self.h.model, _state(obs), self.n_actions)

    def update(self, obs, action, reward, next_obs, terminal, batch=None) -> Prediction:
        """Algorithm 2 over (d, w, θ′) (`kernels.learn_direction`); `batch` is not used."""
        self.h.reserve(1)
        transition = (_state(obs), int(action), float(reward), _state(next_obs), bool(terminal))
        with held():
            q_t, reason = kernels.learn_direction(self.h.model, transition, self.n_actions)
        return Prediction(float(q_t), *NO_NEIGHBOURS, REASONS[reason])


class RealAfterstateV(AfterstateV):
    """V over (d, w) of the position after the move, with real actions: the action maximises
    r + γ·V̂(p'(s, u)) over u in [-1, 1] by the lattice, then Brent's bounded method (the
    maximiser of docs/design.md §6.1 on the lookahead), and Algorithm 2's target is that
    maximum (§6.6)."""

    key = "afterstate_real"
    name = "V over afterstates with real actions"
    actions = "continuous"
    teachers = ("supplied",)
    marker = kernels.REAL_AFTERSTATE
    learn_at = staticmethod(kernels.learn_v_u)  # Algorithm 2 with the maximiser over u

    def __init__(self, hedger, n_actions, task):
        super().__init__(hedger, n_actions, task)
        self.lattice_u = np.sort([kernels.lattice_u(i, n_actions) for i in range(n_actions)])
        self.action_inputs = np.array([kernels.action_input(u) for u in self.lattice_u])

    def q_values_with_reasons(self, obs):
        self.refuse("q_values", "use best_move(pose)")

    def action_values(self, pose, task=None):
        self.refuse("action_values", "real actions are not a list: use best_move(pose)")

    def best_move(self, pose, task=None) -> tuple[float, float, bool]:
        """The maximiser at `pose`: (u, r + γ·V̂(p'(s, u)), whether a lattice point was `ok`)."""
        with held():
            u, q, reason, _, _ = kernels.maximise_v(self.h.model, _pose(pose), self._task(task))
        return float(u), float(q), bool(reason == kernels.OK)

    def state_value(self, pose, task=None) -> tuple[float, bool]:
        _, q, ok = self.best_move(pose, task)
        return q, not ok

    def explore(self, obs, pose, geometry, epsilon, rng):
        """As the compiled loop: a uniform u with probability ε, else greedy; then bumps."""
        u = random_u(rng) if rng.random() < epsilon else self.greedy(obs, pose, geometry, rng)
        return avoid_bump_u(u, pose, geometry, rng)

    def greedy(self, obs, pose, geometry, rng):
        with held():
            return float(kernels.greedy_v_u(self.h.model, _pose(pose), self.task, rng)[0])


VALUE_MODELS: tuple[type[ValueModel], ...] = (
    TurnQ,
    RealQ,
    AfterstateV,
    DirectionQ,
    RealAfterstateV,
)


def bandwidth_scales(config, model: type[ValueModel]) -> tuple[float, float, float, float]:
    """The distance scales of agent.bandwidth for `model` (`HedgerConfig.scales`): one number,
    or one per input of the model; a `ConfigError` naming the inputs otherwise."""
    n = len(model.inputs)
    given = config.bandwidths
    if len(given) not in (1, n):
        raise ConfigError(
            "agent.bandwidth",
            list(given),
            f"one number, or {n} for {model.name} (one per input: {', '.join(model.inputs)})",
        )
    return config.scales(n)


def model_for(values: str, action_input: str, actions: str) -> type[ValueModel]:
    """The value model that agent.values, agent.action_input and env.actions select; a
    `ConfigError` naming what the models take otherwise."""
    for model in VALUE_MODELS:
        if (model.values, model.action_input, model.actions) == (values, action_input, actions):
            return model
    pairs = [m for m in VALUE_MODELS if (m.values, m.action_input) == (values, action_input)]
    if not pairs:
        inputs = sorted({m.action_input for m in VALUE_MODELS if m.values == values})
        raise ConfigError(
            "agent.action_input",
            action_input,
            f"with agent.values={values} must be one of {', '.join(inputs)}",
        )
    key, value = (
        ("agent.values", values) if values != "action" else ("agent.action_input", action_input)
    )
    takes = ", ".join(sorted({m.actions for m in pairs}))
    raise ConfigError(key, value, f"{pairs[0].name} takes env.actions={takes}, not {actions}")
