"""`corridor-rl drive`: a person drives the robot with the keyboard and records demonstrations.

Built on `gymnasium.utils.play`: it runs the keyboard loop over the environment's `rgb_array`
frames at `--fps` steps a second, the robot moving on (straight) while no key is held. `DriveEnv`
adds the keys that are not turns (end the episode, quit) as extra actions, and bump avoidance as
in training (docs/design.md §2), so the file records the actions actually taken. A `Recorder`,
play's callback, sees every transition and rewrites the file after every finished episode, so a
crash or a closed window keeps every finished episode.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

from corridor_rl.cli.args import fail, parse
from corridor_rl.cli.parser import command_parser
from corridor_rl.learn.demos import Demo, DemoSet, demo_from, env_record, save
from corridor_rl.sim.actions import avoid_bump
from corridor_rl.sim.env import CorridorEnv
from corridor_rl.sim.render import pygame

HEADER_PIXELS = 62  # above the corridor: the run, the step and the keys
HELP_TEXT = (
    "left/right: turn 30 deg (shift: 60)",
    "up or nothing: straight",
    "Enter: end run, Esc: quit",
)


def keys_to_action(n_actions: int) -> dict[tuple[int, ...], int]:
    """Keyboard -> action. Action 0 turns 360/n degrees left, n - 2 as far right, n - 1 goes
    straight; n ends the episode and n + 1 quits (DriveEnv's extra actions)."""
    k = pygame
    keys = {
        (k.K_LEFT,): 0,
        (k.K_a,): 0,
        (k.K_RIGHT,): n_actions - 2,
        (k.K_d,): n_actions - 2,
        (k.K_UP,): n_actions - 1,
        (k.K_w,): n_actions - 1,
        (k.K_RETURN,): n_actions,
        (k.K_SPACE,): n_actions,
        (k.K_q,): n_actions + 1,
    }
    if n_actions >= 4:  # a sharper turn, for the random start heading
        for shift in (k.K_LSHIFT, k.K_RSHIFT):
            for key in (k.K_LEFT, k.K_a):
                keys[tuple(sorted((shift, key)))] = 1
            for key in (k.K_RIGHT, k.K_d):
                keys[tuple(sorted((shift, key)))] = n_actions - 3
    return keys


class TapLatch:
    """A key pressed and released between two frames, a quick tap (most are, at 8 steps a
    second), reaches play's loop as a press and a release at once and never counts: play takes
    the keys held at each step. Called once a frame before play reads the events, it holds such
    a release back to the next frame, so that the tap counts for one step."""

    def __init__(self):
        self.held_back: list = []

    def __call__(self) -> None:
        if not pygame.display.get_init():  # play's first frame comes before its window
            return
        events = pygame.event.get((pygame.KEYDOWN, pygame.KEYUP))
        for event in self.held_back:  # last frame's, before this frame's own
            pygame.event.post(event)
        pressed, self.held_back = set(), []
        for event in events:
            if event.type == pygame.KEYDOWN:
                pressed.add(event.key)
            elif event.key in pressed:  # pressed this frame too: released after the next step
                self.held_back.append(event)
                continue
            pygame.event.post(event)


class DriveEnv(gym.Wrapper):
    """The corridor with two extra actions (end the episode, quit) and bump avoidance; `info`
    holds the action actually taken."""

    def __init__(self, env, rng: np.random.Generator):
        super().__init__(env)
        self.n = env.unwrapped.n_actions
        self.END, self.QUIT = self.n, self.n + 1
        self.action_space = gym.spaces.Discrete(self.n + 2)
        self.rng = rng
        self.start_pose = None
        self.finished = 0  # runs recorded so far, for the caption
        self._obs = None
        self._font = None
        self.taps = TapLatch()

    def reset(self, **kwargs):
        self._obs, info = self.env.reset(**kwargs)
        self.start_pose = info["pose"]
        return self._obs, info

    def step(self, action):
        base = self.env.unwrapped
        if action in (self.END, self.QUIT):
            info = {"pose": base.pose, "steps": base.steps, "bumped": False}
            if action == self.QUIT:
                pygame.event.post(pygame.event.Event(pygame.QUIT))  # play's loop ends on it
                return self._obs, 0.0, False, False, {**info, "quit": True}
            return self._obs, 0.0, False, True, {**info, "ended": True}
        taken = avoid_bump(int(action), base.pose, base.geometry, self.rng)
        self._obs, reward, terminated, truncated, info = self.env.step(taken)
        return self._obs, reward, terminated, truncated, {**info, "action": taken}

    def render(self):
        """The corridor under a strip with the run, the step and the keys. play calls it once a
        frame, just before it reads the keyboard: quick taps are latched here (`TapLatch`)."""
        self.taps()
        frame = self.env.render()
        if not pygame.font.get_init():
            pygame.font.init()
        if self._font is None:
            self._font = pygame.font.Font(None, 17)
            if pygame.display.get_init():
                pygame.display.set_caption("corridor-rl drive")
        lines = (f"run {self.finished + 1}, step {self.env.unwrapped.steps}", *HELP_TEXT)
        surface = pygame.Surface((frame.shape[1], frame.shape[0] + HEADER_PIXELS))
        surface.fill((245, 245, 245))
        surface.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, HEADER_PIXELS))
        for i, text in enumerate(lines):
            surface.blit(self._font.render(text, True, (20, 20, 20)), (6, 5 + 14 * i))
        return np.ascontiguousarray(pygame.surfarray.array3d(surface).swapaxes(0, 1))


class Recorder:
    """play's callback: collects each run down the corridor and rewrites `out` after each."""

    def __init__(self, drive_env: DriveEnv, out: Path, env_cfg, on_step=None, say=print):
        self.env, self.out, self.env_cfg = drive_env, Path(out), env_cfg
        self.on_step, self.say = on_step, say
        self.episodes: list[Demo] = []
        self.actions: list[int] = []
        self.poses: list = []
        self.frames = 0

    def __call__(self, obs_t, obs_tp1, action, reward, terminated, truncated, info):
        self.frames += 1
        if info.get("ended"):
            self.finish(False, "ended with Enter")
        elif not info.get("quit"):
            if not self.actions:
                self.poses = [self.env.start_pose]
            self.actions.append(info["action"])
            self.poses.append(info["pose"])
            if terminated:
                self.finish(True, "reached the goal")
            elif truncated:
                self.finish(False, f"cut off at env.max_steps={self.env_cfg.max_steps}")
        if self.on_step is not None:
            self.on_step(self.frames)

    def finish(self, success: bool, how: str) -> None:
        if not self.actions:  # Enter before moving: a fresh start heading, nothing recorded
            return
        self.episodes.append(demo_from(self.actions, self.poses, success))
        self.actions, self.poses = [], []
        self.env.finished = len(self.episodes)
        save(
            self.out, DemoSet(self.episodes, env_record(self.env_cfg), "person (corridor-rl drive)")
        )
        n = len(self.episodes)
        self.say(f"episode {n - 1}: {self.episodes[-1].steps} steps, {how}; wrote {self.out} ({n})")


def drive(
    env_cfg,
    out: Path,
    fps: int = 8,
    zoom: float = 1.0,
    seed=None,
    wait=False,
    on_step=None,
    say=print,
):
    """Run the keyboard loop until Esc, q or the window is closed; returns the episodes."""
    from gymnasium.utils.play import play

    seeds = np.random.SeedSequence(seed).spawn(2)
    base = CorridorEnv(**env_cfg.__dict__, render_mode="rgb_array")
    env = DriveEnv(base, np.random.default_rng(seeds[1]))
    env.reset(seed=int(seeds[0].generate_state(1)[0]))  # play's own resets continue this stream
    recorder = Recorder(env, out, env_cfg, on_step, say)
    n = env_cfg.n_actions
    play(
        env,
        fps=fps,
        zoom=zoom,
        callback=recorder,
        keys_to_action=keys_to_action(n),
        noop=n - 1,
        wait_on_player=wait,
    )
    if recorder.actions:
        say(f"dropped the unfinished run ({len(recorder.actions)} steps)")
    return recorder.episodes


def drive_command(argv: list[str]) -> int:
    args = parse(command_parser("drive"), argv)
    return args if isinstance(args, int) else run(args)


def run(args) -> int:
    from corridor_rl.cli.demos import env_config, refuse_existing
    from corridor_rl.common.checks import ConfigError

    try:
        if not args.zoom > 0:
            raise ConfigError("--zoom", args.zoom, "must be > 0")
        env_cfg = env_config(args.env)
        refuse_existing(args.out, args.force)
    except ConfigError as ex:
        return fail(str(ex))
    try:
        episodes = drive(env_cfg, args.out, args.fps, args.zoom, args.seed, args.wait)
    except pygame.error as ex:
        return fail(
            f"drive needs a window ({ex}); run it on a desktop, or under a virtual display "
            "(Xvfb), or with SDL_VIDEODRIVER=dummy for a test"
        )
    if episodes:
        won = sum(d.success for d in episodes)
        runs = f"{len(episodes)} run{'' if len(episodes) == 1 else 's'}"
        print(f"wrote {args.out}: {runs}, {won} reached the goal")
    else:
        print("no run finished; nothing written")
    sys.stdout.flush()
    return 0
