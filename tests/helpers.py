"""Shared helpers: run the real console script, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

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


def train_refusals(root: Path, cases: dict[str, list[str]], workers: int = 2) -> dict:
    """`corridor-rl train OVERRIDES +run/sweep dirs` for every case, `workers` at a time, each
    in its own directory under root: {name: (process, directory)}."""
    from concurrent.futures import ThreadPoolExecutor

    def run(item):
        name, overrides = item
        where = root / name.replace(" ", "_")
        proc = run_cli(
            "train",
            *overrides,
            f"hydra.run.dir={where / 'run'}",
            f"hydra.sweep.dir={where / 'sweep'}",
            check=False,
            timeout=120,
        )
        return name, (proc, where)

    with ThreadPoolExecutor(max_workers=workers) as pool:
        return dict(pool.map(run, cases.items()))


def assert_refused(proc, where: Path, starts: str, parts) -> None:
    """A user mistake: exit 2, one line on stderr starting `starts` and holding every part, no
    traceback, and no run directory written at all."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert lines[0].startswith(starts), lines[0]
    for part in parts:
        assert part in lines[0], f"{part!r} not in {lines[0]!r}"
    assert not (where / "run").exists() and not (where / "sweep").exists()
