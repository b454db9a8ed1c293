"""Obstacles in the corridor (docs/design.md §6.3): discs that block a move like a wall.

The simulator's blocking test is compiled, in kernels.py (`kernels.hits_obstacle`, called by
`kernels.move`: every compiled function lives there, see its docstring). `hits_obstacle` here is
its plain-Python twin, for code that checks poses outside the simulator (the Q map's unreachable
cells, the tests); a test keeps the two equal.
`check_obstacles` rejects a set of discs that the task cannot use, in one line naming the key.
"""

from __future__ import annotations

import math

import numpy as np

from corridor_rl.common.checks import is_number, require
from corridor_rl.kernels import frozen_discs
from corridor_rl.sim.shortest_path import Domain, Path, shortest_path


def hits_obstacle(x: float, y: float, robot_radius: float, obstacles) -> bool:
    """Whether the robot's disc at (x, y) overlaps an obstacle: ‖p − c‖ < r + R (touching,
    at exactly r + R, is allowed). `obstacles`: rows (x, y, radius)."""
    for i in range(len(obstacles)):
        dx = x - obstacles[i][0]
        dy = y - obstacles[i][1]
        reach = robot_radius + obstacles[i][2]
        if dx * dx + dy * dy < reach * reach:  # squared: no sqrt on the hot path
            return True
    return False


def as_tuple(obstacles) -> tuple[tuple[float, float, float], ...]:
    """The obstacles as hashable (x, y, radius) float triples, for `Geometry`."""
    return tuple((float(o[0]), float(o[1]), float(o[2])) for o in obstacles)


def as_array(obstacles) -> np.ndarray:
    """The obstacles as the read-only (n, 3) float64 array `Geometry.obstacles` holds."""
    return frozen_discs(as_tuple(obstacles))


def domain(width, length, robot_radius, reward_depth, obstacles) -> Domain:
    """The free space of the robot's centre: the corridor shrunk by r, the discs grown by r."""
    r = float(robot_radius)
    return Domain(
        x_min=r,
        x_max=float(width) - r,
        y_min=r,
        goal_y=float(length) - float(reward_depth),
        discs=tuple((x, y, radius + r) for x, y, radius in as_tuple(obstacles)),
    )


def optimum(width, length, robot_radius, reward_depth, obstacles, start_x, start_y) -> Path:
    """The shortest collision-free path of the centre from the start to the reward area."""
    free = domain(width, length, robot_radius, reward_depth, obstacles)
    return shortest_path(free, (float(start_x), float(start_y)))


def check_obstacles(
    obstacles,
    width,
    length,
    robot_radius,
    speed,
    reward_depth,
    start_x,
    start_y,
    prefix: str = "",
) -> None:
    """Reject discs the task cannot use; called after the corridor itself has been checked."""
    key = prefix + "obstacles"
    require(
        isinstance(obstacles, list | tuple),
        key,
        obstacles,
        "must be a list of [x, y, radius] discs, e.g. [[150, 400, 50]]",
    )
    goal_y = length - reward_depth
    for k, disc in enumerate(obstacles):
        name = f"{key}[{k}]"
        require(
            isinstance(disc, list | tuple) and len(disc) == 3 and all(map(is_number, disc)),
            name,
            disc,
            "must be [x, y, radius], three finite numbers",
        )
        x, y, radius = disc
        require(
            radius >= speed,
            name,
            disc,
            f"radius must be >= {prefix}speed = {speed:g}, so that one step cannot jump through it",
        )
        require(
            0 <= x <= width and 0 <= y <= length,
            name,
            disc,
            f"the centre must lie inside the corridor, 0 <= x <= {width:g} and "
            f"0 <= y <= {length:g}",
        )
        require(
            math.hypot(start_x - x, start_y - y) >= radius + robot_radius,
            name,
            disc,
            f"overlaps the start disc (the robot at ({start_x:g}, {start_y:g}), radius "
            f"{robot_radius:g}): its centre must be at least radius + robot_radius = "
            f"{radius + robot_radius:g} from the start",
        )
        require(
            y + radius <= goal_y,
            name,
            disc,
            f"reaches into the reward area (y >= {goal_y:g}): y + radius must be <= {goal_y:g}",
        )
    if obstacles:
        path = optimum(width, length, robot_radius, reward_depth, obstacles, start_x, start_y)
        require(
            math.isfinite(path.length),
            key,
            [list(d) for d in obstacles],
            f"closes the corridor: no way from the start to the reward area for a robot of "
            f"radius {robot_radius:g} (gaps must be at least {2 * robot_radius:g} wide)",
        )
