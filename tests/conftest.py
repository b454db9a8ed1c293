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
        lock_kernel_compilation()


def lock_kernel_compilation() -> None:
    """One worker at a time compiles a given kernel, through a lock file per kernel beside
    numba's cache. Two processes that save new entries of one kernel's cache at once can give
    them the same data file (numba reads, extends and rewrites the index without a lock), so
    that one signature would load the other's code; and a worker that waits for the other's
    compilation then loads it from the cache instead of compiling it a second time. Different
    kernels still compile side by side."""
    from numba.core.dispatcher import Dispatcher

    import corridor_rl.kernels

    locks = Path(corridor_rl.kernels.__file__).parent / "__pycache__" / "compile-locks"
    locks.mkdir(parents=True, exist_ok=True)
    compile_unlocked = Dispatcher.compile
    held = threading.local()  # the kernels this thread's compilation holds (it compiles callees)

    def compile_locked(self, sig):
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
        mine = held.__dict__.setdefault("names", set())
        if name in mine:
            return compile_unlocked(self, sig)
        with open(locks / f"{name}.lock", "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            mine.add(name)
            try:
                return compile_unlocked(self, sig)
            finally:
                mine.discard(name)

    Dispatcher.compile = compile_locked


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """One completed `+experiment=smoke` run, shared by the tests that only read it."""
    out = tmp_path_factory.mktemp("smoke") / "run"
    run_cli("train", "+experiment=smoke", f"hydra.run.dir={out}")
    return out
