"""`corridor-rl drive`, headless: pygame's dummy video driver, key events posted as a person
would press them; the file it writes replays to the same poses."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
from helpers import (
    assert_left_as_it_was,
    folder_in_the_way,
    never_called,
    signals_reaching_the_test_fail_it,
)

from corridor_rl.cli import drive as dr
from corridor_rl.learn import demos as dm
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv
from corridor_rl.sim.render import pygame

K = pygame


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


def scripted_keys(script):
    """play's callback hook: after frame n, post the events of script[n] (they take effect
    from the next step on, as a key pressed between two frames does)."""

    def on_step(frame):
        for kind, key in script.get(frame, ()):
            pygame.event.post(pygame.event.Event(kind, key=key))

    return on_step


DOWN, UP = K.KEYDOWN, K.KEYUP
SCRIPT = {
    2: [(DOWN, K.K_LEFT)],  # steps 3-5: turn left
    5: [(UP, K.K_LEFT)],
    7: [(DOWN, K.K_LSHIFT), (DOWN, K.K_RIGHT)],  # step 8: shift+right, 60 degrees right
    8: [(UP, K.K_RIGHT), (UP, K.K_LSHIFT)],
    10: [(DOWN, K.K_RETURN)],  # the first run ends after 10 steps
    11: [(UP, K.K_RETURN)],
    # the second run goes straight on (no key) until it reaches the goal
    400: [(DOWN, K.K_ESCAPE)],  # the third, under way, is dropped when Esc quits
}


def test_drive_records_what_was_pressed_and_replays(tmp_path):
    out = tmp_path / "me.npz"
    said = []
    episodes = dr.drive(
        EnvConfig(), out, fps=1000, seed=3, on_step=scripted_keys(SCRIPT), say=said.append
    )
    assert len(episodes) >= 2
    first = episodes[0]
    assert first.steps == 10 and not first.success
    assert first.actions[2:5].tolist() == [0, 0, 0]  # left: +30 degrees
    assert first.actions[7] == 9  # shift+right: 330 - 30 = 300 degrees, i.e. 60 right
    assert set(first.actions[[0, 1, 5, 6, 8, 9]].tolist()) == {11}  # no key: straight on
    assert episodes[1].success  # straight on, with bump avoidance, reaches the goal
    assert "episode 0: 10 steps, ended with Enter" in said[0]
    assert "reached the goal" in said[1]
    assert any("dropped the unfinished run" in s for s in said)
    # The file holds exactly these episodes, and their re-run gives the same poses.
    loaded = dm.load(out)
    assert loaded.source == "person (corridor-rl drive)"
    assert len(loaded.episodes) == len(episodes)
    env = CorridorEnv.from_config(EnvConfig())
    for ep, again in zip(episodes, loaded.episodes, strict=True):
        assert np.array_equal(ep.poses, again.poses)
        poses, success = dm.replay(again, env)
        assert np.array_equal(poses, again.poses) and success == again.success
    dm.verify(loaded, EnvConfig())


def test_a_quick_tap_counts_for_one_step(tmp_path):
    """A key pressed and released between two frames, as most taps are at 8 steps a second:
    play alone would never see it held. A tap of left turns once; a tap of Enter ends the run."""
    tap = lambda key: [(DOWN, key), (UP, key)]  # noqa: E731
    script = {2: tap(K.K_LEFT), 6: tap(K.K_RETURN), 9: [(DOWN, K.K_ESCAPE)]}
    episodes = dr.drive(
        EnvConfig(), tmp_path / "me.npz", fps=1000, seed=3, on_step=scripted_keys(script),
        say=lambda s: None,
    )  # fmt: skip
    assert len(episodes) == 1 and episodes[0].steps == 6
    assert episodes[0].actions.tolist() == [11, 11, 0, 11, 11, 11]  # straight but the one turn


def test_quitting_before_a_run_finishes_writes_nothing(tmp_path):
    out = tmp_path / "me.npz"
    script = {3: [(DOWN, K.K_a)], 30: [(UP, K.K_a)], 60: [(DOWN, K.K_q)]}  # circle, then q quits
    episodes = dr.drive(
        EnvConfig(), out, fps=1000, seed=1, on_step=scripted_keys(script), say=lambda s: None
    )
    assert episodes == [] and not out.exists()  # nothing finished, nothing written


def test_drive_command_prints_and_refuses(tmp_path, monkeypatch, capsys):
    real = dr.drive

    def with_keys(*args, **kwargs):
        return real(
            *args,
            **kwargs,
            on_step=scripted_keys(
                {5: [(DOWN, K.K_RETURN)], 6: [(UP, K.K_RETURN), (DOWN, K.K_ESCAPE)]}
            ),
        )

    monkeypatch.setattr(dr, "drive", with_keys)
    out = tmp_path / "me.npz"
    assert dr.drive_command(["--out", str(out), "--fps", "1000", "--seed", "0"]) == 0
    printed = capsys.readouterr().out
    assert "episode 0: 5 steps, ended with Enter" in printed
    assert f"wrote {out}: 1 run, 0 reached the goal" in printed
    before = out.read_bytes()
    for args, expected in [
        (["--out", str(out)], "exists"),
        (["--out", str(tmp_path / "x.txt")], "must end in .npz"),
        (["--out", str(tmp_path / "x.npz"), "--fps", "0"], "--fps=0"),
        (["--out", str(tmp_path / "x.npz"), "env.speed=-1"], "env.speed=-1"),
        (["--out", str(tmp_path / "x.npz"), "--bogus"], "unrecognized arguments"),
    ]:
        assert dr.drive_command(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and expected in err[0], err
    assert out.read_bytes() == before


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_a_folder_as_out_is_refused_before_the_window_opens(tmp_path, monkeypatch, capsys, force):
    """A folder named like the file, with or without --force: refused before driving, since the
    file could never replace it (the driven episodes would be lost at the end)."""
    folder = folder_in_the_way(tmp_path / "me.npz")
    monkeypatch.setattr(dr, "drive", never_called("drove"))
    assert dr.drive_command(["--out", str(folder), *force]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"corridor-rl: --out {folder}: is a folder; give a file path (.npz)"]
    assert_left_as_it_was(folder)


def test_drive_without_a_display_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SDL_VIDEODRIVER", "no-such-driver")
    assert dr.drive_command(["--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "drive needs a window" in err[0]
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_keeps_the_finished_runs_and_ends_in_one_line(
    tmp_path, monkeypatch, capsys, signum, code
):
    """A person presses Ctrl-C in the terminal (or the session ends, SIGTERM) mid-run: the run
    finished before it is in the file, and the command ends in one line with the shell's code."""
    from corridor_rl.cli.main import main

    real = dr.drive
    keys = scripted_keys({5: [(DOWN, K.K_RETURN)], 6: [(UP, K.K_RETURN)]})

    def on_step(frame):
        keys(frame)
        if frame == 12:  # six steps into the second run
            os.kill(os.getpid(), signum)

    monkeypatch.setattr(dr, "drive", lambda *a, **kw: real(*a, **kw, on_step=on_step))
    out = tmp_path / "me.npz"
    with signals_reaching_the_test_fail_it():
        assert main(["drive", "--out", str(out), "--fps", "1000", "--seed", "0"]) == code
    err = capsys.readouterr().err.strip().splitlines()
    name = signal.Signals(signum).name
    assert err == [
        f"corridor-rl: drive: interrupted by {name}; each run was written to --out as it "
        "finished; the unfinished one is dropped"
    ]
    assert [d.steps for d in dm.load(out).episodes] == [5]
