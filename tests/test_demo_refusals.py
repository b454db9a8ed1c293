"""Every unusable demonstration file is refused before training: one line naming the file and
the problem, exit code 2, no traceback and no run directory. Each case runs the command's entry
point (tests/helpers.py's run_cli, in process)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_refused, run_cli, train_refusals

from corridor_rl.learn import demos as dm
from corridor_rl.learn.teachers import Noisy, Scripted
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv


def good_arrays() -> dict:
    env = CorridorEnv.from_config(EnvConfig())
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    teacher = Noisy(Scripted(), 0.2)
    eps = [dm.record_episode(env, lambda p: teacher.action(p, env.geometry, rng)) for _ in range(2)]
    return {
        "format_version": np.array(1),
        "source": np.array("test"),
        "env": np.array(json.dumps(dm.env_record(EnvConfig()))),
        "lengths": np.array([d.steps for d in eps]),
        "success": np.array([d.success for d in eps]),
        "actions": np.concatenate([d.actions for d in eps]),
        "poses": np.concatenate([d.poses for d in eps]),
    }


def changed(**kw) -> dict:
    a = good_arrays()
    for key, fn in kw.items():
        a[key] = fn(a[key])
    return a


def nudge_pose(p):
    p = p.copy()
    p[5, 1] += 1.0  # one pose a pixel off: the re-run cannot give it
    return p


def bad_action(a):
    a = a.copy()
    a[3] = 12
    return a


def other_env(_):
    return np.array(json.dumps(dm.env_record(EnvConfig(width=400.0))))


# id -> (how to make teacher.path in a folder, substrings the message must hold)
CASES = {
    "no path": (None, ["teacher.path=None", "required with teacher=demos"]),
    "missing file": ("missing", ["no such file"]),
    "not an archive": ("text", ["not a demonstration file (not an .npz archive)"]),
    "other arrays": ({"x": np.arange(3)}, ["not a demonstration file (no format_version"]),
    "newer version": (changed(format_version=lambda v: np.array(2)), ["format_version=2"]),
    "malformed": (changed(poses=lambda p: p[:-1]), ["malformed"]),
    "other corridor": (changed(env=other_env), ["another corridor", "env.width=400.0 there"]),
    "diverging pose": (changed(poses=nudge_pose), ["episode 0 diverges at step 5"]),
    "diverging outcome": (changed(success=lambda s: ~s), ["episode 0 diverges", "no goal"]),
    "bad action": (changed(actions=bad_action), ["action 12 at step 4", "0..11"]),
    "empty folder": ("folder", ["a folder without demonstration files"]),
    "bad file in a folder": ("folder-bad", ["b.npz", "not an .npz archive"]),
}


def make_path(root: Path, spec) -> str | None:
    if spec is None:
        return None
    if spec == "missing":
        return str(root / "nope.npz")
    if spec == "text":
        (root / "d.npz").write_text("not a demo\n")
        return str(root / "d.npz")
    if spec in ("folder", "folder-bad"):
        folder = root / "demos"
        folder.mkdir()
        if spec == "folder-bad":
            np.savez(folder / "a.npz", **good_arrays())
            (folder / "b.npz").write_text("oops")
        return str(folder)
    np.savez(root / "d.npz", **spec)
    return str(root / "d.npz")


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("demo_refusals")
    jobs = {}
    for name, (spec, _) in CASES.items():
        where = root / name.replace(" ", "_")
        where.mkdir()
        path = make_path(where, spec)
        jobs[name] = (where, ["teacher=demos"] + ([f"teacher.path={path}"] if path else []))

    return train_refusals(root, {name: ["+experiment=smoke", *o] for name, (_, o) in jobs.items()})


@pytest.mark.parametrize("name", list(CASES))
def test_unusable_demonstrations_are_refused_in_one_line(outcomes, name):
    proc, where = outcomes[name]
    assert_refused(proc, where, "corridor-rl: config error: teacher.path=", CASES[name][1])


def test_a_sweep_with_demos_is_refused_before_any_job(tmp_path):
    proc = run_cli(
        "train",
        "-m",
        "+experiment=smoke",
        "teacher=supplied,demos",
        f"teacher.path={tmp_path / 'nope.npz'}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        check=False,
        timeout=120,
    )
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "no such file" in proc.stderr
    assert not (tmp_path / "sweep").exists()


def test_good_demonstrations_train(tmp_path):
    np.savez(tmp_path / "d.npz", **good_arrays())
    run_cli(
        "train",
        "+experiment=smoke",
        "teacher=demos",
        f"teacher.path={tmp_path / 'd.npz'}",
        f"hydra.run.dir={tmp_path / 'run'}",
    )
    assert (tmp_path / "run" / "summary.json").is_file()


def test_a_missing_relative_path_says_where_it_was_read_from(tmp_path, monkeypatch):
    """`+sweep=teachers` run outside the checkout: its demos/... path is read from the current
    folder, and the refusal says which."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(dm.DemoError) as relative:
        dm.load(Path("demos/none.npz"))
    assert (
        str(relative.value)
        == f"demos/none.npz: no such file (a relative path is read from {tmp_path})"
    )
    with pytest.raises(dm.DemoError) as absolute:
        dm.load(tmp_path / "none.npz")
    assert str(absolute.value) == f"{tmp_path / 'none.npz'}: no such file"
