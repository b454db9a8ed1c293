"""The corridor's config group (`env/`): the dataclass `conf/env/*.yaml` is checked against."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from corridor_rl.common.checks import Rule, check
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


# In an order where a bound that another key sets comes after that key's own check.
ENV_RULES = {
    "robot_radius": Rule(low=0, closed="right"),
    "width": Rule(
        low=lambda c: 2 * c.robot_radius,
        closed="right",
        reason=lambda c: f"must be > 2*robot_radius = {2 * c.robot_radius}",
    ),
    "length": Rule(low=0, closed="right"),
    "speed": Rule(low=0, closed="right"),
    "reward_depth": Rule(
        low=0,
        high=lambda c: c.length,
        closed="neither",
        reason=lambda c: f"must be in (0, length={c.length})",
    ),
    "goal_reward": Rule(),
    "start_x": Rule(
        low=lambda c: c.robot_radius,
        high=lambda c: c.width - c.robot_radius,
        reason=lambda c: (
            "must be in [robot_radius, width - robot_radius] = "
            f"[{c.robot_radius}, {c.width - c.robot_radius}], or the robot starts inside a wall"
        ),
    ),
    "start_y": Rule(
        low=lambda c: c.robot_radius,
        high=lambda c: c.length - c.reward_depth,
        closed="left",
        reason=lambda c: (
            "must be in [robot_radius, length - reward_depth) = "
            f"[{c.robot_radius}, {c.length - c.reward_depth}), inside the corridor and short of "
            "the reward area"
        ),
    ),
    "n_actions": Rule("int", low=2),
    "max_steps": Rule("int", low=1),
    "actions": Rule("str", choices=ACTIONS),
}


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
    arguments = dict(locals())
    check(arguments, ENV_RULES, prefix)
    check_obstacles(
        obstacles, width, length, robot_radius, speed, reward_depth, start_x, start_y, prefix
    )
