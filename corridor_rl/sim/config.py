"""The corridor's config group (`env/`): the dataclass `conf/env/*.yaml` is checked against."""

from __future__ import annotations

from dataclasses import dataclass, field

from corridor_rl.sim.env import CorridorEnv, check_arguments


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
    # [x, y, radius] discs that block like a wall (docs/design.md §6.3); conf/env/pillar.yaml, slalom.yaml
    # Typed loosely: OmegaConf refuses an int inside a nested float list; check_obstacles checks.
    obstacles: list = field(default_factory=list)

    def __post_init__(self):
        check_arguments(**self.__dict__, prefix="env.")

    def make(self) -> CorridorEnv:
        return CorridorEnv(**self.__dict__)
