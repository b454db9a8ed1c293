"""What processes that share one piece of work need, whatever the work: an exclusive lock on a
file, a folder held for as long as this process writes into it, this process's name (host, pid,
SLURM job) and whether a process so named is gone, a call repeated in a background thread
while a block runs (a heartbeat, a progress bar), and workers in processes of their own that
are stopped gently."""

from __future__ import annotations

import contextlib
import fcntl
import multiprocessing
import multiprocessing.connection
import os
import signal
import socket
import sys
import threading
from pathlib import Path


@contextlib.contextmanager
def locked(path: Path):
    """The block holds an exclusive lock on `path` (made if absent), as every process using it."""
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)  # released as the file closes
        yield


class FolderInUse(RuntimeError):
    """Another process holds the folder (`claim_folder`)."""


_claimed: dict[str, int] = {}  # folder (real path) -> its open descriptor, under flock


def claim_folder(folder: Path) -> None:
    """Hold `folder` (made if absent) for this process: an exclusive flock on the folder's own
    descriptor (no lock file is added to it), kept until `release_folders()` or the process
    ends, however it ends. FolderInUse when another process holds it. A file system without
    locks (some NFS) holds nothing, as before."""
    key = os.path.realpath(folder)
    if key in _claimed:
        return
    Path(folder).mkdir(parents=True, exist_ok=True)
    fd = os.open(folder, os.O_RDONLY)  # not inherited by child processes (PEP 446)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise FolderInUse(str(folder)) from None
    except OSError:
        os.close(fd)
        return
    _claimed[key] = fd


def release_folders() -> None:
    """Let go of every folder this process holds."""
    while _claimed:
        os.close(_claimed.popitem()[1])


def this_process() -> dict:
    """This process's host and pid, and its SLURM job (`JOB_TASK` in an array), if any."""
    env = os.environ
    job = env.get("SLURM_ARRAY_JOB_ID", env.get("SLURM_JOB_ID"))
    task = f"_{env['SLURM_ARRAY_TASK_ID']}" if "SLURM_ARRAY_TASK_ID" in env else ""
    slurm = {"slurm_job": f"{job}{task}"} if job else {}
    return {"host": socket.gethostname(), "pid": os.getpid(), **slurm}


def is_gone(process: dict) -> bool:
    """Whether the process `this_process()` named has ended: known only on its own host."""
    if process.get("host") != socket.gethostname():
        return False
    try:
        os.kill(int(process.get("pid", -1)), 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # another user's
        pass
    return False


@contextlib.contextmanager
def repeating(call, every: float):
    """call() in a thread now and every `every` seconds while the block runs (a call that
    fails, a busy database, say, waits for the next)."""
    stop = threading.Event()

    def loop():
        while not stop.is_set():
            with contextlib.suppress(Exception):
                call()
            stop.wait(every)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def run_in_processes(function, argument, count: int, grace_s: float = 60.0) -> list:
    """`function(argument)` in `count` processes of their own (spawn: a fresh interpreter, no
    threads forked), and their results. When this process is interrupted, or one of them
    fails, the others are sent SIGTERM, which they raise as Interrupted (as a command's own
    process does), and waited for `grace_s` seconds while they clean up, then killed; the
    error is raised here. A second Ctrl-C or SIGTERM meanwhile is ignored."""
    context = multiprocessing.get_context("spawn")
    results = context.SimpleQueue()
    processes = [
        context.Process(target=_in_process, args=(function, argument, results))
        for _ in range(count)
    ]
    for process in processes:
        process.start()
    found, running = [], list(processes)
    try:
        while running:
            multiprocessing.connection.wait([p.sentinel for p in running])
            for process in [p for p in running if not p.is_alive()]:
                running.remove(process)
                outcome = results.get() if process.exitcode == 0 else _ended(process.exitcode)
                if isinstance(outcome, BaseException):
                    raise outcome
                found.append(outcome)
    except BaseException:
        previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            for process in running:
                if process.is_alive():
                    os.kill(process.pid, signal.SIGTERM)
            for process in running:
                process.join(grace_s)
                if process.is_alive():
                    process.kill()
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
        raise
    return found


def _ended(exitcode: int) -> BaseException:
    """A worker's end without its result: its signal when it was interrupted (the signal was
    meant for the whole command: Ctrl-C reaches the process group), else an error."""
    from corridor_rl.common.signals import EXIT_CODES, Interrupted

    signame = {code: name for name, code in EXIT_CODES.items()}.get(exitcode)
    if signame == "SIGINT":
        return KeyboardInterrupt()
    if signame is not None:
        return Interrupted(signame)
    return RuntimeError(f"a worker process ended with exit code {exitcode}")


def _in_process(function, argument, results) -> None:
    """One worker process: SIGTERM raised as Interrupted, its result (or its error) sent back;
    interrupted, it ends quietly with the shell's code once `function` has cleaned up."""
    from corridor_rl.common.signals import EXIT_CODES, interruption, raise_interrupted

    signal.signal(signal.SIGTERM, raise_interrupted)
    try:
        outcome = function(argument)
    except BaseException as ex:
        if (signame := interruption(ex)) is not None:
            sys.exit(EXIT_CODES.get(signame, 130))
        outcome = ex
    results.put(outcome)
