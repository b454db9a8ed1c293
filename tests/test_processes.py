"""common.processes: a lock two processes cannot hold at once, a process named by host and pid
known gone only once it has ended (and only on its own host), the SLURM job in its name, a
call repeated in a thread until the block ends, and workers in processes of their own."""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import threading
import time

import pytest

from corridor_rl.common.processes import (
    is_gone,
    locked,
    repeating,
    run_in_processes,
    this_process,
)
from corridor_rl.common.signals import Interrupted


def hold(path, started):
    with locked(path):
        started.set()
        time.sleep(0.2)
        (path.parent / "released").touch()  # the last thing it does holding the lock


def test_a_lock_waits_for_the_process_that_holds_it(tmp_path):
    path = tmp_path / "lock"
    started = multiprocessing.Event()
    other = multiprocessing.get_context("fork").Process(target=hold, args=(path, started))
    other.start()
    assert started.wait(60)
    with locked(path):
        assert (tmp_path / "released").exists()
    other.join()


def test_a_process_is_gone_once_it_has_ended_on_its_own_host():
    assert not is_gone(this_process())
    child = os.fork()
    if child == 0:
        os._exit(0)
    os.waitpid(child, 0)
    assert is_gone({"host": socket.gethostname(), "pid": child})
    assert not is_gone({"host": "another-host", "pid": child})  # there, its pid says nothing


def test_the_name_of_a_process_holds_its_slurm_job(monkeypatch):
    for key in ("SLURM_JOB_ID", "SLURM_ARRAY_JOB_ID", "SLURM_ARRAY_TASK_ID"):
        monkeypatch.delenv(key, raising=False)
    assert this_process() == {"host": socket.gethostname(), "pid": os.getpid()}
    monkeypatch.setenv("SLURM_JOB_ID", "41")
    assert this_process()["slurm_job"] == "41"
    monkeypatch.setenv("SLURM_ARRAY_JOB_ID", "40")
    monkeypatch.setenv("SLURM_ARRAY_TASK_ID", "1")
    assert this_process()["slurm_job"] == "40_1"  # the array's id and the task, as squeue shows


def test_repeating_calls_now_and_then_every_period_until_the_block_ends():
    calls = []

    def call():
        calls.append(time.monotonic())
        if len(calls) == 2:
            raise RuntimeError("a busy storage: the next call still comes")

    deadline = time.monotonic() + 60
    with repeating(call, 0.01):
        while len(calls) < 4 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert len(calls) >= 4  # the third came after the second raised
    ended = len(calls)
    time.sleep(0.05)
    assert len(calls) == ended  # none after the block


def worker_noting_its_pid(folder):
    """A worker: its pid noted in `folder`, then 2; or, as `folder` says, an error (from the
    first worker to start), a long wait (noting when SIGTERM stops it), a large result, an
    error that cannot be pickled, or its own death by SIGKILL."""
    (folder / str(os.getpid())).touch()
    if (folder / "fail").exists() and _first(folder):
        deadline = time.monotonic() + 60
        while len([p for p in folder.iterdir() if p.name.isdigit()]) < 2:  # the other started
            assert time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(0.2)  # and is waiting
        raise ValueError("this worker's own error")
    if (folder / "wait").exists() or (folder / "fail").exists():
        try:
            time.sleep(60)
        except Interrupted:  # SIGTERM from run_in_processes: note it, then end as interrupted
            (folder / f"{os.getpid()}.stopped").touch()
            raise
    if (folder / "large").exists():
        return b"x" * 200_000  # more than a pipe's buffer
    if (folder / "unpicklable").exists():
        raise UnpicklableError("a path", "its problem")
    if (folder / "killed").exists():
        os.kill(os.getpid(), signal.SIGKILL)
    return 2


def _first(folder) -> bool:
    try:
        (folder / "first").mkdir()
    except FileExistsError:
        return False
    return True


class UnpicklableError(Exception):
    def __init__(self, path, problem):
        super().__init__(f"{path}: {problem}")


def test_workers_return_their_results_and_raise_their_errors(tmp_path):
    assert run_in_processes(worker_noting_its_pid, tmp_path, 3) == [2, 2, 2]
    assert len([p for p in tmp_path.iterdir()]) == 3  # three processes of their own
    (tmp_path / "large").touch()  # it hung: the worker blocked in a full pipe, never read
    assert run_in_processes(worker_noting_its_pid, tmp_path, 1) == [b"x" * 200_000]
    (tmp_path / "large").unlink()
    (tmp_path / "unpicklable").touch()
    with pytest.raises(RuntimeError, match="UnpicklableError: a path: its problem"):
        run_in_processes(worker_noting_its_pid, tmp_path, 1)
    (tmp_path / "unpicklable").unlink()
    (tmp_path / "killed").touch()
    with pytest.raises(RuntimeError, match="killed by SIGKILL"):
        run_in_processes(worker_noting_its_pid, tmp_path, 1)


def test_a_failing_worker_stops_the_others(tmp_path):
    """The first worker raises; the other, waiting, is sent SIGTERM and stops; the error comes
    with the worker's traceback as a note."""
    (tmp_path / "fail").touch()
    with pytest.raises(ValueError, match="this worker's own error") as failed:
        run_in_processes(worker_noting_its_pid, tmp_path, 2)
    assert "in worker process" in failed.value.__notes__[0]
    assert "worker_noting_its_pid" in failed.value.__notes__[0]
    assert len(list(tmp_path.glob("*.stopped"))) == 1


def test_an_interrupted_caller_stops_its_workers_with_sigterm_and_waits(tmp_path):
    """SIGALRM here stands for Ctrl-C: the caller's exception, once both workers have started.
    Each worker gets SIGTERM, which it raises as Interrupted, and is waited for while it cleans
    up."""
    (tmp_path / "wait").touch()

    def interrupt(signum, frame):
        if len([p for p in tmp_path.iterdir() if p.name.isdigit()]) < 2:
            signal.setitimer(signal.ITIMER_REAL, 0.1)  # not yet: look again
            return
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 0.1)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_in_processes(worker_noting_its_pid, tmp_path, 2)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    started = [p for p in tmp_path.iterdir() if p.name.isdigit()]
    stopped = [p for p in tmp_path.iterdir() if p.name.endswith(".stopped")]
    assert len(started) == 2 and len(stopped) == 2
    assert not [p for p in started if not is_gone({"host": socket.gethostname(), "pid": p.name})]


def test_a_ctrl_c_another_thread_takes_while_workers_start_stops_them_all(tmp_path, monkeypatch):
    """A progress bar's thread has SIGINT unblocked, so the kernel may hand it the group's
    Ctrl-C while this thread starts the workers; Python then raised KeyboardInterrupt here
    right after the first worker's start, before it was among the workers to stop, and that
    worker ran on (sent no SIGTERM). Here the first start is followed by a SIGINT to a thread
    of the test's own; both workers must be stopped by their SIGTERM."""
    (tmp_path / "wait").touch()
    other_ready, other_done = threading.Event(), threading.Event()
    other = threading.Thread(target=lambda: (other_ready.set(), other_done.wait(60)))
    other.start()
    other_ready.wait()
    real_start, starts = multiprocessing.get_context("spawn").Process.start, []

    def start_then_ctrl_c(process):
        real_start(process)
        starts.append(process)
        if len(starts) == 1:
            signal.pthread_kill(other.ident, signal.SIGINT)
            time.sleep(0.05)  # the handler runs on this thread at its next bytecode

    monkeypatch.setattr(multiprocessing.get_context("spawn").Process, "start", start_then_ctrl_c)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_in_processes(worker_noting_its_pid, tmp_path, 2)
    finally:
        other_done.set()
        other.join()
    assert len(starts) == 2
    assert all(not p.is_alive() for p in starts), "a worker outlived its interrupted caller"
    assert [p.exitcode for p in starts] == [143, 143]  # each ended by its SIGTERM


SLOW_START = """
import os, pathlib, time
if "CORRIDOR_TEST_FOLDER" in os.environ:  # in the worker: a slow import
    pathlib.Path(os.environ["CORRIDOR_TEST_FOLDER"], str(os.getpid())).touch()
    time.sleep(2)


def work(folder):
    return 2
"""


def test_a_ctrl_c_while_a_worker_starts_prints_no_traceback(tmp_path, monkeypatch, capfd):
    """Ctrl-C reaches the whole process group: here SIGINT to the worker alone, while it
    imports the module of its function. It printed a KeyboardInterrupt traceback and was
    "killed by SIGINT", an error here; it now starts with SIGINT blocked, and raises it once
    its handlers are in place: an interruption, ended quietly with the shell's code."""
    (tmp_path / "slow_start.py").write_text(SLOW_START)
    monkeypatch.syspath_prepend(str(tmp_path))  # spawn passes sys.path on to the worker
    import slow_start

    monkeypatch.setenv("CORRIDOR_TEST_FOLDER", str(tmp_path))  # for the worker's import
    sent = []

    def interrupt_the_worker():
        deadline = time.monotonic() + 60
        while not (started := [p for p in tmp_path.iterdir() if p.name.isdigit()]):
            if time.monotonic() > deadline:
                return
            time.sleep(0.01)
        os.kill(int(started[0].name), signal.SIGINT)
        sent.append(started[0].name)

    thread = threading.Thread(target=interrupt_the_worker)
    thread.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_in_processes(slow_start.work, tmp_path, 1)
    finally:
        thread.join()
    assert sent, "the worker never started its import"
    assert "Traceback" not in capfd.readouterr().err
