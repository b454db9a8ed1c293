"""The corridor-following robot of docs/design.md §1, as a Gymnasium environment."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from corridor_rl import kernels, register_env
from corridor_rl.common.signals import held
from corridor_rl.kernels import TWO_PI, Geometry
from corridor_rl.sim.actions import ActionModule
from corridor_rl.sim.config import EnvConfig, check_arguments, env_defaults
from corridor_rl.sim.obstacles import as_array, optimum

__all__ = ["CorridorEnv", "Geometry", "blocked_actions", "is_blocked", "move", "observe"]

# The rules themselves are compiled (kernels.py), so that the episode loops that run in numba and
# this environment step by the very same code.
turn = kernels.turn
move = kernels.move  # (x, y, heading, action, geometry) -> (x', y', heading', bumped)
blocked_actions = kernels.blocked_actions  # which actions would bump into a wall or obstacle
move_u = kernels.move_u  # (x, y, heading, u, geometry) -> (x', y', heading', bumped): §6.1
lattice_u = kernels.lattice_u  # (i, n_actions) -> the real u that is discrete action i


def is_blocked(x: float, y: float, heading: float, action: int, geometry: Geometry) -> bool:
    """Whether the disc, after turning by `action` at (x, y), would cross a wall or overlap an
    obstacle on its move."""
    return move(x, y, heading, action, geometry)[3]


def observe(x: float, y: float, heading: float, geometry: Geometry) -> np.ndarray:
    """The observation (d, w, θ) of docs/design.md §1, each component in [0, 1]."""
    with held():
        return np.array(kernels.observe3(x, y, heading, geometry))


def optimal_steps(geometry: Geometry, start_y: float, start_x: float | None = None) -> int:
    """The optimum: no policy reaches the reward area in fewer steps. Without obstacles the
    straight line; with them the shortest collision-free path (docs/design.md §6.3), which needs
    start_x."""
    if len(geometry.obstacles) == 0:
        return math.ceil((geometry.goal_y - start_y) / geometry.speed)
    if start_x is None:
        raise ValueError("optimal_steps: start_x is needed when there are obstacles")
    return math.ceil(optimal_length(geometry, start_x, start_y) / geometry.speed - 1e-9)


def optimal_length(geometry: Geometry, start_x: float, start_y: float) -> float:
    """Length (px) of the shortest collision-free path of the centre to the reward area."""
    g = geometry
    path = optimum(g.width, g.length, g.robot_radius, g.reward_depth, g.obstacles, start_x, start_y)
    return path.length


class CorridorEnv(gym.Env):
    """
    ## Description

    A disc-shaped robot drives at constant speed down a corridor and must reach the reward area at
    the far end, the task of Cai's re-implementation of Smart and Kaelbling's two-phase HEDGER
    learning (see docs/design.md §1). Every move covers `speed` pixels; the robot only chooses
    how far to turn first. The reward is sparse: nothing until the reward area.

    Frame: x runs across the corridor (left wall at x = 0, right wall at x = width), y along it
    (start wall at y = 0, far end at y = length). Headings are radians counterclockwise from +x.

    ## Observation Space

    `Box(0, 1, (3,), float64)`:

    | Num | Observation                                        | Min | Max | Unit     |
    |-----|----------------------------------------------------|-----|-----|----------|
    | 0   | d = (length − y) / length, distance to the end     | 0   | 1   | fraction |
    | 1   | w = x / width, distance to the left wall           | 0   | 1   | fraction |
    | 2   | θ = ((β − φ + π) mod 2π) / 2π, angle to the target | 0   | 1   | turns    |

    β = atan2(length − y, width/2 − x) is the bearing of the middle of the far end; θ = 0.5 means
    the robot faces the target.

    ## Action Space

    `actions="discrete"` (the default): `Discrete(n_actions)`; action i turns the robot by
    (i+1)·360/n_actions degrees counterclockwise, then it moves. The last action (360°) goes
    straight on.

    `actions="continuous"` (docs/design.md §6.1): `Box(-1, 1, (1,), float32)`, the range
    continuous-control libraries expect; u turns the robot by π·u (counterclockwise for u > 0;
    u = 0 goes straight on), then it moves. u is clipped into [-1, 1]. Discrete action i is
    u_i = ((i+1)·2/n_actions + 1) mod 2 − 1.

    ## Transition Dynamics

    φ' = φ + (i+1)·2π/n_actions (mod 2π), then p' = p + speed·(cos φ', sin φ'). If the disc at p'
    would cross a wall (x' < r, x' > width − r or y' < r) or overlap an obstacle (‖p' − c‖ < r + R)
    the move is blocked: the robot turns but stays at p, and `info["bumped"]` is True.

    ## Reward

    `goal_reward` on the step that enters the reward area (y' ≥ length − reward_depth), 0 on
    every other step.

    ## Starting State

    (start_x, start_y), with a heading drawn uniformly from [0, 2π) by `self.np_random`.

    ## Episode End

    Terminated on entering the reward area. Truncated after `max_steps` steps: the time limit
    lives here only (the registration adds no `TimeLimit`), so the environment and the
    experiment's compiled episode loops cut an episode at the same step.

    ## Arguments

    `width=300`, `length=800`, `robot_radius=10`, `speed=10`, `reward_depth=50`,
    `goal_reward=10`, `start_x=150`, `start_y=40`, `n_actions=12`, `max_steps=2000`,
    `actions="discrete"` (or `"continuous"`, docs/design.md §6.1),
    `obstacles=()` (a list of [x, y, radius] discs, docs/design.md §6.3), `render_mode=None`
    (`"rgb_array"` or `"human"`, drawn by `corridor_rl.sim.render`).
    `info` holds `bumped`, `pose` (x, y, heading) and `steps`. `reset(options={"heading": h})`
    starts facing h (radians) instead of a random heading, for replaying a demonstration; the
    random heading is drawn all the same, so later episodes start as they would have.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, **settings):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r}: must be None or one of "
                f"{', '.join(self.metadata['render_modes'])}"
            )
        # The defaults are EnvConfig's (the one place they live); a bad argument is named as
        # the constructor's, without the config's "env." prefix.
        check_arguments(**{**env_defaults(), **settings})
        c = self.config = EnvConfig(**settings)
        width, length, robot_radius, speed = c.width, c.length, c.robot_radius, c.speed
        reward_depth, goal_reward, n_actions = c.reward_depth, c.goal_reward, c.n_actions
        start_x, start_y, max_steps, actions = c.start_x, c.start_y, c.max_steps, c.actions
        obstacles = c.obstacles
        self.geometry = Geometry(
            float(width),
            float(length),
            float(robot_radius),
            float(speed),
            float(reward_depth),
            int(n_actions),
            as_array(obstacles),
        )
        self.goal_reward = float(goal_reward)
        self.start_x = float(start_x)
        self.start_y = float(start_y)
        self.n_actions = int(n_actions)
        self.max_steps = int(max_steps)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float64)
        self.actions = actions
        if actions == "continuous":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(self.n_actions)
        # the one decision of what an action is (an index or a real u): the action module's
        self.action_module = ActionModule(self.action_space, self.n_actions)
        self.continuous = self.action_module.continuous
        self.pose = (self.start_x, self.start_y, 0.0)
        self.steps = 0
        self.render_mode = render_mode
        self.trail = [self.pose]  # this episode's poses, for rendering
        self._renderer = None

    @classmethod
    def from_config(cls, config: EnvConfig, render_mode: str | None = None) -> CorridorEnv:
        return cls(render_mode=render_mode, **dataclasses.asdict(config))

    @property
    def task(self) -> kernels.Task:
        """What the compiled episode loops need of this environment."""
        return kernels.Task(self.geometry, self.goal_reward, self.max_steps)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        heading = float(self.np_random.uniform(0.0, TWO_PI))
        if options and options.get("heading") is not None:
            heading = float(options["heading"]) % TWO_PI
        self.pose = (self.start_x, self.start_y, heading)
        self.steps = 0
        self.trail = [self.pose]
        if self.render_mode == "human":
            self.render()
        return observe(*self.pose, self.geometry), self._info(bumped=False)

    def step(self, action):
        x, y, heading, bumped = self.action_module.move(self.pose, action, self.geometry)
        x, y, heading = float(x), float(y), float(heading)
        self.pose = (x, y, heading)
        self.steps += 1
        terminated = (not bumped) and y >= self.geometry.goal_y
        reward = self.goal_reward if terminated else 0.0
        truncated = (not terminated) and self.steps >= self.max_steps
        obs = observe(x, y, heading, self.geometry)
        if self.render_mode is not None:
            self.trail.append(self.pose)
            if self.render_mode == "human":
                self.render()
        return obs, reward, terminated, truncated, self._info(bumped=bumped)

    def _info(self, bumped: bool) -> dict:
        return {"bumped": bumped, "pose": self.pose, "steps": self.steps}

    def render(self):
        """`rgb_array`: the corridor as an (H, W, 3) uint8 array; `human`: shown in a window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        if self._renderer is None:
            from corridor_rl.sim.render import CorridorRenderer

            self._renderer = CorridorRenderer(self.geometry, (self.start_x, self.start_y))
        frame = self._renderer.draw(self.pose, self.trail)
        if self.render_mode == "human":
            self._renderer.show(frame, self.metadata["render_fps"])
            return None
        return frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


register_env()  # whoever imports the env can make it by its id, whatever they imported first
