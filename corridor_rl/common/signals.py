"""Hold SIGINT, SIGTERM and SIGALRM while a kernel is called, and deliver them once it has
returned; and what every command does on them (SIGTERM raised as `Interrupted`, workers
stopped, the shell's exit codes); a time limit, SIGALRM raised as `Interrupted` too.

numba types a named-tuple or Generator argument by running Python code inside its C dispatcher;
a KeyboardInterrupt raised there (Ctrl-C, or SIGTERM turned into an exception by train_app) can
crash the process instead of unwinding it, and so can tune's time limit, which raises on SIGALRM
(a trial's kernel segfaulted once as its 0.05 s limit fired). With the signals blocked for the
call, a signal that arrives waits until the kernel has returned, and is then raised in plain
Python code: a time limit is kept to within one episode.
"""

from __future__ import annotations

import contextlib
import signal

_HELD = {signal.SIGINT, signal.SIGTERM, signal.SIGALRM}
_CAN_BLOCK = hasattr(signal, "pthread_sigmask")


@contextlib.contextmanager
def held():
    if not _CAN_BLOCK:
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}  # 128 + the signal's number, as a shell reports


class Interrupted(Exception):
    """SIGTERM, raised like SIGINT's KeyboardInterrupt so that the same cleanup runs."""


def raise_interrupted(signum, frame):
    raise Interrupted(signal.Signals(signum).name)


def interruption(ex: BaseException | None) -> str | None:
    """The signal behind `ex`, if any: KeyboardInterrupt (SIGINT) or Interrupted (SIGTERM),
    raised directly or as the cause of another error. A signal that arrives while numba calls
    back into Python (it does so to box every array a kernel returns) surfaces as a SystemError
    raised from the KeyboardInterrupt."""
    seen = set()
    while ex is not None and id(ex) not in seen:
        seen.add(id(ex))
        if isinstance(ex, KeyboardInterrupt):
            return "SIGINT"
        if isinstance(ex, Interrupted):  # OmegaConf re-raises it with lines of its own after
            return str(ex.args[0]).partition("\n")[0] if ex.args else "SIGTERM"
        ex = ex.__cause__ if ex.__cause__ is not None or ex.__suppress_context__ else ex.__context__
    return None


@contextlib.contextmanager
def time_limit(seconds: float):
    """Interrupted("SIGALRM") once `seconds` have passed (SIGALRM: on the main thread)."""
    if seconds <= 0:
        raise_interrupted(signal.SIGALRM, None)
    previous = signal.signal(signal.SIGALRM, raise_interrupted)
    try:
        signal.setitimer(signal.ITIMER_REAL, seconds)
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@contextlib.contextmanager
def sigterm_raises():
    """SIGTERM raises Interrupted in the main thread for the block, as Ctrl-C raises
    KeyboardInterrupt, so that one `except` stops a command's workers for both. A signal that
    lands inside a C extension's import (numba's, at start-up) comes out as that module's
    ImportError, the exception it raised lost: the block's handlers note each signal, and an
    error that leaves the block after one is raised again as that signal's exception. A signal
    whose exception was swallowed whole (importlib ignores one raised in its module-lock
    callback) is raised on leaving the block."""
    arrived: list[str] = []

    def on_signal(signum, frame):
        arrived.append(signal.Signals(signum).name)
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise_interrupted(signum, frame)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}

    def as_raised() -> BaseException:
        return KeyboardInterrupt() if arrived[-1] == "SIGINT" else Interrupted(arrived[-1])

    try:
        yield
    except BaseException as ex:
        if not arrived or interruption(ex) is not None:
            raise
        raise as_raised() from ex
    else:
        if arrived:
            raise as_raised()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def stop_joblib_workers() -> None:
    """End joblib's worker processes (loky's reusable pool) at once, mid-task or idle: an
    interrupted command must not leave them computing."""
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=True, kill_workers=True)
