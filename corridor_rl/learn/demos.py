"""Demonstration files (docs/design.md §6.2): what a teacher did, episode by episode.

A file is a NumPy `.npz` archive (read without pickle) holding, per episode, the start pose and
every step's action and pose, with the corridor's config and a format version:

| array | contents |
| --- | --- |
| `format_version` | 1 |
| `source` | who drove: `person (corridor-rl drive)`, `scripted controller, noise 0.2`, ... |
| `env` | the corridor config as JSON (`EnvConfig`'s keys, obstacles included when there are any) |
| `lengths` | steps of each episode (int64, one per episode) |
| `success` | whether each episode reached the reward area (bool) |
| `actions` | every episode's actions, one after another (int64, sum(lengths)) |
| `poses` | every episode's poses (x, y, heading), its start first (float64, sum(lengths + 1) x 3) |

Every problem is a `DemoError` whose message is one line naming the file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from corridor_rl.common.checks import one_line
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv

FORMAT_VERSION = 1
ARRAYS = ("format_version", "source", "env", "lengths", "success", "actions", "poses")
# Keys of the corridor that do not change a pose: a demo recorded with another goal reward or
# step limit replays all the same (the run's own values apply).
POSE_NEUTRAL_KEYS = ("goal_reward", "max_steps")
# A replayed pose may differ from the recorded one by this much (px, rad): enough for another
# libm's last bit, far below any real difference (a step is `speed` px).
POSE_TOLERANCE = 1e-6


class DemoError(ValueError):
    """A demonstration file that cannot be used; the message is one line naming the file."""


@dataclass
class Demo:
    """One episode: the start pose is poses[0], after step i the pose is poses[i + 1]."""

    actions: np.ndarray  # int64, (n,)
    poses: np.ndarray  # float64, (n + 1, 3)
    success: bool
    origin: str = ""  # the file it came from, for messages

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def start(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.poses[0])


@dataclass
class DemoSet:
    episodes: list[Demo]
    env: dict  # the corridor config the demonstrations were recorded in
    source: str
    files: list[tuple[str, dict]] = field(default_factory=list)  # (path, its corridor config)


def env_record(env_cfg: EnvConfig) -> dict:
    """The corridor config as stored in a file: plain numbers and lists."""
    return json.loads(json.dumps(dataclasses.asdict(env_cfg)))


# -- recording --------------------------------------------------------------------------------
def record_episode(env: CorridorEnv, choose) -> Demo:
    """Run one episode, `choose(pose)` picking each action (the one actually taken)."""
    _, info = env.reset()
    poses, actions = [info["pose"]], []
    while True:
        action = int(choose(info["pose"]))
        _, _, terminated, truncated, info = env.step(action)
        actions.append(action)
        poses.append(info["pose"])
        if terminated or truncated:
            return demo_from(actions, poses, bool(terminated))


def demo_from(actions, poses, success: bool) -> Demo:
    return Demo(
        np.asarray(actions, dtype=np.int64).reshape(-1),
        np.asarray(poses, dtype=np.float64).reshape(-1, 3),
        bool(success),
    )


# -- files ------------------------------------------------------------------------------------
def save(path: Path, demos: DemoSet) -> Path:
    """Write atomically (a temporary file renamed), so a crash or Ctrl-C never leaves half a
    file, nor the temporary one."""
    path = Path(path)
    episodes = demos.episodes
    arrays = {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "source": np.array(demos.source),
        "env": np.array(json.dumps(demos.env, sort_keys=True)),
        "lengths": np.array([d.steps for d in episodes], dtype=np.int64),
        "success": np.array([d.success for d in episodes], dtype=bool),
        "actions": np.concatenate([d.actions for d in episodes] or [np.zeros(0, np.int64)]),
        "poses": np.concatenate([d.poses for d in episodes] or [np.zeros((0, 3))]),
    }
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def load(path: Path) -> DemoSet:
    """Read one file, checking every array; a DemoError names what is wrong."""
    path = Path(path)
    if not path.exists():
        where = "" if path.is_absolute() else f" (a relative path is read from {Path.cwd()})"
        raise DemoError(f"{path}: no such file{where}")
    if not path.is_file():
        raise DemoError(f"{path}: not a file")
    if not zipfile.is_zipfile(path):
        raise DemoError(f"{path}: not a demonstration file (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ARRAYS if k not in data.files]
            if missing:
                raise DemoError(
                    f"{path}: not a demonstration file (no {', '.join(missing)}); "
                    "corridor-rl drive and corridor-rl demos record write them"
                )
            a = {k: data[k] for k in ARRAYS}
    except DemoError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as ex:
        raise DemoError(f"{path}: unreadable ({one_line(ex)})") from None
    version = a["format_version"]
    if version.shape != () or version.dtype.kind != "i" or int(version) != FORMAT_VERSION:
        raise DemoError(
            f"{path}: format_version={version.tolist()!r}; this corridor-rl reads version "
            f"{FORMAT_VERSION}"
        )
    try:
        env = json.loads(str(a["env"]))
    except ValueError as ex:
        raise DemoError(f"{path}: malformed env ({one_line(ex)})") from None
    if not isinstance(env, dict):
        raise DemoError(f"{path}: malformed env (not a JSON object)")
    lengths, success, actions, poses = a["lengths"], a["success"], a["actions"], a["poses"]
    ok = (
        lengths.ndim == 1
        and lengths.dtype.kind == "i"
        and len(lengths) >= 1
        and (lengths >= 1).all()
        and success.shape == lengths.shape
        and success.dtype == bool
        and actions.dtype.kind == "i"
        and actions.shape == (int(lengths.sum()),)
        and poses.dtype.kind == "f"
        and poses.shape == (int(lengths.sum()) + len(lengths), 3)
        and np.isfinite(poses).all()
    )
    if not ok:
        raise DemoError(
            f"{path}: malformed: expected >= 1 episodes of >= 1 steps, sum(lengths) int actions "
            "and sum(lengths + 1) x 3 finite poses"
        )
    episodes, a0, p0 = [], 0, 0
    for n, won in zip(lengths.tolist(), success.tolist(), strict=True):
        episodes.append(
            Demo(actions[a0 : a0 + n].astype(np.int64), poses[p0 : p0 + n + 1], won, str(path))
        )
        a0, p0 = a0 + n, p0 + n + 1
    return DemoSet(episodes, env, str(a["source"]), [(str(path), env)])


def load_path(path: Path) -> DemoSet:
    """A file, or every `*.npz` in a folder (in name order), as one set of episodes."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix == ".npz" and p.is_file())
        if not files:
            raise DemoError(f"{path}: a folder without demonstration files (*.npz)")
        sets = [load(p) for p in files]
        return DemoSet(
            [e for s in sets for e in s.episodes],
            sets[0].env,
            "; ".join(sorted({s.source for s in sets})),
            [f for s in sets for f in s.files],
        )
    return load(path)


# -- checking ---------------------------------------------------------------------------------
FORMER_DEFAULTS = {"actions": "discrete", "obstacles": []}


def corridor_differences(theirs: dict, ours: dict) -> list[tuple[str, object, object]]:
    """The keys, with both values, in which two recorded corridors differ as a run sees them.
    Both the check before training and `corridor-rl demos show` use it, so that show never
    calls one corridor what a run refuses as two."""
    diffs = []
    for key in sorted(set(theirs) | set(ours)):
        if key in POSE_NEUTRAL_KEYS:
            continue
        # A key the file predates means its default then: files written before continuous
        # actions and obstacles existed are discrete, empty corridors.
        a, b = (env.get(key, FORMER_DEFAULTS.get(key)) for env in (theirs, ours))
        if key == "obstacles" and not a and not b:
            continue
        if not _same(a, b):
            diffs.append((key, a, b))
    return diffs


def check_corridor(demos: DemoSet, env_cfg: EnvConfig) -> None:
    """Refuse demonstrations recorded in another corridor, naming the first key that differs."""
    here = env_record(env_cfg)
    for s_path, env in demos.files or [("demonstrations", demos.env)]:
        diffs = corridor_differences(env, here)
        if diffs:
            key, theirs, ours = diffs[0]
            raise DemoError(
                f"{s_path}: recorded in another corridor: env.{key}={theirs!r} there, {ours!r} here"
            )


def corridors(demos: DemoSet) -> list[tuple[dict, list[str]]]:
    """The distinct corridors of a set's files (as check_corridor tells them apart), each with
    its files in order: a run can use the files of one of them only."""
    groups: list[tuple[dict, list[str]]] = []
    for s_path, env in demos.files or [("demonstrations", demos.env)]:
        for first, paths in groups:
            if not corridor_differences(env, first):
                paths.append(s_path)
                break
        else:
            groups.append((env, [s_path]))
    return groups


def _same(a, b) -> bool:
    if isinstance(a, int | float) and isinstance(b, int | float):
        return float(a) == float(b)
    return a == b


def replay(demo: Demo, env: CorridorEnv) -> tuple[np.ndarray, bool]:
    """Re-run the recorded start heading and actions: the poses and whether the goal was reached."""
    _, info = env.reset(options={"heading": demo.start[2]})
    poses = [info["pose"]]
    terminated = False
    for action in demo.actions.tolist():
        if not 0 <= action < env.n_actions:
            return np.asarray(poses), False
        _, _, terminated, truncated, info = env.step(action)
        poses.append(info["pose"])
        if terminated or truncated:
            break
    return np.asarray(poses, dtype=np.float64), bool(terminated)


def verify(demos: DemoSet, env_cfg: EnvConfig) -> None:
    """Refuse demonstrations whose re-run in this corridor differs from what was recorded.
    An episode longer than this run's `env.max_steps` is cut off there, in training too."""
    check_corridor(demos, env_cfg)
    env = CorridorEnv.from_config(env_cfg)
    for k, demo in enumerate(demos.episodes):
        where = f"{demo.origin or 'demonstrations'}: episode {k}"
        bad = np.flatnonzero((demo.actions < 0) | (demo.actions >= env.n_actions))
        if len(bad):
            raise DemoError(
                f"{where}: action {int(demo.actions[bad[0]])} at step {int(bad[0]) + 1} is not "
                f"one of 0..{env.n_actions - 1}"
            )
        poses, success = replay(demo, env)
        n = min(len(poses), len(demo.poses))
        diff = np.abs(poses[:n] - demo.poses[:n])
        diff[:, 2] = np.abs((diff[:, 2] + math.pi) % (2 * math.pi) - math.pi)
        off = np.flatnonzero((diff > POSE_TOLERANCE).any(axis=1))
        if len(off):
            i = int(off[0])
            raise DemoError(
                f"{where} diverges at step {i}: replayed pose {fmt_pose(poses[i])}, recorded "
                f"{fmt_pose(demo.poses[i])} (another corridor or version?)"
            )
        cut_off = len(poses) - 1 == env.max_steps < demo.steps  # this run's step limit
        if not cut_off and (len(poses) != len(demo.poses) or success != demo.success):
            raise DemoError(
                f"{where} diverges: the replay ends after {len(poses) - 1} steps "
                f"({'goal' if success else 'no goal'}), the recording after {demo.steps} "
                f"({'goal' if demo.success else 'no goal'})"
            )


def fmt_pose(pose) -> str:
    x, y, h = (float(v) for v in pose)
    return f"(x={x:.6g}, y={y:.6g}, heading={math.degrees(h):.6g} deg)"
