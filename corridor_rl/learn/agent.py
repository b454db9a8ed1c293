"""The one interface the experiment drives every agent through, and the one Python episode loop.

The experiment loop (`run.experiment`) knows nothing of the agent it drives (Stable-Baselines3's
`learn()` is the model): it asks for a training episode, an evaluation episode and, at the end,
to save what was learned. `Agent` answers the first two with a plain Python loop over the
environment, built from four small questions a subclass answers:

- `explore(obs, pose, geometry, epsilon, rng)`: the action to take while the agent drives in
  training, bump avoidance included (the action actually taken is the one learned from);
- `greedy(obs, pose, geometry, rng)`: its choice in evaluation, before noise and bump avoidance;
- `learn(obs, action, reward, next_obs, terminal, pose)`: one transition from `pose`, whoever
  drove;
- `save(path)`: what a report needs later (nothing, by default).

HEDGER overrides the two episode methods with its compiled episodes where they apply (the
supplied teacher or none, and every evaluation), which draw the same numbers in the same order
as this loop (tests/test_episodes.py holds them equal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from corridor_rl.common.schema import REASONS
from corridor_rl.common.signals import held
from corridor_rl.sim.actions import (
    ActionModule,
    avoid_bump,
    epsilon_greedy_action,
    greedy_action,
)


@dataclass
class Episode:
    steps: int
    success: bool
    ret: float
    poses: list | None = None  # every pose, start included, when the episode was recorded


class Agent:
    """A learner (or a fixed controller) as the experiment sees it."""

    saved_as: str | None = None  # the file `save` writes in the run directory, if any

    def __init__(self):
        self.n = 0  # training points (transitions learned from)
        self.reason_counts = np.zeros(len(REASONS), dtype=np.int64)  # predictions, by reason
        self.r_min = self.r_max = 0.0  # the reward range seen, for the Q bounds

    # -- what a subclass answers ----------------------------------------------------------------
    def explore(self, obs, pose, geometry, epsilon: float, rng: np.random.Generator):
        raise NotImplementedError

    def greedy(self, obs, pose, geometry, rng: np.random.Generator):
        raise NotImplementedError

    def learn(self, obs, action, reward: float, next_obs, terminal: bool, pose=None) -> None:
        """One transition from `pose` (where it started, for learners that look ahead)."""
        raise NotImplementedError

    def save(self, path) -> None:
        """Write what was learned to `path` (named by `saved_as`); nothing by default."""

    @property
    def fallbacks(self) -> dict[str, int]:
        """How often each refusal happened among the predictions that training made."""
        return {name: int(c) for name, c in zip(REASONS[1:], self.reason_counts[1:], strict=True)}

    @property
    def q_bounds(self) -> tuple[float, float]:
        return (0.0, 0.0)

    # -- the one Python episode loop --------------------------------------------------------------
    def train_episode(self, env, teacher, epsilon: float, rng: np.random.Generator, k: int = 0):
        """One training round from the start pose, learning from every transition. `teacher`
        drives in phase one (its k-th round); None: the agent drives, `explore` choosing. The
        environment's action space decides, once (`ActionModule`), whether actions are indices
        or real u; the discrete path draws exactly what it always drew."""
        with held():  # signals wait for the episode's end, as in the compiled episodes
            return self._train_loop(env, teacher, epsilon, rng, k)

    def _train_loop(self, env, teacher, epsilon, rng, k) -> Episode:
        actions = ActionModule.of(env)
        obs, info = env.reset() if teacher is None else teacher.start(env, k)
        ret, steps = 0.0, 0
        while True:
            pose = info["pose"]
            if teacher is None:
                action = self.explore(obs, pose, env.geometry, epsilon, rng)
            else:
                action = teacher.act(actions, pose, env.geometry, rng)  # bump avoidance included
                if action is None:  # a demonstration that ended short of the goal
                    return Episode(steps, False, ret)
            next_obs, reward, terminated, truncated, info = env.step(actions.for_env(action))
            self.learn(obs, action, reward, next_obs, terminated, pose)
            ret += reward
            steps += 1
            obs = next_obs
            if terminated or truncated:
                return Episode(steps, bool(terminated), ret)

    def eval_episode(self, env, noise: float, rng: np.random.Generator, record: bool) -> Episode:
        """Greedy control with action noise (a uniform action with probability `noise`), then
        bump avoidance; nothing is learned. `record` keeps every pose, for Figure 5."""
        with held():
            return self._eval_loop(env, noise, rng, record)

    def _eval_loop(self, env, noise, rng, record) -> Episode:
        actions = ActionModule.of(env)
        obs, info = env.reset()
        ret, steps = 0.0, 0
        poses = [info["pose"]] if record else None
        while True:
            pose = info["pose"]
            if rng.random() < noise:
                action = actions.random(rng)
            else:
                action = self.greedy(obs, pose, env.geometry, rng)
            action = actions.avoid_bump(action, pose, env.geometry, rng)
            obs, reward, terminated, truncated, info = env.step(actions.for_env(action))
            ret += reward
            steps += 1
            if record:
                poses.append(info["pose"])
            if terminated or truncated:
                return Episode(steps, bool(terminated), ret, poses)


class ValueAgent(Agent):
    """An agent that acts on `q_values(obs)`, its predicted Q of each discrete action:
    ε-greedy in training, greedy in evaluation, ties broken uniformly (docs/design.md §2)."""

    def q_values(self, obs) -> np.ndarray:
        raise NotImplementedError

    def explore(self, obs, pose, geometry, epsilon, rng):
        action = epsilon_greedy_action(self.q_values(obs), epsilon, rng)
        return avoid_bump(action, pose, geometry, rng)  # the action actually taken

    def greedy(self, obs, pose, geometry, rng):
        return greedy_action(self.q_values(obs), rng)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None):
        self.update(obs, action, reward, next_obs, terminal)
