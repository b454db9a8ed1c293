"""Ctrl-C and SIGTERM stop `corridor-rl ladder` and `corridor-rl plot` mid-way: the shell's
exit code (130, 143), one line on stderr, and no worker process left running."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers import alive, descendants, run_cli

CLI = [sys.executable, "-m", "corridor_rl"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """Four smoke runs: enough work that ladder and plot are still busy when signalled."""
    out = tmp_path_factory.mktemp("signals") / "sweep"
    run_cli("train", "-m", "+experiment=smoke", "seed=0,1,2,3", f"hydra.sweep.dir={out}")
    return out


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:  # ended
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def interrupt(
    args: list[str], sig: signal.Signals, wait_for_workers: int, then_its_group: bool = False
) -> tuple[int, str, set]:
    """Start the command, wait until it has `wait_for_workers` loky workers that have each
    used 3 CPU seconds, past their imports (a worker's first task began after 1.25 to 1.92 CPU
    s in a review's timing; ladder's here use about 11.6 each), or for a command without
    workers until it has used 2, signal it (and then its whole process group, as `timeout -s
    INT` does), and return its code, stderr and the processes it had started. Signalled while
    a worker still imported, after a fixed second, the test failed on a loaded machine: the
    worker's own KeyboardInterrupt traceback (loky's start-up, left alone)."""
    proc = subprocess.Popen(
        [*CLI, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONHASHSEED": "0"}, start_new_session=True,
    )  # fmt: skip
    workers: set[int] = set()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        workers |= descendants(proc.pid)
        computing = [p for p in workers if "popen_loky" in cmdline(p) and cpu_seconds(p) > 3]
        if wait_for_workers and len(computing) >= wait_for_workers:
            break
        if not wait_for_workers and cpu_seconds(proc.pid) > 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, f"ended before the signal: {proc.stderr.read()}"
    workers |= descendants(proc.pid)
    proc.send_signal(sig)
    if then_its_group:
        os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err, workers


@pytest.mark.parametrize(
    ("sig", "code", "then_its_group"),
    [(signal.SIGTERM, 143, False), (signal.SIGINT, 130, False), (signal.SIGINT, 130, True)],
)
def test_ladder_stops_its_workers(sweep, sig, code, then_its_group):
    """Also when the whole process group gets the signal too (`timeout -s INT`, a second
    Ctrl-C): it killed the `pgrep` loky runs to find the workers' children, and loky printed
    some 50 lines of tracebacks after the one line."""
    returncode, err, workers = interrupt(
        ["ladder", str(sweep), "--jobs", "2", "--episodes", "30", "--fresh"], sig, 2,
        then_its_group,
    )  # fmt: skip
    assert len(workers) >= 2
    assert returncode == code, err
    lines = err.strip().splitlines()
    assert lines == [lines[-1]] and lines[-1].startswith(
        f"corridor-rl: ladder: interrupted by {sig.name}"
    ), err
    assert "Traceback" not in err
    time.sleep(0.5)
    assert not [p for p in workers if alive(p)], "workers outlived ladder"


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_plot_stops_on_a_signal(sweep, tmp_path, sig, code):
    returncode, err, workers = interrupt(["plot", str(sweep), "--out", str(tmp_path)], sig, 0)
    assert returncode == code, err
    assert err.strip().splitlines()[-1].startswith(f"corridor-rl: plot: interrupted by {sig.name}")
    assert "Traceback" not in err
    assert not [p for p in workers if alive(p)]


def test_a_signal_that_omegaconf_raised_again_is_still_named():
    """OmegaConf re-raises an error from inside its code as the same type with its key and
    node type on further lines (omegaconf._utils.format_and_raise); the signal is the first."""
    from corridor_rl.common.signals import Interrupted, interruption

    reraised = Interrupted("SIGTERM\n    full_key: index\n    object_type=dict")
    assert interruption(reraised) == "SIGTERM"
    try:
        raise RuntimeError("wrapped") from Interrupted("SIGALRM")
    except RuntimeError as ex:
        assert interruption(ex) == "SIGALRM"


@pytest.mark.parametrize(
    ("sig", "raised"), [(signal.SIGTERM, "Interrupted"), (signal.SIGINT, "KeyboardInterrupt")]
)
def test_a_signal_a_c_import_swallowed_is_still_the_signal(sig, raised):
    """numba's C code turns an exception raised during its import into
    `ImportError: numba._devicearray failed to import`, the signal's exception lost; leaving
    sigterm_raises's block, that error is the signal again (the plot test above met it)."""
    from corridor_rl.common.signals import Interrupted, interruption, sigterm_raises

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises((Interrupted, KeyboardInterrupt)) as caught:
        with sigterm_raises():
            try:
                os.kill(os.getpid(), sig)
                time.sleep(5)  # the handler raises here
            except (Interrupted, KeyboardInterrupt):
                raise ImportError("numba._devicearray failed to import") from None
    assert type(caught.value).__name__ == raised
    assert interruption(caught.value) == sig.name
    assert isinstance(caught.value.__cause__, ImportError)
    assert {s: signal.getsignal(s) for s in before} == before  # the handlers were put back


def test_a_signal_whose_exception_was_swallowed_is_raised_on_leaving_the_block():
    """importlib ignores an exception raised in its module-lock callback ("Exception ignored
    in: <function _get_module_lock.<locals>.cb>"): plot went on and exited 0 after a Ctrl-C
    that landed there. The block raises the signal it noted once it is left."""
    from corridor_rl.common.signals import sigterm_raises

    with pytest.raises(KeyboardInterrupt):
        with sigterm_raises():
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5)
            except KeyboardInterrupt:
                pass  # swallowed, as importlib's callback does
    with sigterm_raises():  # no signal: the block ends as it would
        pass


def test_a_signal_python_ignored_in_a_callback_is_raised_without_its_traceback(monkeypatch):
    """Python hands an exception raised in a weakref callback to sys.unraisablehook, which
    prints "Exception ignored in: ... Traceback ..." on stderr, and goes on (plot's SIGTERM
    test met it in importlib's lock callback); the signal is raised as the block ends, and the
    hook (here one that records, in place of the printing one) is not called."""
    import weakref

    from corridor_rl.common.signals import Interrupted, sigterm_raises

    reported = []
    monkeypatch.setattr(sys, "unraisablehook", reported.append)

    class Thing:
        pass

    def callback(ref):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises here, inside the callback

    with pytest.raises(Interrupted):
        with sigterm_raises():
            thing = Thing()
            ref = weakref.ref(thing, callback)
            del thing  # the callback runs, and Python ignores what it raised
    assert ref() is None
    assert reported == []
    assert sys.unraisablehook == reported.append  # put back


def test_two_signals_at_once_end_in_the_first_without_a_race_traceback(monkeypatch):
    """A tune worker gets the group's SIGINT and its parent's SIGTERM at once; the first
    handler ignores both (then_ignored), and Python then reports the second as "OSError:
    Signal 15 ignored due to race condition" through sys.unraisablehook, a traceback after the
    command's one line. Both are made to arrive in one unblock, as they did there."""
    from corridor_rl.common.signals import STOPS, sigterm_raises

    reported = []
    monkeypatch.setattr(sys, "unraisablehook", reported.append)
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    this_thread = threading.get_ident()  # os.kill's could land in another thread, unblocked
    try:
        with pytest.raises(KeyboardInterrupt):
            with sigterm_raises(then_ignored=True):
                signal.pthread_sigmask(signal.SIG_BLOCK, STOPS)
                signal.pthread_kill(this_thread, signal.SIGINT)
                signal.pthread_kill(this_thread, signal.SIGTERM)
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)  # SIGINT's handler raises
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    assert reported == []


def test_python_m_exits_with_the_commands_code_after_a_handled_interrupt(tmp_path):
    """A KeyboardInterrupt that ended a string exec (a namedtuple's, while importing) and was
    handled later made `python -m corridor_rl plot` die by SIGINT (-2) instead of exiting 130.
    Here a package of the test's own, run with -m, has the command handle one last (after any
    string exec of its own, which would hide it) and runs corridor_rl's __main__, which must
    exit with the command's code (0 for --version)."""
    package = tmp_path / "handled_first"
    package.mkdir()
    (package / "__main__.py").write_text(
        "import runpy, sys\n"
        "import corridor_rl.cli.main as cli\n"
        "command = cli.main\n"
        "def main_then_a_handled_interrupt():\n"
        "    code = command()\n"
        "    try:\n"
        "        exec('raise KeyboardInterrupt', {})\n"
        "    except KeyboardInterrupt:\n"
        "        pass\n"
        "    return code\n"
        "cli.main = main_then_a_handled_interrupt\n"
        "sys.argv = ['corridor-rl', '--version']\n"
        "runpy.run_module('corridor_rl', run_name='__main__')\n"
    )
    done = subprocess.run(
        [sys.executable, "-m", "handled_first"], cwd=tmp_path, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("corridor-rl ")


def test_a_time_limit_waits_until_the_kernel_call_returns():
    """tune's time limit raises on SIGALRM; raised inside numba's dispatcher it can crash the
    process, so held() keeps it, like Ctrl-C, until the call has returned."""
    from corridor_rl.common import signals
    from corridor_rl.common.signals import Interrupted, held, time_limit

    done = []
    with pytest.raises(Interrupted, match="SIGALRM"):
        with time_limit(0.5):  # long enough to be inside the block, however loaded the machine
            with held():
                deadline = time.monotonic() + 30
                while not signals._arrived and time.monotonic() < deadline:
                    time.sleep(0.01)  # the alarm fires here, and waits
                done.append("the call returned")
            done.append("never: the alarm is raised as the block ends")
    assert done == ["the call returned"]


def test_a_sigterm_before_the_runs_handler_ends_the_sweep(tmp_path, monkeypatch):
    """SIGTERM landing in a job after Hydra has started it and before train() has taken the
    signal over (while it builds the config or checks the directory) was raised as an
    Exception, which Hydra's run_job records as that job's failure and goes on to the next:
    the study's kill test waited minutes on best_scratch's next run. It ends the sweep."""
    from corridor_rl.run import app

    real = app.guard_completed_run

    def signalled_first(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # handled at the next bytecode, in here
        return real(*args, **kwargs)

    monkeypatch.setattr(app, "guard_completed_run", signalled_first)
    out = tmp_path / "sweep"
    done = run_cli("train", "-m", "+experiment=smoke", "seed=0,1,2", f"hydra.sweep.dir={out}",
                   "hydra/launcher=joblib", "hydra.launcher.n_jobs=1", check=False)  # fmt: skip
    assert done.returncode == 143, done.stderr
    assert "interrupted by SIGTERM" in done.stderr
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["0"]  # no job after it


def test_held_puts_every_handler_back_and_delivers_what_arrived():
    """held() swaps the handlers with `_signal.signal`, which answers plain ints for SIG_DFL and
    SIG_IGN: after the block each signal has its own handler again, as `signal.getsignal`
    reports it, a signal that arrived inside reaches its Python handler once, after the block,
    and an ignored one stays ignored."""
    from corridor_rl.common.signals import held

    got = []

    def handler(signum, frame):
        got.append(signum)

    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGALRM)}
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGALRM, signal.SIG_IGN)
    try:
        with held():
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGALRM)
            time.sleep(0.05)  # both handled here, by held's own handler
            assert got == []
        assert got == [signal.SIGINT]
        assert signal.getsignal(signal.SIGINT) is handler
        assert signal.getsignal(signal.SIGALRM) is signal.SIG_IGN
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
