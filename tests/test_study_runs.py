"""The study's lanes (scripts/study_runs.py): chains of commands run a few at a time, each chain
in order on one lane, and the first failure stops the commands still running."""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
from study_runs import Lanes, check  # noqa: E402


def sleeper(seconds: float, code: int = 0) -> list[str]:
    return [sys.executable, "-c", f"import time, sys; time.sleep({seconds}); sys.exit({code})"]


def test_chains_run_two_at_a_time_each_in_its_order(tmp_path):
    lanes = Lanes(2, cores=4)
    assert lanes.jobs == 2  # each lane's sweep gets half the cores
    spans, lock = [], threading.Lock()

    def step(item):
        start = time.monotonic()
        assert lanes.run(sleeper(0.3), tmp_path / f"{item}.log") == 0
        with lock:
            spans.append((item, start, time.monotonic()))

    chains = [["a1", "a2"], ["b1"], ["c1", "c2"]]
    lanes.each(chains, step, "test")
    assert sorted(s[0] for s in spans) == ["a1", "a2", "b1", "c1", "c2"]
    ends = {name: (start, end) for name, start, end in spans}
    for first, second in (("a1", "a2"), ("c1", "c2")):  # a chain's steps follow each other
        assert ends[first][1] <= ends[second][0]
    events = sorted([(s, 1) for _, s, _ in spans] + [(e, -1) for _, _, e in spans])
    running = [sum(d for _, d in events[: i + 1]) for i in range(len(events))]
    assert max(running) == 2  # never more than two lanes' commands at once


def test_a_failed_command_stops_the_other_lanes_command_and_starts_no_more(tmp_path):
    lanes = Lanes(2, cores=2)
    codes, started = {}, []

    def step(item):
        started.append(item)
        command = sleeper(1, code=3) if item == "fails" else sleeper(60)
        codes[item] = lanes.run(command, tmp_path / f"{item}.log")
        check(codes[item], f"{item} failed", tmp_path / f"{item}.log")

    with pytest.raises(SystemExit, match="fails failed"):
        lanes.each([["long", "after long"], ["fails", "after fails"]], step, "test")
    assert codes == {"fails": 3, "long": -signal.SIGTERM}
    assert sorted(started) == ["fails", "long"]  # nothing after the failure started
    assert lanes.running == set()


def test_a_lane_count_below_one_is_refused(monkeypatch, capsys):
    from test_study_report import load_study

    monkeypatch.setattr(sys, "argv", ["study.py", "--lanes", "0"])
    with pytest.raises(SystemExit) as stop:
        load_study().main()
    assert stop.value.code == 2
    assert "--lanes 0: must be at least 1" in capsys.readouterr().err


def test_a_terminated_study_stops_its_lanes_commands(tmp_path):
    """SIGTERM mid-sweep: the study exits 143 and none of its commands outlives it."""
    import os
    import subprocess

    runs = tmp_path / "runs"
    study = subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "scripts" / "study.py"),
            "--only",
            "best_scratch",
            "tabular",
            "--runs",
            str(runs),
            "--docs",
            str(tmp_path / "docs"),
        ],  # fmt: skip
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,  # its own process group: what is left of it can be found
    )
    # best_scratch's first run (minutes long) has started; tabular's lane composes its 60 jobs.
    deadline = time.monotonic() + 120
    while not (runs / "best_scratch" / "0").is_dir() and time.monotonic() < deadline:
        time.sleep(0.2)
    study.send_signal(signal.SIGTERM)
    out, _ = study.communicate(timeout=60)
    assert study.returncode == 143
    assert "interrupted by SIGTERM; completed runs are kept" in out
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):
        os.killpg(study.pid, 0)  # no process of its group is left
