"""Fixed controllers as agents: a teacher measured by exactly the learner's evaluation.

`agent=controller` drives with one controller and learns nothing; its evaluation episodes run
through the same code as a learner's (the same start headings, the same noise draws, the same
bump avoidance), with the controller's choice in place of the greedy one. So the supplied
controller that teaches phase one, or a hand-written one that heads for the target, is a row of
the same table as the learners it is compared with.
"""

from __future__ import annotations

import numpy as np

from corridor_rl.learn.agent import Agent
from corridor_rl.learn.config import ControllerConfig
from corridor_rl.learn.teachers import Scripted, Supplied
from corridor_rl.sim.env import Geometry


class FixedController(Agent):
    """An agent that always lets its controller drive; nothing is learned."""

    def __init__(self, config: ControllerConfig, n_actions: int):
        super().__init__()
        self.config = config
        self.controller = Scripted() if config.controller == "scripted" else Supplied()

    def act(self, pose, geometry: Geometry, rng: np.random.Generator) -> int:
        """The controller's action, bump avoidance included (phase one's teachers' code)."""
        return self.controller.action(pose, geometry, rng)

    def explore(self, obs, pose, geometry, epsilon, rng):
        return self.act(pose, geometry, rng)

    def greedy(self, obs, pose, geometry, rng):
        return self.act(pose, geometry, rng)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None):
        pass  # nothing is learned

    def train_episode(self, env, teacher, epsilon, rng, k=0):
        """The controller drives every round: it never hands the wheel to a teacher."""
        return super().train_episode(env, None, epsilon, rng, k)
