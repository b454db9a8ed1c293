"""The shared fixtures, and numba's cache kept sound when pytest-xdist runs two workers. The
helpers live in tests/helpers.py; they are re-exported here for tests that still import them
from conftest."""

from __future__ import annotations

import fcntl
import os
import threading
from pathlib import Path

import pytest
from helpers import CLI, assert_refused, run_cli, train_refusals

__all__ = ["CLI", "assert_refused", "run_cli", "train_refusals", "smoke_run"]


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        compile_one_at_a_time()


def compile_one_at_a_time() -> None:
    """One numba compilation at a time across the workers, through a lock file beside the
    cache. Two processes that save new entries of one function's cache at once can give them
    the same data file (numba's index is read, extended and rewritten without a lock), so that
    one signature loads the other's code; and a worker that waits for the other's compilation
    then loads it from the cache instead of compiling it a second time."""
    from numba.core.dispatcher import Dispatcher

    import corridor_rl.kernels

    lock_path = Path(corridor_rl.kernels.__file__).parent / "__pycache__" / "compile.lock"
    lock_path.parent.mkdir(exist_ok=True)
    compile_unlocked = Dispatcher.compile
    held = threading.local()  # a compilation compiles the kernels it calls: the lock is held

    def compile_locked(self, sig):
        if getattr(held, "depth", 0):
            return compile_unlocked(self, sig)
        with open(lock_path, "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            held.depth = 1
            try:
                return compile_unlocked(self, sig)
            finally:
                held.depth = 0

    Dispatcher.compile = compile_locked


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """One completed `+experiment=smoke` run, shared by the tests that only read it."""
    out = tmp_path_factory.mktemp("smoke") / "run"
    run_cli("train", "+experiment=smoke", f"hydra.run.dir={out}")
    return out
