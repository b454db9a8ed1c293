"""Hold SIGINT, SIGTERM and SIGALRM while a kernel is called, and deliver them once it has
returned; and what every command does on them (SIGTERM raised as `Interrupted`, workers
stopped, the shell's exit codes); a time limit, SIGALRM raised as `Interrupted` too.

numba types a named-tuple or Generator argument by running Python code inside its C dispatcher;
a KeyboardInterrupt raised there (Ctrl-C, or SIGTERM turned into an exception by train_app) can
crash the process instead of unwinding it, and so can tune's time limit, which raises on SIGALRM
(a trial's kernel segfaulted once as its 0.05 s limit fired). A signal that arrives during the
call is noted and waits until the kernel has returned, and is then raised in plain Python code:
a time limit is kept to within one episode.
"""

from __future__ import annotations

import _signal  # signal's own C functions (see held)
import contextlib
import signal
import sys
import threading

_HELD = (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)
_arrived: list[tuple[int, object]] = []  # what arrived during the outermost held block


def _note(signum, frame):
    _arrived.append((signum, frame))


class held:
    """`with held():` the block's signals noted, not raised, and handed to their own handlers
    as it ends; a block inside another costs nothing more.

    Not by blocking them (pthread_sigmask): that holds them off this thread only, and a signal
    another thread receives (tqdm's monitor, a heartbeat, pytest-xdist's) still runs its Python
    handler on the main thread at the next bytecode, which may be inside numba's dispatcher.
    Python runs handlers on the main thread only, and only it may set them: elsewhere, nothing.

    The handlers are swapped with `_signal.signal`, the C function that `signal.signal` wraps:
    the wrapper's enum conversions made a block cost 31 µs, more than most kernel calls it
    guards (an env step holds two); the C function takes the same ints and handlers."""

    depth = 0  # of the main thread's held blocks

    def __enter__(self) -> None:
        self.main = threading.current_thread() is threading.main_thread()
        self.previous = {}
        if self.main:
            held.depth += 1
            if held.depth == 1:
                self.previous = {s: _signal.signal(s, _note) for s in _HELD}

    def __exit__(self, *exc) -> None:
        if not self.main:
            return
        held.depth -= 1
        for s, handler in self.previous.items():
            _signal.signal(s, handler)
        if not self.previous:
            return
        arrived, _arrived[:] = _arrived[:], []
        for signum, frame in arrived:
            handler = self.previous[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler != signal.SIG_IGN:  # the default action (or a handler set in C)
                signal.raise_signal(signum)


EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}  # 128 + the signal's number, as a shell reports
STOPS = (signal.SIGINT, signal.SIGTERM)  # the signals that stop a command


class Interrupted(BaseException):
    """SIGTERM, raised like SIGINT's KeyboardInterrupt so that the same cleanup runs. Not an
    Exception, as KeyboardInterrupt is not: Hydra's run_job records an Exception as the job's
    failure and starts the next job, so a SIGTERM that lands in a job before train() has taken
    the signal over would end that job only, and the sweep would go on."""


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
def sigterm_raises(then_ignored: bool = False):
    """SIGTERM raises Interrupted in the main thread for the block, as Ctrl-C raises
    KeyboardInterrupt, so that one `except` stops a command's workers for both. A signal that
    lands inside a C extension's import (numba's, at start-up) comes out as that module's
    ImportError, the exception it raised lost: the block's handlers note each signal, and an
    error that leaves the block after one is raised again as that signal's exception. A signal
    whose exception Python ignored (raised in a callback: importlib's module-lock one, a weakref
    finalizer) is raised on leaving the block, without the "Exception ignored" traceback.
    `then_ignored`: after the first signal both are ignored (SIG_IGN, which the processes
    started meanwhile inherit) until the block ends, so that a second one, or the same one
    sent to the whole process group (`timeout -s INT`), cannot stop the workers' shutdown
    half-way: loky kills its workers through a `pgrep` that the group's SIGINT killed too."""
    arrived: list[str] = []

    def on_signal(signum, frame):
        arrived.append(signal.Signals(signum).name)
        if then_ignored:
            for s in STOPS:
                signal.signal(s, signal.SIG_IGN)
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise_interrupted(signum, frame)

    def unraisable(report):
        ours = isinstance(report.exc_value, KeyboardInterrupt | Interrupted)
        if not (ours or (arrived and dropped_by_its_ignore(report.exc_value))):
            previous_hook(report)

    previous = {s: signal.signal(s, on_signal) for s in STOPS}
    previous_hook, sys.unraisablehook = sys.unraisablehook, unraisable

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
        try:
            if arrived and then_ignored:
                # A second signal that came with the first waits, since the first one's raise,
                # for Python's next check; that check reports it to the hook: made here.
                signal.pthread_kill(threading.get_ident(), 0)
        finally:
            sys.unraisablehook = previous_hook
            for s, handler in previous.items():
                signal.signal(s, handler)


def dropped_by_its_ignore(ex: BaseException) -> bool:
    """Whether `ex` is Python's note that a signal arrived as its handler became SIG_IGN: the
    group's SIGINT and the parent's SIGTERM reach a worker at once, and the first one's
    handler ignores both (`then_ignored`). What was meant; it printed a traceback."""
    return isinstance(ex, OSError) and any(
        str(ex) == f"Signal {s} ignored due to race condition" for s in STOPS
    )


@contextlib.contextmanager
def signals_ignored():
    """SIGINT and SIGTERM ignored for the block (SIG_IGN, which the processes started in it
    inherit), so that a second Ctrl-C cannot stop a shutdown half-way."""
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in STOPS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def started_blocking(*signums: int):
    """The processes started in the block begin with `signums` blocked, as this thread has
    them meanwhile: a signal mask survives fork and exec. A Ctrl-C reaches the whole process
    group, and each worker still importing when it came printed a KeyboardInterrupt traceback
    of 10-50 lines after the command's one line; blocked, it waits until the worker unblocks
    it with its handlers in place (`unblocked`), and nothing is lost (SIG_IGN would drop it).
    Here it is blocked for this thread only: another thread (a progress bar's) may take it,
    and Python then runs this process's handler on the main thread inside the block, unless
    `held()` defers it (run_in_processes does). Not for loky's workers:
    blocked for good, a worker that then blocked writing a result nobody read any more kept a
    joblib sweep from ever ending (1 in 12 tries), and Python's own resource tracker unblocks
    the signals again in any process that starts it (3.11)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, signums)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def unblocked(*signums: int) -> None:
    """`signums` delivered to this thread again, one after the other: one that arrived while
    blocked is raised now, and the rest stay blocked (two delivered at once, SIGINT and then
    SIGTERM, made the first one's handler fail on the second: "Signal 15 ignored due to race
    condition")."""
    for signum in signums:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, (signum,))


def stop_joblib_workers() -> None:
    """End joblib's worker processes (loky's reusable pool) at once, mid-task or idle: an
    interrupted command must not leave them computing. SIGINT and SIGTERM are ignored while
    they stop, by this process and by the `pgrep` loky runs to find their children: a second
    signal (a second Ctrl-C, or `timeout -s INT`, which signals the whole process group) killed
    that pgrep, and loky printed some 50 lines of tracebacks after the command's one line."""
    from joblib.externals.loky import get_reusable_executor

    with signals_ignored():
        get_reusable_executor().shutdown(wait=True, kill_workers=True)
