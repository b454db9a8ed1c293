"""`corridor-rl demos record|show`: the file a controller writes replays exactly; mistakes end
in one line and exit code 2, and nothing earlier is overwritten."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import CLI, assert_left_as_it_was, folder_in_the_way, never_called, run_cli

from corridor_rl.cli.demos import demos_command
from corridor_rl.learn import demos as dm
from corridor_rl.sim.config import EnvConfig


def test_record_then_show_then_replay(tmp_path):
    out = tmp_path / "s.npz"
    proc = run_cli(
        "demos",
        "record",
        "--teacher",
        "scripted",
        "--noise",
        "0.2",
        "--episodes",
        "4",
        "--out",
        str(out),
        new_process=True,  # the command end to end, in its own process
    )
    assert f"wrote {out}: 4 episodes by the scripted controller, noise 0.2" in proc.stdout
    demos = dm.load(out)
    assert demos.source == "scripted controller, noise 0.2 (not a person)"
    assert len(demos.episodes) == 4
    dm.verify(demos, EnvConfig())  # re-run: the same poses
    shown = run_cli("demos", "show", str(out)).stdout
    assert "4 episodes; source: scripted controller, noise 0.2 (not a person)" in shown
    for k, d in enumerate(demos.episodes):
        assert f"| {k} | {d.steps} | {'yes' if d.success else 'no'} |" in shown


def test_record_is_deterministic_and_seeded(tmp_path):
    for name, seed in (("a", "1"), ("b", "1"), ("c", "2")):
        run_cli(
            "demos",
            "record",
            "--teacher",
            "supplied",
            "--episodes",
            "3",
            "--seed",
            seed,
            "--out",
            str(tmp_path / f"{name}.npz"),
        )
    a, b, c = (dm.load(tmp_path / f"{n}.npz") for n in "abc")
    assert all(
        np.array_equal(x.poses, y.poses) for x, y in zip(a.episodes, b.episodes, strict=True)
    )
    assert not np.array_equal(a.episodes[0].poses[0], c.episodes[0].poses[0])


def test_record_in_another_corridor(tmp_path):
    out = tmp_path / "w.npz"
    run_cli(
        "demos",
        "record",
        "--teacher",
        "scripted",
        "--episodes",
        "2",
        "--out",
        str(out),
        "env.width=400",
        "env.start_x=200",
    )
    demos = dm.load(out)
    assert demos.env["width"] == 400.0
    dm.verify(demos, EnvConfig(width=400.0, start_x=200.0))
    with pytest.raises(dm.DemoError, match="another corridor"):
        dm.verify(demos, EnvConfig())


def test_show_names_each_corridor_of_a_folder(tmp_path):
    """A folder whose files were recorded in two corridors (as a run's check sees them): show
    lists both with their files, and says a run takes one; env.max_steps, which the check
    ignores, is shown apart as "recorded with", not as the corridor."""
    for name, env in (("a", []), ("w", ["env.width=400", "env.start_x=200"])):
        out = str(tmp_path / f"{name}.npz")
        run_cli(
            "demos", "record", "--teacher", "scripted", "--episodes", "1", "--out", out,
            "env.max_steps=20", *env,
        )  # fmt: skip
    with pytest.raises(dm.DemoError, match="w.npz: recorded in another corridor"):
        dm.verify(dm.load_path(tmp_path), EnvConfig())  # the run refuses the folder
    lines = run_cli("demos", "show", str(tmp_path)).stdout.splitlines()
    assert "corridor 1: the default corridor: a.npz (episode 0)" in lines
    assert "corridor 2: env.start_x=200.0, env.width=400.0: w.npz (episode 1)" in lines
    assert any(line.startswith("2 corridors: a run can use only one") for line in lines)
    one = run_cli("demos", "show", str(tmp_path / "a.npz")).stdout.splitlines()
    assert one[1:3] == [
        "corridor: the default corridor",
        "recorded with: env.max_steps=20 (not part of the corridor: a run uses its own)",
    ]


@pytest.mark.parametrize(
    "args, expected",
    [
        (["record", "--teacher", "robot", "--episodes", "1"], "invalid choice: 'robot'"),
        (["record", "--teacher", "scripted", "--episodes", "0"], "--episodes=0"),
        (["record", "--teacher", "scripted", "--episodes", "1", "--noise", "2"], "--noise=2.0"),
        (["record", "--teacher", "scripted", "--episodes", "1", "env.width=5"], "env.width=5"),
        (["record", "--teacher", "scripted", "--episodes", "1", "env.nope=5"], "unknown key"),
        (["record", "--teacher", "scripted", "--episodes", "1", "width=5"], "env.KEY=VALUE"),
        (["record", "--teacher", "scripted", "--episodes", "1", "EXISTING"], "exists"),
        (["show", "MISSING"], "no such file"),
        (["show", "TEXT"], "not an .npz archive"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_mistakes_are_one_line_exit_2(tmp_path, capsys, args, expected):
    existing = tmp_path / "e.npz"
    existing.write_bytes(b"keep me")
    (tmp_path / "t.npz").write_text("text")
    args = [
        a.replace("MISSING", str(tmp_path / "m.npz")).replace("TEXT", str(tmp_path / "t.npz"))
        for a in args
    ]
    if args[0] == "record":
        out = existing if "EXISTING" in args else tmp_path / "new.npz"
        args = [a for a in args if a != "EXISTING"] + ["--out", str(out)]
    assert demos_command(args) == 2  # in process: quicker; the CLI's own path is tested above
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], lines
    assert not lines[0].startswith("corridor-rl: corridor-rl")  # the command named once
    assert existing.read_bytes() == b"keep me"
    assert not (tmp_path / "new.npz").exists()


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_a_folder_as_out_is_refused_before_recording(tmp_path, monkeypatch, capsys, force):
    """A folder named like the file, with or without --force: refused before any episode is
    recorded (the file could never replace it), and without suggesting --force."""
    folder = folder_in_the_way(tmp_path / "s.npz")
    monkeypatch.setattr(dm, "record_episode", never_called("recorded"))
    args = ["record", "--teacher", "scripted", "--episodes", "1", "--out", str(folder), *force]
    assert demos_command(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"corridor-rl: --out {folder}: is a folder; give a file path (.npz)"]
    assert_left_as_it_was(folder)


def test_a_save_cut_short_leaves_the_old_file_and_no_temporary_one(tmp_path, monkeypatch):
    """Ctrl-C while the file is being compressed: the earlier file stays whole and the
    temporary one beside it is gone."""
    out = tmp_path / "d.npz"
    demos = dm.DemoSet([], dm.env_record(EnvConfig()), "test")
    dm.save(out, demos)
    before = out.read_bytes()

    def cut_short(f, **arrays):
        f.write(b"half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(dm.np, "savez_compressed", cut_short)
    with pytest.raises(KeyboardInterrupt):
        dm.save(out, demos)
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["d.npz"]


def test_show_into_a_pipe_whose_reader_left_is_no_error(tmp_path):
    """`corridor-rl demos show FILE | head`: the reader closes the pipe before the table is
    written; the command ends quietly with 0, as `plot` does, instead of a BrokenPipeError."""
    out = tmp_path / "s.npz"
    run_cli("demos", "record", "--teacher", "scripted", "--episodes", "3", "--out", str(out))
    proc = subprocess.Popen(
        [*CLI, "demos", "show", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONHASHSEED": "0"},
    )  # fmt: skip
    proc.stdout.close()  # gone before the command writes a line
    assert proc.wait(timeout=120) == 0
    assert proc.stderr.read() == b""


def test_a_missing_out_folder_is_made_and_one_that_cannot_be_is_refused(tmp_path, capsys):
    """drive, demos record and animate refused an --out in a missing folder, where train and
    plot make theirs: README's `drive --out demos/me.npz` failed outside the checkout."""
    out = tmp_path / "new" / "sub" / "s.npz"
    assert demos_command(["record", "--teacher", "scripted", "--episodes", "1",
                          "--out", str(out), "env.max_steps=20"]) == 0  # fmt: skip
    assert out.is_file()
    capsys.readouterr()
    nowhere = Path("/proc/corridor_rl_test/s.npz")  # no folder can be made in /proc
    assert demos_command(["record", "--teacher", "scripted", "--episodes", "1",
                          "--out", str(nowhere)]) == 2  # fmt: skip
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"corridor-rl: --out {nowhere}: "), lines
    assert "cannot be made" in lines[0]
