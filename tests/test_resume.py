"""Completed results are never overwritten, and an interrupted sweep finishes with resume=true.

- resume=true skips the jobs whose summary.json holds the same config and reruns the others from
  scratch, with the same bytes as before;
- a run directory holding a completed run is refused (exit 2, one line) to a different config,
  and to the same one without resume=true, before anything in it changes;
- `guard_completed_run` puts back the `.hydra/` files that Hydra rewrites when a job starts.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from helpers import run_cli
from omegaconf import OmegaConf

from corridor_rl.run.app import RunDirError, comparable_config, guard_completed_run

SWEEP = ("-m", "+experiment=smoke", "seed=0,1,2")
RESULTS = ("eval.csv", "train.csv", "paths.csv", "hedger.npz", "summary.json")


def snapshot(run_dir: Path) -> dict[str, tuple[bytes, int]]:
    """Bytes and mtime of every file a run writes, and of Hydra's record of its config."""
    files = [run_dir / name for name in RESULTS] + sorted((run_dir / ".hydra").glob("*.yaml"))
    return {
        str(p.relative_to(run_dir)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in files
        if p.exists()
    }


def contents(snap: dict) -> dict[str, bytes]:
    return {name: data for name, (data, _) in snap.items()}


def results(snap: dict) -> dict:
    return {name: snap[name] for name in RESULTS if name in snap}


def without_wall_clock(train_csv: bytes) -> list[str]:
    return [line.rsplit(",", 2)[0] for line in train_csv.decode().splitlines()]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sweep") / "s"
    run_cli("train", *SWEEP, f"hydra.sweep.dir={root}")
    return root


def test_resume_skips_completed_jobs_and_reruns_the_rest(sweep):
    before = {job: snapshot(sweep / job) for job in ("0", "1", "2")}
    assert all("summary.json" in snap for snap in before.values())
    # Job 1 as a kill leaves it: no summary.json, rows cut short, no hedger.npz.
    (sweep / "1" / "summary.json").unlink()
    (sweep / "1" / "hedger.npz").unlink()
    for name in ("eval.csv", "train.csv"):
        lines = (sweep / "1" / name).read_text().splitlines(keepends=True)
        (sweep / "1" / name).write_text("".join(lines[: len(lines) // 2]))

    proc = run_cli("train", *SWEEP, f"hydra.sweep.dir={sweep}", "resume=true")
    for job in ("0", "2"):
        now = snapshot(sweep / job)
        # Results untouched (bytes and mtime); .hydra/, rewritten by Hydra, put back as it was.
        assert results(now) == results(before[job])
        assert contents(now) == contents(before[job])
        assert f"{sweep / job} already completed with this config; skipped" in proc.stderr
    after = snapshot(sweep / "1")
    assert "summary.json" in after
    for name in ("eval.csv", "paths.csv"):
        assert after[name][0] == before["1"][name][0]
    assert without_wall_clock(after["train.csv"][0]) == without_wall_clock(
        before["1"]["train.csv"][0]
    )
    assert after[".hydra/config.yaml"][0] == before["1"][".hydra/config.yaml"][0].replace(
        b"resume: false", b"resume: true"
    )


def test_a_completed_sweep_is_refused_without_resume(sweep):
    before = {job: snapshot(sweep / job) for job in ("0", "1", "2")}
    proc = run_cli("train", *SWEEP, f"hydra.sweep.dir={sweep}", check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"corridor-rl: {sweep / '0'}: already holds this completed run; pass resume=true to "
        "skip it, or choose another hydra.run.dir / hydra.sweep.dir"
    ]
    assert {job: snapshot(sweep / job) for job in before} == before


def test_a_completed_run_is_never_written_into(smoke_run, tmp_path):
    smoke_run = Path(shutil.copytree(smoke_run, tmp_path / "run"))
    before = snapshot(smoke_run)
    hydra_config = (smoke_run / ".hydra" / "config.yaml").read_bytes()
    for overrides, says in [
        (("seed=1",), "already holds a completed run with a different config"),
        (("agent.bandwidth=0.1", "resume=true"), "with a different config"),
        ((), "already holds this completed run; pass resume=true"),
    ]:
        proc = run_cli(
            "train", "+experiment=smoke", f"hydra.run.dir={smoke_run}", *overrides, check=False
        )
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and says in lines[0] and str(smoke_run) in lines[0]
        assert snapshot(smoke_run) == before
    # The same config with resume=true: skipped, nothing rewritten but Hydra's record, restored.
    proc = run_cli("train", "+experiment=smoke", f"hydra.run.dir={smoke_run}", "resume=true")
    assert "skipped (resume=true)" in proc.stderr
    assert contents(snapshot(smoke_run)) == contents(before)
    assert (smoke_run / ".hydra" / "config.yaml").read_bytes() == hydra_config
    assert results(snapshot(smoke_run)) == results(before)


def test_a_sweep_over_a_completed_job_with_another_config_is_refused_up_front(sweep, tmp_path):
    """Preflight checks every job's directory before any job runs."""
    before = snapshot(sweep / "0")
    proc = run_cli(
        "train", "-m", "+experiment=smoke", "seed=5,6,7,8", f"hydra.sweep.dir={sweep}", check=False
    )
    assert proc.returncode == 2
    assert "already holds a completed run with a different config" in proc.stderr
    assert not (sweep / "3").exists()
    assert snapshot(sweep / "0") == before


def test_guard_puts_hydra_files_back(tmp_path):
    """In a job, Hydra has already rewritten .hydra/; the guard restores what the run recorded,
    whether it skips the run or refuses it."""
    run_dir = tmp_path / "run"
    (run_dir / ".hydra").mkdir(parents=True)
    stored = OmegaConf.create({"seed": 0, "progress": False, "resume": False})
    recorded = {"config.yaml": "seed: 0\n", "overrides.yaml": "- seed=0\n"}
    summary = {"config": comparable_config(stored), "hydra_files": recorded}
    (run_dir / "summary.json").write_text(json.dumps(summary))

    def hydra_rewrites():
        for name in recorded:
            (run_dir / ".hydra" / name).write_text("rewritten by Hydra\n")

    def on_disk():
        return {name: (run_dir / ".hydra" / name).read_text() for name in recorded}

    hydra_rewrites()
    with pytest.raises(RunDirError, match="different config"):
        guard_completed_run(run_dir, OmegaConf.create({"seed": 1, "resume": False}), False)
    assert on_disk() == recorded
    hydra_rewrites()
    with pytest.raises(RunDirError, match="pass resume=true"):
        guard_completed_run(run_dir, stored, False)
    assert on_disk() == recorded
    hydra_rewrites()
    resumed = OmegaConf.create({"seed": 0, "progress": True, "resume": True})
    assert guard_completed_run(run_dir, resumed, True) == summary
    assert on_disk() == recorded

    (run_dir / "summary.json").write_text("{not json")
    with pytest.raises(RunDirError, match="unreadable"):
        guard_completed_run(run_dir, stored, True)


def test_a_run_from_before_an_option_existed_is_the_same_run_at_its_default():
    from corridor_rl.run.app import same_config

    old = {"agent": {"name": "hedger", "alpha": 0.2}, "seed": 0}
    assert same_config(old, {"agent": {"name": "hedger", "alpha": 0.2, "gamma": 0.99}, "seed": 0})
    assert not same_config(
        old, {"agent": {"name": "hedger", "alpha": 0.2, "gamma": 0.5}, "seed": 0}
    )
    assert not same_config(old, {"agent": {"name": "hedger", "alpha": 0.3}, "seed": 0})
    assert not same_config(
        {**old, "gone": 1}, {"agent": {"name": "hedger", "alpha": 0.2}, "seed": 0}
    )


def test_a_completed_run_of_an_agent_that_needs_other_actions_is_the_same_run():
    """SAC needs env.actions=continuous; the defaults a run is compared against must not be
    refused for it (a whole default TrainConfig with SAC's agent is)."""
    from corridor_rl.run.app import same_config

    sac = {"env": {"actions": "continuous"}, "agent": {"name": "sac", "tau": 0.005}, "seed": 3}
    assert same_config(sac, sac)
    assert same_config(sac, {**sac, "agent": {**sac["agent"], "batch_size": 256}})
    assert not same_config(sac, {**sac, "agent": {**sac["agent"], "batch_size": 64}})


def test_a_folder_another_run_is_writing_into_is_refused(tmp_path):
    """Two runs started in the same second get the same default folder (outputs/runs/DATE/
    HH-MM-SS): the later one overwrote the earlier's files and both ended well. A run now holds
    its folder while it writes; a second `corridor-rl train` into it is refused in one line
    (exit 2), and the first run completes with its own config."""
    import os
    import signal
    import subprocess
    import sys
    import time

    first = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "corridor_rl", "train", "+experiment=smoke", "seed=1",
         "schedule.phase2_rounds=400", f"hydra.run.dir={first}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONHASHSEED": "0"},
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not (first / "train.csv").exists() and time.monotonic() < deadline:
            time.sleep(0.1)  # the first run is writing
        second = run_cli("train", "+experiment=smoke", "seed=2", f"hydra.run.dir={first}",
                         check=False)  # fmt: skip
        assert second.returncode == 2, second.stderr
        assert second.stderr.strip().splitlines() == [
            f"corridor-rl: hydra.run.dir={first}: another corridor-rl process is writing there; "
            "wait for it to end, or choose another hydra.run.dir"
        ]
        assert proc.poll() is None  # still running, its files untouched by the second
        assert OmegaConf.load(first / ".hydra" / "overrides.yaml")[1] == "seed=1"
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 143, proc.stderr.read()


def test_a_sweep_folder_another_process_holds_is_refused(tmp_path):
    """The same for a sweep: its folder is held by the process that launches its jobs."""
    import fcntl
    import os

    folder = tmp_path / "sweep"
    folder.mkdir()
    held = os.open(folder, os.O_RDONLY)  # as another corridor-rl process holds it
    try:
        fcntl.flock(held, fcntl.LOCK_EX)
        proc = run_cli("train", "-m", "+experiment=smoke", "seed=0,1",
                       f"hydra.sweep.dir={folder}", check=False)  # fmt: skip
    finally:
        os.close(held)
    assert proc.returncode == 2, proc.stderr
    assert "another corridor-rl process is writing there" in proc.stderr
    assert list(folder.iterdir()) == []  # nothing written
    again = run_cli("train", "-m", "+experiment=smoke", "seed=0", f"hydra.sweep.dir={folder}")
    assert again.returncode == 0 and (folder / "0" / "summary.json").is_file()
