"""Fixed controllers as agents: a teacher measured by exactly the learner's evaluation.

`agent=controller` drives with one controller and learns nothing; its evaluation episodes run
through the same code as a learner's (the same start headings, the same noise draws, the same
bump avoidance), with the controller's choice in place of the greedy one. So the supplied
controller that teaches phase one, or a hand-written one that heads for the target, is a row of
the same table as the learners it is compared with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from corridor_rl.checks import require
from corridor_rl.env import Geometry
from corridor_rl.schema import REASONS
from corridor_rl.teachers import Scripted, Supplied

CONTROLLERS = ("supplied", "scripted")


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


class FixedController:
    """An agent that always lets its controller drive; nothing is learned."""

    def __init__(self, config: ControllerConfig, n_actions: int):
        self.config = config
        self.controller = Scripted() if config.controller == "scripted" else Supplied()
        self.n = 0
        self.reason_counts = np.zeros(len(REASONS), dtype=np.int64)
        self.fallbacks: dict[str, int] = {}
        self.q_bounds = (0.0, 0.0)

    def act(self, pose, geometry: Geometry, rng: np.random.Generator) -> int:
        """The controller's action, bump avoidance included (phase one's teachers' code)."""
        return self.controller.action(pose, geometry, rng)
