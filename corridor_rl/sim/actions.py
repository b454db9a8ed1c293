"""The action module of docs/design.md §2: who picks the action, and how bumps are avoided.

Real actions (docs/design.md §6.1) have their own three: `supplied_u`, `random_u`, `avoid_bump_u`.
The rules are compiled (kernels.py), so that the compiled episode loops and any Python loop
draw the same random numbers in the same order; these wrappers return plain ints.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from corridor_rl import kernels
from corridor_rl.common.signals import held
from corridor_rl.kernels import FORWARD_TOL, Geometry

__all__ = [
    "FORWARD_TOL",
    "ActionModule",
    "avoid_bump",
    "avoid_bump_u",
    "epsilon_greedy_action",
    "greedy_action",
    "random_u",
    "supplied_action",
    "supplied_u",
]


def supplied_action(heading: float, geometry: Geometry, rng: np.random.Generator) -> int:
    """Phase one's controller: uniform among the actions whose new heading points forward."""
    with held():
        return int(kernels.supplied_action(heading, geometry, rng))


def greedy_action(q: np.ndarray, rng: np.random.Generator) -> int:
    """argmax of q, ties between equal best actions broken uniformly at random."""
    with held():
        return int(kernels.greedy_action(np.asarray(q, dtype=np.float64), rng))


def epsilon_greedy_action(q: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """With probability epsilon a uniformly random action, else greedy."""
    with held():
        return int(kernels.epsilon_greedy_action(np.asarray(q, dtype=np.float64), epsilon, rng))


def avoid_bump(action: int, pose, geometry: Geometry, rng: np.random.Generator) -> int:
    """Replace a blocked action by one drawn uniformly from the unblocked ones."""
    x, y, heading = pose
    pose = (float(x), float(y), float(heading))
    with held():
        return int(kernels.avoid_bump(int(action), pose, geometry, rng))


# -- real actions u in [-1, 1] (docs/design.md §6.1) -----------------------------------------------
def supplied_u(heading: float, rng: np.random.Generator) -> float:
    """Phase one's controller: the new heading uniform on (0, π); returns the turn u to it."""
    return float(kernels.supplied_u(float(heading), rng))


def random_u(rng: np.random.Generator) -> float:
    """u uniform on [-1, 1): ε-exploration and evaluation noise."""
    return float(kernels.random_u(rng))


def avoid_bump_u(u: float, pose, geometry: Geometry, rng: np.random.Generator) -> float:
    """Replace a blocked u by a uniform draw from the unblocked ones (bounded rejection
    sampling, see kernels.avoid_bump_u)."""
    x, y, heading = pose
    return float(
        kernels.avoid_bump_u(float(u), (float(x), float(y), float(heading)), geometry, rng)
    )


# -- the one place that tells discrete from real actions ---------------------------------------
class ActionModule:
    """The action module of one environment: its random action, its bump avoidance and the
    action `env.step` takes, chosen once from the action space (Box: real u, Discrete: an index),
    as Stable-Baselines3's `_sample_action` decides. The discrete path draws exactly what the
    module-level functions above draw (`rng.integers(n_actions)`, `avoid_bump`)."""

    def __init__(self, action_space, n_actions: int):
        self.continuous = isinstance(action_space, spaces.Box)
        self.n_actions = int(n_actions)

    @classmethod
    def of(cls, env) -> ActionModule:
        """The environment's own module (CorridorEnv builds one), else one from its space."""
        module = getattr(env, "action_module", None)
        return module if module is not None else cls(env.action_space, env.n_actions)

    def random(self, rng: np.random.Generator):
        """A uniform action: ε-exploration and evaluation noise."""
        return random_u(rng) if self.continuous else int(rng.integers(self.n_actions))

    def avoid_bump(self, action, pose, geometry: Geometry, rng: np.random.Generator):
        if self.continuous:
            return avoid_bump_u(action, pose, geometry, rng)
        return avoid_bump(action, pose, geometry, rng)

    def supplied(self, pose, geometry: Geometry, rng: np.random.Generator):
        """Phase one's random forward controller, bump avoidance included."""
        if self.continuous:
            return avoid_bump_u(supplied_u(pose[2], rng), pose, geometry, rng)
        return avoid_bump(supplied_action(pose[2], geometry, rng), pose, geometry, rng)

    def move(self, pose, action, geometry: Geometry):
        """One step of the dynamics with this kind of action: (x', y', heading', bumped). A
        real u is clipped into [-1, 1]; NaN is refused."""
        x, y, heading = pose
        with held():
            if self.continuous:
                u = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
                if np.isnan(u):
                    raise ValueError(f"action={action!r}: must be a number in [-1, 1], not NaN")
                return kernels.move_u(x, y, heading, min(max(u, -1.0), 1.0), geometry)
            return kernels.move(x, y, heading, int(action), geometry)

    def for_env(self, action):
        """What `env.step` takes: the index itself, or u as a one-element array."""
        return np.array([action]) if self.continuous else action
