"""Sweeps through `hydra/launcher=submitit_slurm` on a real SLURM cluster (`make test-slurm`
stands up a one-node one on this machine; the tests fail, never skip, without one).

- a sweep's results are the same bytes as the basic launcher's, and SLURM ran its jobs;
- a job cancelled mid-run (scancel) keeps complete CSV rows and no summary.json, the sweep says
  which job failed and where its log is, and `resume=true` finishes it with the results of an
  uninterrupted sweep, which `corridor-rl plot` then plots;
- a job that fails (a bad config that reaches the job, a crash before the task runs) is reported
  with its job id and log path, and the sweep's exit status is non-zero.
"""

from __future__ import annotations

import csv
import functools
import io
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import helpers
import pytest
from helpers import CLI

pytestmark = pytest.mark.slurm
# The cluster's path end to end: each command in a process of its own, as a user starts it
# (these run in `make test-slurm`, outside the suite's time).
run_cli = functools.partial(helpers.run_cli, new_process=True)

JOBS = ("0", "1", "2")
SMOKE = ("-m", "+experiment=smoke", "seed=0,1,2")
# Long enough (about 4 s a job) to cancel one mid-run; jobs one after another.
LONGER = ("-m", "+experiment=smoke", "schedule.phase2_rounds=30", "seed=0,1,2")
REPORT = re.compile(r"corridor-rl: job (\d+_\d+) failed: (.*); log: (\S+); rerun the sweep")


def slurm(*args: str, check: bool = True) -> str:
    return subprocess.run(
        list(args), capture_output=True, text=True, check=check, timeout=60
    ).stdout.strip()


@pytest.fixture(scope="module")
def partition() -> str:
    """The cluster's default partition; fails (not skips) when there is no cluster."""
    if shutil.which("sinfo") is None:
        pytest.fail("no SLURM here (no sinfo): run `make test-slurm`, which sets a cluster up")
    try:
        names = slurm("sinfo", "-h", "-o", "%P").split()
    except subprocess.CalledProcessError as ex:
        pytest.fail(f"sinfo failed ({ex.stderr.strip()}): run `make test-slurm`")
    default = [n for n in names if n.endswith("*")]
    assert default, f"no default partition in {names}"
    return default[0].rstrip("*")


def launcher(partition: str, *extra: str) -> tuple[str, ...]:
    """The keys README tells a cluster user to set."""
    return (
        "hydra/launcher=submitit_slurm",
        f"hydra.launcher.partition={partition}",
        "hydra.launcher.timeout_min=10",
        "hydra.launcher.cpus_per_task=1",
        "hydra.launcher.mem_gb=1",
        *extra,
    )


def without_wall_clock(train_csv: Path) -> list[str]:
    return [line.rsplit(",", 2)[0] for line in train_csv.read_text().splitlines()]


def assert_same_results(a: Path, b: Path) -> None:
    for job in JOBS:
        assert (a / job / "summary.json").exists() and (b / job / "summary.json").exists()
        for name in ("eval.csv", "paths.csv", "hedger.npz"):
            assert (a / job / name).read_bytes() == (b / job / name).read_bytes(), (job, name)
        assert without_wall_clock(a / job / "train.csv") == without_wall_clock(
            b / job / "train.csv"
        )


def array_ids(sweep: Path) -> set[str]:
    """The ids of the job arrays run into `sweep`, from the log folders submitit names after
    the jobs."""
    return {p.name.partition("_")[0] for p in (sweep / ".submitit").glob("[0-9]*_[0-9]*")}


def array_id(sweep: Path) -> str:
    ids = array_ids(sweep)
    assert len(ids) == 1, ids
    return ids.pop()


def accounting(array: str, seconds: float = 60, tasks: int = 0) -> dict[str, str]:
    """job id -> state, as SLURM's accounting recorded it once every job of the array has ended
    and has a record of its own: a job's result file can reach the submitter a moment before
    sacct stops calling it RUNNING, sacct can list the array as one record (`15`, or
    `15_[0-1]`) for a moment before its tasks' (`15_0`, `15_1`), and one task's record before
    the other's (CI read {'15_1': 'COMPLETED'} alone): with `tasks`, until it lists that many."""
    deadline = time.monotonic() + seconds
    while True:
        out = slurm("sacct", "-n", "-X", "-P", "-o", "JobID,State", "-j", array)
        states = dict(line.split("|") for line in out.splitlines())
        split = bool(states) and all(
            job.startswith(f"{array}_") and "[" not in job for job in states
        )
        ended = not {"RUNNING", "COMPLETING", "PENDING"} & set(states.values())
        if split and ended and len(states) >= tasks:
            return states
        if time.monotonic() > deadline:
            return states
        time.sleep(0.5)


def wait_until_ended(array: str, seconds: float = 120) -> None:
    deadline = time.monotonic() + seconds
    while slurm("squeue", "-h", "-j", array, "-o", "%i", check=False):
        assert time.monotonic() < deadline, f"jobs of array {array} still queued"
        time.sleep(0.5)


def assert_complete_rows(path: Path) -> list[str]:
    """Every line ends with a newline and has the header's fields, all of them numbers."""
    text = path.read_text()
    assert text.endswith("\n"), f"{path}: last row cut short"
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    assert body, f"{path}: no rows"
    for row in body:
        assert len(row) == len(header), row
        [float(v) for v in row]
    return text.splitlines(keepends=True)


def test_slurm_sweep_is_byte_identical_to_the_basic_launcher(tmp_path, partition):
    slurm_dir, basic_dir = tmp_path / "slurm", tmp_path / "basic"
    run_cli("train", *SMOKE, *launcher(partition), f"hydra.sweep.dir={slurm_dir}")
    run_cli("train", *SMOKE, "hydra/launcher=basic", f"hydra.sweep.dir={basic_dir}")
    assert_same_results(slurm_dir, basic_dir)
    array = array_id(slurm_dir)
    assert accounting(array, tasks=len(JOBS)) == {f"{array}_{job}": "COMPLETED" for job in JOBS}
    for job in JOBS:
        assert (slurm_dir / ".submitit" / f"{array}_{job}" / f"{array}_{job}_0_log.out").exists()


def test_cancelled_job_resumes_to_the_uninterrupted_results(tmp_path, partition):
    sweep = tmp_path / "sweep"
    command = ["train", *LONGER, *launcher(partition, "hydra.launcher.array_parallelism=1")]
    proc = subprocess.Popen(
        [*CLI, *command, f"hydra.sweep.dir={sweep}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONHASHSEED": "0"},
    )
    eval_csv = sweep / "1" / "eval.csv"
    deadline = time.monotonic() + 180
    while not (eval_csv.exists() and eval_csv.read_text().count("\n") >= 4):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "job 1 never wrote eval.csv rows"
        time.sleep(0.05)
    array = array_id(sweep)
    slurm("scancel", f"{array}_1")
    _, err = proc.communicate(timeout=180)

    assert proc.returncode == 1, err
    report = REPORT.search(err)
    assert report is not None, err
    assert report.group(1) == f"{array}_1"
    assert "CANCELLED" in report.group(2)
    log = Path(report.group(3))
    assert log == sweep / ".submitit" / f"{array}_1" / f"{array}_1_0_log.err"
    assert "interrupted by SIGTERM; partial results (no summary.json)" in log.read_text()
    wait_until_ended(array)
    assert accounting(array)[f"{array}_1"].startswith("CANCELLED")
    assert not (sweep / "1" / "summary.json").exists()
    partial = {name: assert_complete_rows(sweep / "1" / name) for name in ("eval.csv", "train.csv")}

    run_cli(*command, f"hydra.sweep.dir={sweep}", "resume=true")
    (again,) = array_ids(sweep) - {array}
    for job in JOBS:
        log = (sweep / ".submitit" / f"{again}_{job}" / f"{again}_{job}_0_log.err").read_text()
        skipped = f"{sweep / job} already completed with this config; skipped" in log
        assert skipped == (job != "1"), (job, log)
    reference = tmp_path / "uninterrupted"
    run_cli("train", *LONGER, "hydra/launcher=basic", f"hydra.sweep.dir={reference}")
    assert_same_results(sweep, reference)
    # What the cancelled job had written is the start of what the uninterrupted one wrote.
    full_eval = (reference / "1" / "eval.csv").read_text().splitlines(keepends=True)
    assert 4 <= len(partial["eval.csv"]) < len(full_eval)
    assert partial["eval.csv"] == full_eval[: len(partial["eval.csv"])]
    full_train = without_wall_clock(reference / "1" / "train.csv")
    assert [r.rsplit(",", 2)[0] for r in map(str.rstrip, partial["train.csv"])] == full_train[
        : len(partial["train.csv"])
    ]

    plots = tmp_path / "plots"
    run_cli("plot", str(sweep), "--out", str(plots))
    for name in ("steps_to_goal.png", "paths.png", "q_map.png"):
        assert (plots / name).stat().st_size > 0, name
    summary = list(csv.DictReader((plots / "summary.csv").open()))
    assert [row["seeds"] for row in summary] == ["3"]


def test_bad_config_reaching_a_job_is_reported_with_job_id_and_log(tmp_path, partition):
    """Without the preflight check (as with a sweeper that picks jobs as it goes), the config
    error surfaces in the job itself."""
    sweep = tmp_path / "sweep"
    proc = run_cli(
        "train",
        "-m",
        "+experiment=smoke",
        "seed=0,-1",
        "~hydra.callbacks.preflight",
        *launcher(partition),
        f"hydra.sweep.dir={sweep}",
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    array = array_id(sweep)
    report = REPORT.search(proc.stderr)
    assert report is not None, proc.stderr
    assert report.groups()[:2] == (f"{array}_1", "config error: seed=-1: must be an integer >= 0")
    assert Path(report.group(3)) == sweep / ".submitit" / f"{array}_1" / f"{array}_1_0_log.err"
    assert "config error: seed=-1: must be an integer >= 0" in Path(report.group(3)).read_text()
    assert (sweep / "0" / "summary.json").exists()
    assert not (sweep / "1" / "eval.csv").exists()


def test_job_that_crashes_before_its_task_is_reported(tmp_path, partition):
    """Job 1's run directory cannot be made (a file holds its name), so Hydra fails in the job
    before the task starts, and submitit hands back the job's traceback."""
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "1").write_text("not a directory\n")
    proc = run_cli("train", *SMOKE, *launcher(partition), f"hydra.sweep.dir={sweep}", check=False)
    assert proc.returncode == 1, proc.stderr
    array = array_id(sweep)
    report = REPORT.search(proc.stderr)
    assert report is not None, proc.stderr
    assert report.group(1) == f"{array}_1"
    assert report.group(2).startswith("FileExistsError: "), report.group(2)
    log = Path(report.group(3))
    assert log == sweep / ".submitit" / f"{array}_1" / f"{array}_1_0_log.err"
    assert "FileExistsError" in log.read_text()
    assert (sweep / "1").read_text() == "not a directory\n"
    wait_until_ended(array)
    assert accounting(array)[f"{array}_1"] == "FAILED"
