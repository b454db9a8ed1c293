"""A job of a submitit sweep that fails is named with its log, on this machine too: the
submitit_local launcher runs each job as a process here, through the same code paths as SLURM
(tests/test_slurm.py has the cluster's side)."""

from __future__ import annotations

import re
from pathlib import Path

from helpers import run_cli

REPORT = re.compile(r"corridor-rl: job (\d+) failed: (.*); log: (\S+); rerun the sweep with ")


def test_bad_config_reaching_a_local_submitit_job_is_reported(tmp_path):
    sweep = tmp_path / "sweep"
    proc = run_cli(
        "train",
        "-m",
        "+experiment=smoke",
        "seed=0,-1",
        "~hydra.callbacks.preflight",  # as a sweeper that picks jobs as it goes would
        "hydra/launcher=submitit_local",
        f"hydra.sweep.dir={sweep}",
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    report = REPORT.search(proc.stderr)
    assert report is not None, proc.stderr
    job, reason, log = report.groups()
    assert reason == "config error: seed=-1: must be an integer >= 0"
    assert Path(log) == sweep / ".submitit" / job / f"{job}_0_log.err"
    assert reason in Path(log).read_text()
    assert "squeue" not in proc.stderr  # no SLURM here
    assert (sweep / "0" / "summary.json").exists()
    assert not (sweep / "1" / "eval.csv").exists()
