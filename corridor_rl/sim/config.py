"""The corridor's config group (`env/`): the dataclass `conf/env/*.yaml` is checked against."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from corridor_rl.common.checks import is_int, is_number, require
from corridor_rl.sim.obstacles import check_obstacles

ACTIONS = ("discrete", "continuous")


@dataclass
class EnvConfig:
    """The corridor (docs/design.md §1)."""

    width: float = 300.0
    length: float = 800.0
    robot_radius: float = 10.0
    speed: float = 10.0
    reward_depth: float = 50.0
    goal_reward: float = 10.0
    start_x: float = 150.0
    start_y: float = 40.0
    n_actions: int = 12
    max_steps: int = 2000
    actions: str = "discrete"  # or "continuous": u in [-1, 1] (docs/design.md §6.1)
    # [x, y, radius] discs that block like a wall (docs/design.md §6.3): conf/env/pillar.yaml
    # Typed loosely: OmegaConf refuses an int inside a nested float list; check_obstacles checks.
    obstacles: list = field(default_factory=list)

    def __post_init__(self):
        check_arguments(**self.__dict__, prefix="env.")


def env_defaults() -> dict:
    """Every EnvConfig key with its default: CorridorEnv's keyword arguments."""
    return {
        f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
        for f in dataclasses.fields(EnvConfig)
    }


def check_arguments(
    width,
    length,
    robot_radius,
    speed,
    reward_depth,
    goal_reward,
    start_x,
    start_y,
    n_actions,
    max_steps,
    actions="discrete",
    obstacles=(),
    prefix: str = "",
) -> None:
    """Reject impossible corridors up front, naming the argument and what is allowed."""
    finite = {
        "width": width,
        "length": length,
        "robot_radius": robot_radius,
        "speed": speed,
        "reward_depth": reward_depth,
        "goal_reward": goal_reward,
        "start_x": start_x,
        "start_y": start_y,
    }
    for name, value in finite.items():
        require(is_number(value), prefix + name, value, "must be a finite number")
    require(robot_radius > 0, prefix + "robot_radius", robot_radius, "must be > 0")
    require(
        width > 2 * robot_radius,
        prefix + "width",
        width,
        f"must be > 2*robot_radius = {2 * robot_radius}",
    )
    require(length > 0, prefix + "length", length, "must be > 0")
    require(speed > 0, prefix + "speed", speed, "must be > 0")
    require(
        0 < reward_depth < length,
        prefix + "reward_depth",
        reward_depth,
        f"must be in (0, length={length})",
    )
    require(
        is_int(n_actions) and n_actions >= 2,
        prefix + "n_actions",
        n_actions,
        "must be an integer >= 2",
    )
    require(
        is_int(max_steps) and max_steps >= 1,
        prefix + "max_steps",
        max_steps,
        "must be an integer >= 1",
    )
    require(actions in ACTIONS, prefix + "actions", actions, f"must be one of {', '.join(ACTIONS)}")
    require(
        robot_radius <= start_x <= width - robot_radius,
        prefix + "start_x",
        start_x,
        f"must be in [robot_radius, width - robot_radius] = [{robot_radius}, "
        f"{width - robot_radius}], or the robot starts inside a wall",
    )
    require(
        robot_radius <= start_y < length - reward_depth,
        prefix + "start_y",
        start_y,
        f"must be in [robot_radius, length - reward_depth) = [{robot_radius}, "
        f"{length - reward_depth}), inside the corridor and short of the reward area",
    )
    check_obstacles(
        obstacles, width, length, robot_radius, speed, reward_depth, start_x, start_y, prefix
    )
