"""The action module of SPEC.md section 2: who picks the action, and how bumps are avoided."""

from __future__ import annotations

import math

import numpy as np

from corridor_rl.env import Geometry, blocked_actions, is_blocked, turn

FORWARD_TOL = 1e-12  # far above sin's rounding error near 0 and π, far below any real heading


def supplied_action(heading: float, geometry: Geometry, rng: np.random.Generator) -> int:
    """Phase one's controller: uniform among the actions whose new heading points forward."""
    # sin(π) is 1.2e-16 in floating point, not 0: a heading along the wall must not count as
    # forward, so the test allows for rounding.
    forward = [
        a
        for a in range(geometry.n_actions)
        if math.sin(turn(heading, a, geometry.n_actions)) > FORWARD_TOL
    ]
    if not forward:  # possible only with n_actions = 2 and a sideways heading
        return int(rng.integers(geometry.n_actions))
    return forward[int(rng.integers(len(forward)))]


def greedy_action(q: np.ndarray, rng: np.random.Generator) -> int:
    """argmax of q, ties between equal best actions broken uniformly at random."""
    values = q.tolist()  # a Python list: faster than numpy for a dozen numbers
    top = max(values)
    best = [a for a, v in enumerate(values) if v == top]
    if len(best) == 1:
        return best[0]
    return best[int(rng.integers(len(best)))]


def epsilon_greedy_action(q: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """With probability epsilon a uniformly random action, else greedy."""
    if rng.random() < epsilon:
        return int(rng.integers(len(q)))
    return greedy_action(q, rng)


def avoid_bump(action: int, pose, geometry: Geometry, rng: np.random.Generator) -> int:
    """Replace a blocked action by one drawn uniformly from the unblocked ones."""
    x, y, heading = pose
    if not is_blocked(x, y, heading, action, geometry):
        return action
    free = np.flatnonzero(~blocked_actions(x, y, heading, geometry))
    if len(free) == 0:  # every move blocked: keep the action, the robot turns in place
        return action
    return int(free[rng.integers(len(free))])
