"""Shared helpers: the `corridor-rl` command as a user runs it (in this process by default, the
same entry point and exit codes without an interpreter's start-up each time), and the checks
of a refused config."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import signal
import subprocess
import sys
import threading
import traceback
import warnings
from pathlib import Path

CLI = [sys.executable, "-m", "corridor_rl.cli.main"]


def run_cli(
    *args: str,
    cwd: Path | None = None,
    timeout: float = 300,
    check: bool = True,
    env: dict | None = None,
    new_process: bool = False,
) -> subprocess.CompletedProcess:
    """`corridor-rl ARGS`; returns the completed process (text output, exit code).

    It runs in this process, through the command's own entry point (`corridor_rl.cli.main`),
    which spares each call an interpreter's start-up and the loading of every compiled kernel.
    A new process (`python -m corridor_rl.cli.main`) when asked (`new_process=True`: the tests
    that keep the real console script end to end), when `env` is given (an environment is set
    when an interpreter starts) and off the main thread (signal handlers, sys.stdout and the
    working directory are the process's). `timeout` bounds only a new process."""
    in_process = not new_process and env is None
    if in_process and threading.current_thread() is threading.main_thread():
        proc = _run_in_process(list(args), cwd)
    else:
        full_env = {**os.environ, "PYTHONHASHSEED": "0", **(env or {})}
        proc = subprocess.run(
            [*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=full_env
        )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"corridor-rl {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
        )
    return proc


def _run_in_process(args: list[str], cwd: Path | None) -> subprocess.CompletedProcess:
    """`main(args)` with stdout and stderr captured and the exit code as a process reports it
    (SystemExit's code; 1 and the traceback on stderr for an uncaught exception), and the
    process-wide state a command changes put back after: environment, sys.argv, working
    directory, signal handlers, the root logger's handlers (Hydra points them at the run's
    log), Hydra's global state. Output that child processes (joblib's or submitit's workers)
    write to the file descriptors is not captured: such a test uses `new_process=True`."""
    from hydra.core.global_hydra import GlobalHydra

    from corridor_rl.cli.main import main
    from corridor_rl.run import app

    saved_env, saved_argv, saved_cwd = dict(os.environ), sys.argv[:], os.getcwd()
    saved_signals = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    root = logging.getLogger()
    saved_handlers, saved_level = root.handlers[:], root.level
    os.environ["PYTHONHASHSEED"] = "0"  # as a new process would see it (for its children)
    GlobalHydra.instance().clear()
    app.output_location = None  # where a run writes: a new process starts without one
    out, err = io.StringIO(), io.StringIO()
    try:
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            warnings.catch_warnings(),
        ):
            _warn_as_a_new_process_does()
            try:
                if cwd is not None:
                    os.chdir(cwd)
                code = main(args)
            except SystemExit as ex:
                code = _exit_code(ex)
            except Exception:
                traceback.print_exc()
                code = 1
    finally:
        os.chdir(saved_cwd)
        for key in set(os.environ) - set(saved_env):
            del os.environ[key]
        os.environ.update(saved_env)
        sys.argv = saved_argv
        for sig, handler in saved_signals.items():
            signal.signal(sig, handler)
        for handler in root.handlers[:]:
            if handler not in saved_handlers:
                root.removeHandler(handler)
                handler.close()
        for handler in saved_handlers:
            if handler not in root.handlers:
                root.addHandler(handler)
        root.setLevel(saved_level)
        GlobalHydra.instance().clear()
    return subprocess.CompletedProcess([*CLI, *args], code, out.getvalue(), err.getvalue())


def _warn_as_a_new_process_does() -> None:
    """Python's default warning filters, and warnings printed on (the captured) stderr, where
    pytest would otherwise collect them out of the test's sight."""
    warnings.resetwarnings()
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
        warnings.simplefilter("ignore", category)

    def show(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

    warnings.showwarning = show


def _exit_code(ex: SystemExit) -> int:
    """The exit status Python gives `sys.exit(ex.code)`: None is 0, a message is 1 (printed)."""
    if ex.code is None:
        return 0
    if isinstance(ex.code, int):
        return ex.code
    print(ex.code, file=sys.stderr)
    return 1


def train_refusals(root: Path, cases: dict[str, list[str]]) -> dict:
    """`corridor-rl train OVERRIDES +run/sweep dirs` for every case, each in its own directory
    under root: {name: (process, directory)}. In this process, one after the other (each is a
    composition and a refusal, a fraction of a second)."""

    def run(name, overrides):
        where = root / name.replace(" ", "_")
        proc = run_cli(
            "train",
            *overrides,
            f"hydra.run.dir={where / 'run'}",
            f"hydra.sweep.dir={where / 'sweep'}",
            check=False,
            timeout=120,
        )
        return proc, where

    return {name: run(name, overrides) for name, overrides in cases.items()}


def assert_refused(proc, where: Path, starts: str, parts) -> None:
    """A user mistake: exit 2, one line on stderr starting `starts` and holding every part, no
    traceback, and no run directory written at all."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert lines[0].startswith(starts), lines[0]
    for part in parts:
        assert part in lines[0], f"{part!r} not in {lines[0]!r}"
    assert not (where / "run").exists() and not (where / "sweep").exists()


@contextlib.contextmanager
def signals_reaching_the_test_fail_it():
    """SIGINT and SIGTERM, should the command under test not take them over, raise an error in
    the test instead of stopping pytest (a KeyboardInterrupt) or killing its worker (SIGTERM)."""

    def reached(signum, frame):
        raise AssertionError(f"{signal.Signals(signum).name} reached the test: nothing caught it")

    saved = {s: signal.signal(s, reached) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def signal_on_call(owner, name: str, calls: int, signum: int, monkeypatch) -> None:
    """Make `owner.name` send this process `signum` right after its `calls`-th call returns,
    as a person's Ctrl-C (or a scheduler's SIGTERM) would arrive mid-command."""
    real, count = getattr(owner, name), []

    def wrapped(*args, **kwargs):
        result = real(*args, **kwargs)
        count.append(1)
        if len(count) == calls:
            os.kill(os.getpid(), signum)
        return result

    monkeypatch.setattr(owner, name, wrapped)


def folder_in_the_way(path: Path) -> Path:
    """A folder where a command's --out file would go, holding a file of the user's."""
    path.mkdir()
    (path / "inside").write_bytes(b"keep")
    return path


def assert_left_as_it_was(folder: Path) -> None:
    """`folder_in_the_way`'s folder, alone in its parent, holding just its file, unchanged."""
    assert [p.name for p in folder.parent.iterdir()] == [folder.name]
    assert [p.name for p in folder.iterdir()] == ["inside"]
    assert (folder / "inside").read_bytes() == b"keep"


def never_called(what: str):
    """A stand-in for a command's work, failing the test if the command gets that far."""

    def called(*args, **kwargs):
        raise AssertionError(f"{what} before refusing --out")

    return called


def descendants(pid: int) -> set[int]:
    """Every process below `pid`, from /proc (each process's parent)."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rpartition(")")[2].split()[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"
