"""common.processes: a lock two processes cannot hold at once, a process named by host and pid
known gone only once it has ended (and only on its own host), the SLURM job in its name, and a
call repeated in a thread until the block ends."""

from __future__ import annotations

import multiprocessing
import os
import socket
import time

from corridor_rl.common.processes import is_gone, locked, repeating, this_process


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
