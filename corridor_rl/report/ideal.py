"""The value ladder's reference (docs/design.md §7): the ideal values and the planner on them.

V*_ideal(p) = G·γ^(m(p)−1), m(p) = max(1, ℓ(p)/v) in fractional steps, ℓ(p) the shortest
collision-free distance from position p to the reward area (sim/shortest_path.py with obstacles):
the value of standing at p. Q*_ideal(s, a) = r for a move into the reward area, else γ·V*_ideal(p'),
p' the position after the move (where the robot stands if the move is blocked). Both ignore the
heading lattice and the noise. With real actions the best u comes from the maximiser of §6.1 (the
lattice, then Brent's bounded method around the best lattice point), here on Q*_ideal.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize_scalar

from corridor_rl import kernels
from corridor_rl.sim.env import CorridorEnv
from corridor_rl.sim.obstacles import optimum

TIE = 1e-12  # Q*_ideal values this close count as equally best
DISTANCES_KEPT = 200_000  # shortest-path lengths remembered (some 40 MB at most)


def pose_of(obs, geometry) -> tuple[float, float, float]:
    """The pose (x, y, heading) that an observation (d, w, θ) was made at: observe inverted."""
    d, w, theta = (float(v) for v in obs[:3])
    y = geometry.length * (1.0 - d)
    x = geometry.width * w
    bearing = math.atan2(geometry.length - y, geometry.width / 2.0 - x)
    return x, y, (bearing + math.pi - kernels.TWO_PI * theta) % kernels.TWO_PI


def turn_gap(a: float, b: float) -> float:
    """|a − b| for two turns (radians) on the circle: in [0, π]."""
    return abs((a - b + math.pi) % kernels.TWO_PI - math.pi)


class IdealValue:
    """V*_ideal and Q*_ideal over the corridor of one environment, for its reward and a γ."""

    def __init__(self, env: CorridorEnv, gamma: float):
        self.geometry, self.goal_reward, self.gamma = env.geometry, env.goal_reward, gamma
        self.continuous = env.continuous
        n = self.geometry.n_actions
        self.lattice_u = np.sort([kernels.lattice_u(i, n) for i in range(n)])  # ascending
        self._last_best: tuple | None = None  # (pose, best u and its value): Rung 0 asks twice
        self._distances: dict[tuple[float, float], float] = {}

    def distance(self, x: float, y: float) -> float:
        """ℓ: the shortest collision-free distance from (x, y) to the reward area. Around
        obstacles each is a shortest-path search, kept: a ladder asks about each position
        about three times (every rung's choice and its agreement with Rung 0)."""
        g = self.geometry
        if len(g.obstacles) == 0:
            return g.goal_y - y
        if (x, y) not in self._distances:
            if len(self._distances) >= DISTANCES_KEPT:
                self._distances.clear()
            path = optimum(g.width, g.length, g.robot_radius, g.reward_depth, g.obstacles, x, y)
            self._distances[(x, y)] = path.length
        return self._distances[(x, y)]

    def of_position(self, x: float, y: float) -> float:
        """V*_ideal: G·γ^(m−1), m = max(1, ℓ/v), for a robot standing at (x, y)."""
        m = max(1.0, self.distance(x, y) / self.geometry.speed)
        return self.goal_reward * self.gamma ** (m - 1.0)

    def of_move(self, moved) -> float:
        """Q*_ideal of a move's result (x', y', heading', bumped) from kernels.move/advance."""
        x, y, _, bumped = moved
        if not bumped and y >= self.geometry.goal_y:
            return self.goal_reward
        return self.gamma * self.of_position(x, y)

    def after(self, pose, action) -> float:
        """Q*_ideal of taking `action` (an index, or u with real actions) at `pose`."""
        step = kernels.move_u if self.continuous else kernels.move
        return self.of_move(step(pose[0], pose[1], pose[2], action, self.geometry))

    def of_actions(self, pose) -> np.ndarray:
        """Q*_ideal of every discrete action at `pose`."""
        g = self.geometry
        return np.array(
            [self.of_move(kernels.move(*pose, a, g)) for a in range(g.n_actions)], dtype=np.float64
        )

    def of_u(self, pose, u: float) -> float:
        """Q*_ideal of the real action u at `pose` (turn by π·u, then move)."""
        return self.of_move(kernels.move_u(pose[0], pose[1], pose[2], float(u), self.geometry))

    def best_u(self, pose) -> tuple[float, float]:
        """(u, Q*_ideal) of the best real action at `pose` by §6.1's maximiser: the lattice
        (ties: the lowest u), then scipy's bounded Brent on [u* − 2/n, u* + 2/n] ∩ [−1, 1]
        (xatol 1e-5, at most 500 iterations, as kernels.maximise), kept if at least as good."""
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        if self._last_best is not None and self._last_best[0] == pose:
            return self._last_best[1]
        q = [self.of_u(pose, u) for u in self.lattice_u]
        k = int(np.argmax(q))  # the first of equal maxima: the lowest u
        u0, q0 = float(self.lattice_u[k]), q[k]
        n = self.geometry.n_actions
        found = minimize_scalar(
            lambda u: -self.of_u(pose, u),
            bounds=(max(u0 - 2.0 / n, -1.0), min(u0 + 2.0 / n, 1.0)),
            method="bounded",
            options={"xatol": kernels.BRENT_XATOL, "maxiter": kernels.BRENT_MAXITER},
        )
        best = (float(found.x), float(-found.fun)) if -found.fun >= q0 else (u0, q0)
        self._last_best = (pose, best)
        return best
