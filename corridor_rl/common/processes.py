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
import pickle
import signal
import socket
import sys
import threading
import time
import traceback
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
    threads forked), and their results, each sent back through a pipe of its own. When this
    process is interrupted, or one of them fails, the others are sent SIGTERM, which they
    raise as Interrupted (as a command's own process does), and given `grace_s` seconds in
    all to clean up, then killed; the error is raised here, a worker's own with its traceback
    as a note. A second Ctrl-C or SIGTERM meanwhile is ignored, here and in each worker; a
    worker whose parent dies is sent SIGTERM (Linux). A worker takes its signals only once its
    imports are done and its handlers in place: one that comes earlier waits until then."""
    from multiprocessing import resource_tracker

    from corridor_rl.common.signals import STOPS, held, started_blocking

    context = multiprocessing.get_context("spawn")
    pending: dict = {}  # each running worker -> the end of the pipe its outcome comes by
    found = []
    resource_tracker.ensure_running()  # its start unblocks SIGINT and SIGTERM (Python 3.11)
    try:
        # Blocked in each worker until its handlers are in place; here held until every
        # started worker is in `pending`, so that an interruption stops them all.
        with held(), started_blocking(*STOPS):
            for _ in range(count):
                receiver, sender = context.Pipe(duplex=False)
                process = context.Process(
                    target=_in_process, args=(function, argument, sender, os.getpid())
                )
                process.start()
                sender.close()  # the worker holds its own copy: its end closes with it
                pending[process] = receiver
        while pending:
            ready = multiprocessing.connection.wait(
                [*pending.values(), *(process.sentinel for process in pending)]
            )
            for process, receiver in list(pending.items()):
                if receiver not in ready and process.sentinel not in ready:
                    continue
                outcome = _outcome(process, receiver)
                del pending[process]
                if isinstance(outcome, BaseException):
                    raise outcome
                found.append(outcome)
    except BaseException:
        _stop(list(pending), grace_s)
        raise
    return found


def _outcome(process, receiver):
    """What a worker that has sent something, or ended, came to: its result or its error."""
    try:
        if receiver.poll():
            return receiver.recv()
    except EOFError:  # it ended without sending
        pass
    process.join()
    return _ended(process.exitcode)


def _ended(exitcode: int) -> BaseException:
    """A worker's end without its result: its signal when it was interrupted (the signal was
    meant for the whole command: Ctrl-C reaches the process group), else an error."""
    from corridor_rl.common.signals import EXIT_CODES, Interrupted

    signame = {code: name for name, code in EXIT_CODES.items()}.get(exitcode)
    if signame == "SIGINT":
        return KeyboardInterrupt()
    if signame is not None:
        return Interrupted(signame)
    if exitcode < 0:
        return RuntimeError(f"a worker process was killed by {signal.Signals(-exitcode).name}")
    return RuntimeError(f"a worker process ended with exit code {exitcode} and no result")


def _stop(processes: list, grace_s: float) -> None:
    """SIGTERM to each worker still running, then all waited for until one deadline, and
    killed after it; this process ignores Ctrl-C and SIGTERM meanwhile."""
    from corridor_rl.common.signals import signals_ignored

    with signals_ignored():
        for process in processes:
            if process.is_alive():
                os.kill(process.pid, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join()


def _in_process(function, argument, sender, parent: int) -> None:
    """One worker process: the first SIGINT or SIGTERM raised (KeyboardInterrupt, Interrupted)
    and any later one ignored (sigterm_raises), so that `function` cleans up undisturbed; its
    parent's death sent as SIGTERM; its result, or its error with the traceback as a note, sent
    back; interrupted, it ends quietly with the shell's code."""
    from corridor_rl.common.signals import (
        EXIT_CODES,
        STOPS,
        interruption,
        sigterm_raises,
        unblocked,
    )

    try:
        with sigterm_raises(then_ignored=True):
            unblocked(*STOPS)  # blocked since it started: one that came meanwhile, raised now
            _on_parent_death(signal.SIGTERM, parent)
            outcome = function(argument)
    except BaseException as ex:
        if (signame := interruption(ex)) is not None:
            sys.exit(EXIT_CODES.get(signame, 130))
        ex.add_note(f"in worker process {os.getpid()}:\n{traceback.format_exc()}".rstrip())
        outcome = ex
        if not _round_trips(ex):
            outcome = RuntimeError(f"{type(ex).__name__}: {ex}")
            outcome.__notes__ = ex.__notes__
    sender.send(outcome)


def _round_trips(ex: BaseException) -> bool:
    """Whether the error comes back whole through a pipe (some exceptions' __init__ cannot
    be called again with their args, and would fail in the parent instead)."""
    try:
        pickle.loads(pickle.dumps(ex))
    except Exception:
        return False
    return True


def _on_parent_death(signum: int, parent: int) -> None:
    """Ask Linux to send `signum` to this process when its parent dies (prctl's
    PR_SET_PDEATHSIG); a parent already gone gets it sent now. Elsewhere, nothing."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signum)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        os.kill(os.getpid(), signum)
