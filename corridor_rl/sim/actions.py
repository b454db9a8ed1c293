"""The action module of docs/design.md §2: who picks the action, and how bumps are avoided.

Real actions (docs/design.md §6.1) have their own three: `supplied_u`, `random_u`, `avoid_bump_u`.
The rules are compiled (kernels.py), so that the compiled episode loops and any Python loop
draw the same random numbers in the same order; these wrappers return plain ints.
"""

from __future__ import annotations

import numpy as np

from corridor_rl import kernels
from corridor_rl.common.signals import held
from corridor_rl.kernels import FORWARD_TOL, Geometry

__all__ = [
    "FORWARD_TOL",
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
