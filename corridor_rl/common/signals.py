"""Hold SIGINT and SIGTERM while a kernel is called, and deliver them once it has returned.

numba types a named-tuple or Generator argument by running Python code inside its C dispatcher;
a KeyboardInterrupt raised there (Ctrl-C, or SIGTERM turned into an exception by train_app) can
crash the process instead of unwinding it. With the signals blocked for the call, a signal that
arrives waits until the kernel has returned, and is then raised in plain Python code.
"""

from __future__ import annotations

import contextlib
import signal

_HELD = {signal.SIGINT, signal.SIGTERM}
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
