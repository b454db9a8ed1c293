"""Shared helpers: run the real console script, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

CLI = [sys.executable, "-m", "corridor_rl.cli.main"]


def run_cli(
    *args: str,
    cwd: Path | None = None,
    timeout: float = 300,
    check: bool = True,
    env: dict | None = None,
) -> subprocess.CompletedProcess:
    """`corridor-rl ARGS` in a subprocess; returns the completed process (text output)."""
    full_env = {**os.environ, "PYTHONHASHSEED": "0", **(env or {})}
    proc = subprocess.run(
        [*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=full_env
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"corridor-rl {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
        )
    return proc


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """One completed `+experiment=smoke` run, shared by the tests that only read it."""
    out = tmp_path_factory.mktemp("smoke") / "run"
    run_cli("train", "+experiment=smoke", f"hydra.run.dir={out}")
    return out
