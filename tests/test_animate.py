"""`corridor-rl animate`: one GIF frame per pose, of a run's evaluation episode or of a
demonstration; mistakes end in one line and exit code 2. A short corridor keeps it quick."""

from __future__ import annotations

import shutil
import signal

import pandas as pd
import pytest
from helpers import (
    assert_left_as_it_was,
    folder_in_the_way,
    never_called,
    run_cli,
    signal_on_call,
    signals_reaching_the_test_fail_it,
)
from PIL import Image

from corridor_rl.cli.animate import animate_command
from corridor_rl.learn import demos as dm

SHORT = ["env.length=200", "env.reward_depth=50", "env.start_y=40"]  # about 11 steps to go


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("anim") / "run"
    run_cli("train", "+experiment=smoke", *SHORT, "env.max_steps=25", f"hydra.run.dir={out}")
    return out


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("anim") / "d.npz"
    run_cli(
        "demos",
        "record",
        "--teacher",
        "scripted",
        "--noise",
        "0.3",
        "--episodes",
        "3",
        "--out",
        str(out),
        *SHORT,
    )
    return out


def frames(path) -> int:
    with Image.open(path) as im:
        return im.n_frames


def test_run_episode_has_one_frame_per_pose(short_run, tmp_path):
    paths = pd.read_csv(short_run / "paths.csv")
    last = int(paths["round"].max())
    poses = paths[(paths["round"] == last) & (paths["episode"] == 1)]
    out = tmp_path / "a.gif"
    proc = run_cli("animate", str(short_run), "--episode", "1", "--out", str(out))
    assert frames(out) == len(poses) and f"{len(poses)} frames" in proc.stdout
    # --round picks the first recorded evaluation; the default --out goes beside the run.
    first = paths[(paths["round"] == 0) & (paths["episode"] == 0)]
    assert animate_command([str(short_run), "--round", "0"]) == 0  # in process: quicker
    assert frames(short_run / "animation-round0-episode0.gif") == len(first)
    # The frame is 2.9 × 6.4 inches: 290 × 640 pixels at the default --dpi 100; at the default
    # --fps 15 it lasts 70 ms, the nearest whole hundredth of a second a GIF keeps (Pillow's
    # writer asked for 66 ms, which the GIF cut to 60), and the line says so.
    with Image.open(out) as im:
        assert im.size == (290, 640) and im.info["duration"] == 70
    assert f"({len(poses) * 0.07:.1f} s, 70 ms a frame)" in proc.stdout
    assert animate_command([str(short_run), "--out", str(tmp_path / "s.gif"), "--dpi", "50"]) == 0
    with Image.open(tmp_path / "s.gif") as im:
        assert im.size == (145, 320)


def test_demo_episode_has_one_frame_per_pose(demo_file, tmp_path):
    demos = dm.load(demo_file)
    out = tmp_path / "d.gif"
    run_cli("animate", str(demo_file), "--episode", "2", "--out", str(out), new_process=True)
    assert frames(out) == demos.episodes[2].steps + 1


@pytest.mark.parametrize(
    "args, expected",
    [
        (["RUN", "--round", "3"], "--round 3 not recorded in paths.csv; recorded: 0, 8"),
        (["RUN", "--episode", "7"], "--episode 7 not in round 8"),
        (["DEMO", "--round", "1"], "only for a run directory"),
        (["DEMO", "--episode", "3"], "--episode 3 not in the file; episodes: 0..2"),
        (["DEMO", "--out", "OUT.png"], "must end in .gif or .mp4"),
        (["DEMO", "--out", "EXISTING"], "exists"),
        (["NOWHERE"], "no such run directory or demonstration file"),
        (["EMPTYDIR"], "no .hydra/config.yaml"),
        (["DEMO", "--fps", "0"], "--fps=0"),
        (["DEMO", "--dpi", "10"], "--dpi"),
        (["UNFINISHED"], "summary.json: missing: the run did not complete"),
        (["SWEEP"], "a sweep, not one run: give one of its runs"),
    ],
)
def test_mistakes_are_one_line_exit_2(short_run, demo_file, tmp_path, capsys, args, expected):
    existing = tmp_path / "e.gif"
    existing.write_bytes(b"keep")
    (tmp_path / "empty").mkdir()
    unfinished = tmp_path / "unfinished"  # a run stopped before its end: no summary.json
    shutil.copytree(short_run, unfinished)
    (unfinished / "summary.json").unlink()
    swap = {
        "RUN": str(short_run),
        "DEMO": str(demo_file),
        "OUT.png": str(tmp_path / "o.png"),
        "EXISTING": str(existing),
        "NOWHERE": str(tmp_path / "nope"),
        "EMPTYDIR": str(tmp_path / "empty"),
        "UNFINISHED": str(unfinished),
        "SWEEP": str(tmp_path / "sweep"),
    }
    (tmp_path / "sweep").mkdir()
    (tmp_path / "sweep" / "multirun.yaml").write_text("hydra: {}\n")
    assert animate_command([swap.get(a, a) for a in args]) == 2  # in process: quicker
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], lines
    assert existing.read_bytes() == b"keep"
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_a_folder_as_out_is_refused_before_drawing(demo_file, tmp_path, monkeypatch, capsys, force):
    """A folder named like the file, with or without --force: refused before any frame is drawn
    (the file could never replace it), and without suggesting --force."""
    from corridor_rl.cli import animate as an

    folder = folder_in_the_way(tmp_path / "d.gif")
    monkeypatch.setattr(an, "animate", never_called("drew"))
    assert animate_command([str(demo_file), "--out", str(folder), *force]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"corridor-rl: --out {folder}: is a folder; give a file path (.gif or .mp4)"]
    assert_left_as_it_was(folder)


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_animation_leaves_out_as_it_was(
    demo_file, tmp_path, monkeypatch, signum, code
):
    """Ctrl-C or SIGTERM after the third frame: one line, the shell's code, and the file that
    --force would have replaced still whole (the writer had begun a file of its own)."""
    from matplotlib import animation

    out = tmp_path / "d.gif"
    out.write_bytes(b"keep")
    signal_on_call(animation.PillowWriter, "grab_frame", 3, signum, monkeypatch)
    with signals_reaching_the_test_fail_it():
        proc = run_cli("animate", str(demo_file), "--out", str(out), "--force", check=False)
    assert proc.returncode == code, proc.stderr
    name = signal.Signals(signum).name
    assert proc.stderr.strip().splitlines() == [
        f"corridor-rl: animate: interrupted by {name}; nothing written; --out is as it was"
    ]
    assert out.read_bytes() == b"keep"
    assert [p.name for p in tmp_path.iterdir()] == ["d.gif"]  # no partial file left beside it
