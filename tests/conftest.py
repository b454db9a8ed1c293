"""The shared fixtures. The helpers live in tests/helpers.py; they are re-exported here for
tests that still import them from conftest."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import CLI, assert_refused, run_cli, train_refusals

__all__ = ["CLI", "assert_refused", "run_cli", "train_refusals", "smoke_run"]


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """One completed `+experiment=smoke` run, shared by the tests that only read it."""
    out = tmp_path_factory.mktemp("smoke") / "run"
    run_cli("train", "+experiment=smoke", f"hydra.run.dir={out}")
    return out
