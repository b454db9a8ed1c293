"""Who drives in phase one (docs/design.md §6.2): `supplied`, `scripted` or `demos`.

A teacher starts each phase-one round (`start`) and picks every action (`action`), bump
avoidance included, so the learner records the action actually taken. The demonstrations of
`demos` are loaded and re-run once, before training (`check_teacher`, called by the preflight of
`corridor-rl train`): a file that is missing, malformed, from another corridor or whose re-run
differs is refused with one line.
"""

from __future__ import annotations

import math

import numpy as np

from corridor_rl.common.checks import ConfigError
from corridor_rl.sim.actions import ActionModule, avoid_bump, supplied_action
from corridor_rl.sim.env import TWO_PI, CorridorEnv, Geometry, turn
from corridor_rl.sim.obstacles import optimum

TIE_TOL = 1e-9  # rad: headings this close to the bearing count as equally good
WAYPOINT_TOL = 1e-6  # px: a path point this close to the robot is where it stands


def waypoint(x: float, y: float, geometry: Geometry) -> tuple[float, float] | None:
    """The first point, beyond (x, y), of the exact shortest path from (x, y) to the reward area
    around the obstacles (obstacles.optimum); None if there is none (no way through)."""
    g = geometry
    path = optimum(g.width, g.length, g.robot_radius, g.reward_depth, g.obstacles, x, y)
    for px, py in path.points[1:]:
        if math.hypot(px - x, py - y) > WAYPOINT_TOL:
            return px, py
    return None


def scripted_action(pose, geometry: Geometry, target_x: float | None = None) -> int:
    """The action whose new heading is closest to the bearing of the middle of the far end;
    ties go to the smaller turn (then the lower action). With obstacles, heading for the far
    end would drive into them: it aims instead at the next waypoint of the shortest path from
    where it stands (recomputed every step, a fraction of a millisecond)."""
    x, y, heading = pose
    tx = geometry.width / 2.0 if target_x is None else target_x
    bearing = math.atan2(geometry.length - y, tx - x)
    if len(geometry.obstacles) > 0:
        point = waypoint(x, y, geometry)
        if point is not None:
            bearing = math.atan2(point[1] - y, point[0] - x)
    offs, sizes = [], []
    for a in range(geometry.n_actions):
        offs.append(
            abs((bearing - turn(heading, a, geometry.n_actions) + math.pi) % TWO_PI - math.pi)
        )
        size = (a + 1) * TWO_PI / geometry.n_actions
        sizes.append(min(size, TWO_PI - size))
    closest = min(offs)
    tied = [a for a in range(geometry.n_actions) if offs[a] <= closest + TIE_TOL]
    return min(tied, key=lambda a: (sizes[a], a))


class Teacher:
    """Phase one's driver. `start` begins round `k` (0 for the first phase-one round)."""

    name = "teacher"
    actions: tuple[str, ...] = ("discrete",)  # the env.actions it can drive in

    def start(self, env: CorridorEnv, k: int):
        return env.reset()

    def action(self, pose, geometry: Geometry, rng: np.random.Generator) -> int | None:
        """The action to take (None: nothing left to show, the round ends here)."""
        raise NotImplementedError

    def act(self, actions: ActionModule, pose, geometry: Geometry, rng: np.random.Generator):
        """The action in the environment's own kind (`actions`): a teacher of discrete actions
        only, unless it says otherwise (docs/design.md §6.1 defines the supplied one's u)."""
        if actions.continuous:
            raise ValueError(f"teacher {self.name}: discrete actions only")
        return self.action(pose, geometry, rng)


class Supplied(Teacher):
    """The report's random forward controller (docs/design.md §2)."""

    name = "supplied"
    actions = ("discrete", "continuous")

    def action(self, pose, geometry, rng):
        return avoid_bump(supplied_action(pose[2], geometry, rng), pose, geometry, rng)

    def act(self, actions, pose, geometry, rng):
        """Discrete: `action`, draw for draw; real u: a forward heading uniform on (0, π)."""
        return actions.supplied(pose, geometry, rng)


class Scripted(Teacher):
    """Heads for the middle of the far end: near the optimum (about 1.03x), never random
    except where bump avoidance steps in."""

    name = "scripted"

    def action(self, pose, geometry, rng):
        return avoid_bump(scripted_action(pose, geometry), pose, geometry, rng)


class Noisy(Teacher):
    """Another teacher that, with probability `noise`, takes a uniformly random action instead
    (then avoids bumps): a clearly imperfect demonstrator for `corridor-rl demos record`."""

    def __init__(self, inner: Teacher, noise: float):
        self.inner, self.noise = inner, noise
        self.name = f"{inner.name} controller, noise {noise:g}"

    def action(self, pose, geometry, rng):
        if rng.random() < self.noise:
            return avoid_bump(int(rng.integers(geometry.n_actions)), pose, geometry, rng)
        return self.inner.action(pose, geometry, rng)


class Replay(Teacher):
    """Phase-one round k re-runs episode k mod N of the demonstrations: its start heading, then
    its actions as recorded (they were the actions taken, so no bump avoidance is applied)."""

    name = "demos"

    def __init__(self, demos):
        self.demos = demos
        self._actions = iter(())

    def start(self, env, k):
        demo = self.demos.episodes[k % len(self.demos.episodes)]
        self._actions = iter(demo.actions.tolist())
        return env.reset(options={"heading": demo.start[2]})

    def action(self, pose, geometry, rng):
        return next(self._actions, None)


TEACHERS: dict[str, type[Teacher]] = {"supplied": Supplied, "scripted": Scripted, "demos": Replay}


def load_demos(cfg):
    """The checked demonstrations of `cfg.teacher.path`; ConfigError (one line) if unusable."""
    from corridor_rl.learn.demos import DemoError, load_path, verify

    try:
        demos = load_path(cfg.teacher.path)
        verify(demos, cfg.env)
    except DemoError as ex:
        message = str(ex).removeprefix(f"{cfg.teacher.path}: ")  # the file is named once
        raise ConfigError("teacher.path", cfg.teacher.path, message) from None
    return demos


def make_teacher(cfg) -> Teacher:
    """The phase-one teacher of a checked TrainConfig."""
    if cfg.teacher.name == "scripted":
        return Scripted()
    if cfg.teacher.name == "demos":
        return Replay(load_demos(cfg))
    return Supplied()


def check_teacher(cfg) -> None:
    """Everything about the teacher that can be refused before training starts."""
    if cfg.teacher.name == "demos":
        load_demos(cfg)
