"""Fixed controllers as agents: a teacher measured by exactly the learner's evaluation.

`agent=controller` drives with one controller and learns nothing; its evaluation episodes run
through the same code as a learner's (the same start headings, the same noise draws, the same
bump avoidance), with the controller's choice in place of the greedy one. So the supplied
controller that teaches phase one, or a hand-written one that heads for the target, is a row of
the same table as the learners it is compared with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from corridor_rl.checks import require
from corridor_rl.env import TWO_PI, Geometry, turn
from corridor_rl.policies import supplied_action

CONTROLLERS = ("supplied", "scripted")
N_REASONS = 5


@dataclass
class ControllerConfig:
    """The `agent=controller` config group: which fixed controller drives."""

    name: str = "controller"
    controller: str = "supplied"

    def __post_init__(self):
        require(self.name == "controller", "agent.name", self.name, "must be controller here")
        require(
            self.controller in CONTROLLERS,
            "agent.controller",
            self.controller,
            f"must be one of {', '.join(CONTROLLERS)}",
        )


def angle_between(a: float, b: float) -> float:
    """The unsigned angle from heading a to heading b, in [0, π]."""
    return abs((a - b + math.pi) % TWO_PI - math.pi)


def scripted_action(x: float, y: float, heading: float, geometry: Geometry) -> int:
    """Head for the target (SPEC.md 6.2): the action whose new heading is closest to the
    bearing β of the middle of the far end; ties go to the smaller turn, then the lower index."""
    bearing = math.atan2(geometry.length - y, geometry.width / 2.0 - x)
    n = geometry.n_actions

    def key(action: int):
        turn_angle = angle_between((action + 1) * TWO_PI / n, 0.0)
        return (round(angle_between(turn(heading, action, n), bearing), 12), turn_angle, action)

    return min(range(n), key=key)


class FixedController:
    """An agent that always lets its controller drive; nothing is learned."""

    def __init__(self, config: ControllerConfig, geometry: Geometry):
        self.config = config
        self.geometry = geometry
        self.n = 0
        self.reason_counts = np.zeros(N_REASONS, dtype=np.int64)
        self.fallbacks: dict[str, int] = {}
        self.q_bounds = (0.0, 0.0)

    def act(self, pose, rng: np.random.Generator) -> int:
        x, y, heading = pose
        if self.config.controller == "scripted":
            return scripted_action(x, y, heading, self.geometry)
        return supplied_action(heading, self.geometry, rng)
