"""The shared fixtures, and numba's cache kept sound when pytest-xdist runs two workers. The
tests' helpers live in tests/helpers.py."""

from __future__ import annotations

import fcntl
import hashlib
import os
import signal
import tempfile
import threading
from pathlib import Path

import pytest
from helpers import run_cli

# The learners' kinds, in two halves of about equal compilation time (together about 130 CPU s
# from an empty cache): each pytest-xdist worker compiles its half first, so that the two cores
# compile different kernels side by side instead of one waiting for the other's lock.
WARM_KINDS = (
    ([], ["agent.action_input=direction"], ["agent=tabular"]),
    (
        ["agent.values=afterstate", "env.actions=continuous"],
        ["env.actions=continuous"],
        ["agent.values=afterstate"],
    ),
)


def pytest_configure(config):
    # Started in the background of a non-interactive shell (`make test &`, `(bash .ci/run &)`),
    # this process inherits SIGINT ignored, and so would every command a test starts: a bash
    # script cannot trap an inherited-ignored signal, and the Ctrl-C tests' SIGINT would go
    # unheard (the nested SLURM cluster then never came down). A terminal's Ctrl-C reaches
    # commands with SIGINT at its default: so do the tests.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker:
        lock_kernel_compilation()
        if not kernels_cached():
            warm_kernels(WARM_KINDS[int(worker.removeprefix("gw")) % len(WARM_KINDS)])


# The modules that take longest (CPU seconds, `pytest --durations`), handed to the two workers
# first: started last, one of them would keep a worker busy after the other has finished.
SLOWEST_MODULES = (
    "test_tune.py",
    "test_continuous.py",
    "test_ladder_kinds.py",
    "test_signals.py",
    "test_experiment.py",
    "test_ladder.py",
    "test_interrupt.py",
    "test_plot.py",
)


def pytest_collection_modifyitems(config, items):
    def rank(item) -> int:
        name = item.path.name
        return SLOWEST_MODULES.index(name) if name in SLOWEST_MODULES else len(SLOWEST_MODULES)

    items.sort(key=rank)  # stable: the other modules, and every module's tests, keep their order


def kernels_cached() -> bool:
    """Whether numba's cache holds episodes compiled from today's kernels.py (an index file
    newer than the source; numba itself drops an index whose source has changed)."""
    source = Path(__file__).parents[1] / "corridor_rl" / "kernels.py"
    found = source.parent.glob("__pycache__/kernels.train_episode-*.nbi")
    return any(p.stat().st_mtime >= source.stat().st_mtime for p in found)


def lock_kernel_compilation() -> None:
    """One worker at a time compiles a given signature of a kernel, through a lock file per
    kernel and signature beside numba's cache, so that a worker that waits for the other's
    compilation then loads it from the cache instead of compiling it a second time (the
    package's own lock, kernels.lock_cache_saves, keeps concurrent saves sound; this one saves
    the work). Different kernels, and different kinds' signatures of one kernel (each kind's
    train_episode), still compile side by side: a lock per kernel alone kept one worker idle
    for a third of its warm-up. No two workers can wait on each other: a compilation takes the
    locks of its callees only, down a call graph without cycles."""
    from numba.core.dispatcher import Dispatcher

    import corridor_rl.kernels

    locks = Path(corridor_rl.kernels.__file__).parent / "__pycache__" / "compile-locks"
    locks.mkdir(parents=True, exist_ok=True)
    compile_unlocked = Dispatcher.compile
    held = threading.local()  # the locks this thread's compilation holds (it compiles callees)

    def compile_locked(self, sig):
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
        key = f"{name}-{hashlib.sha1(str(sig).encode()).hexdigest()[:12]}"
        mine = held.__dict__.setdefault("keys", set())
        if key in mine:
            return compile_unlocked(self, sig)
        with open(locks / f"{key}.lock", "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            mine.add(key)
            try:
                return compile_unlocked(self, sig)
            finally:
                mine.discard(key)

    Dispatcher.compile = compile_locked


def warm_kernels(kinds) -> None:
    """A two-round run of each kind, in this process: its kernels compiled (or loaded)."""
    with tempfile.TemporaryDirectory() as root:
        for i, overrides in enumerate(kinds):
            run_cli("train", "+experiment=smoke", "schedule.phase1_rounds=1",
                    "schedule.phase2_rounds=1", "env.max_steps=30", "eval.every=1",
                    "eval.episodes=1", *overrides, f"hydra.run.dir={root}/{i}")  # fmt: skip


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """One completed `+experiment=smoke` run, shared by the tests that only read it."""
    out = tmp_path_factory.mktemp("smoke") / "run"
    run_cli("train", "+experiment=smoke", f"hydra.run.dir={out}")
    return out
