"""A run killed mid-way (SIGINT, SIGTERM or SIGKILL) keeps every complete CSV row, has no
summary.json, and `corridor-rl plot` skips it with a warning that names it. SIGINT and SIGTERM
end it cleanly, with one line saying where the partial results are.

The default 80-round experiment runs in a subprocess until train.csv has a few rows; then the
signal is sent.
"""

from __future__ import annotations

import importlib.util
import io
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pandas as pd
import pytest
from helpers import CLI, run_cli

from corridor_rl.run.config import TrainConfig
from corridor_rl.run.experiment import EVAL_COLUMNS, PATH_COLUMNS, TRAIN_COLUMNS
from corridor_rl.run.files import complete_text

DEFAULT = TrainConfig()
EVAL_ROUNDS = sorted(
    {0, DEFAULT.schedule.total} | set(range(DEFAULT.eval.every, DEFAULT.schedule.total + 1, 5))
)
# The same 80 rounds, slower to evaluate: a second try on a machine so fast (or a first try so
# late) that the run completed before the signal.
ATTEMPTS = [(), ("eval.episodes=40",)]
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -signal.SIGKILL}


def data_rows(path: Path) -> int:
    return max(0, complete_text(path).count("\n") - 1) if path.exists() else 0


def interrupt(run_dir: Path, sig: signal.Signals, min_rows: int = 3):
    """Start the default experiment, signal it once train.csv has `min_rows` rows."""
    for extra in ATTEMPTS:
        shutil.rmtree(run_dir, ignore_errors=True)
        proc = subprocess.Popen(
            [*CLI, "train", "progress=false", f"hydra.run.dir={run_dir}", *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONHASHSEED": "0"},
            # A shell's background job (`make test &`) ignores SIGINT, and an ignored signal
            # stays ignored across exec: give the run SIGINT as a terminal would.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        deadline = time.monotonic() + 240  # a first run after a kernel change compiles first
        while proc.poll() is None and data_rows(run_dir / "train.csv") < min_rows:
            assert time.monotonic() < deadline, "the run never wrote train.csv rows"
            time.sleep(0.002)
        if proc.poll() is None:
            proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
        if not (run_dir / "summary.json").exists():
            return proc.returncode, out, err, extra
    pytest.fail("every attempt completed before it could be interrupted")


def read(path: Path, columns) -> pd.DataFrame:
    df = pd.read_csv(io.StringIO(complete_text(path)))
    assert tuple(df.columns) == columns
    assert not df.isna().any().any()
    return df


def check_partial_results(run_dir: Path, episodes: int, hard_kill: bool) -> None:
    assert not (run_dir / "summary.json").exists()
    assert not (run_dir / "summary.json.tmp").exists()
    train = read(run_dir / "train.csv", TRAIN_COLUMNS)
    evals = read(run_dir / "eval.csv", EVAL_COLUMNS)
    paths = read(run_dir / "paths.csv", PATH_COLUMNS)
    last = len(train)
    assert 3 <= last < DEFAULT.schedule.total
    assert train["round"].tolist() == list(range(1, last + 1))
    assert (train["phase"] == [DEFAULT.schedule.phase(r) for r in train["round"]]).all()
    # Every evaluation due by the last training round, the last one possibly cut short.
    rounds = sorted(set(evals["round"]))
    due = [r for r in EVAL_ROUNDS if r <= last]
    assert rounds == due or (due[-1] == last and rounds == due[:-1])
    per_round = evals.groupby("round")["episode"].apply(list)
    for r in rounds[:-1]:
        assert per_round[r] == list(range(episodes))
    assert per_round[rounds[-1]] == list(range(len(per_round[rounds[-1]])))
    # A path per evaluation episode of the recorded rounds (the last one may not be written
    # yet), each complete.
    eval_keys = list(zip(evals["round"], evals["episode"], strict=True))
    path_keys = list(dict.fromkeys(zip(paths["round"], paths["episode"], strict=True)))
    recorded = [key for key in eval_keys if key[0] in set(paths["round"])]
    assert 0 in set(paths["round"])
    assert path_keys in (recorded, recorded[:-1])
    steps = dict(zip(eval_keys, evals["steps"], strict=True))
    for key, poses in paths.groupby(["round", "episode"], sort=False):
        written = poses["step"].tolist()
        if hard_kill and key == path_keys[-1]:  # SIGKILL may cut one large write short
            assert written == list(range(len(written)))
        else:
            assert written == list(range(steps[key] + 1))


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("killed")
    return {
        sig: (root / sig.name, *interrupt(root / sig.name, sig))
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
    }


@pytest.mark.parametrize(
    "sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=lambda s: s.name
)
def test_killed_run_keeps_complete_rows_and_no_summary(killed, sig):
    run_dir, code, _, err, extra = killed[sig]
    assert code == EXIT[sig], err
    assert "Traceback" not in err
    episodes = 40 if extra else DEFAULT.eval.episodes
    check_partial_results(run_dir, episodes, hard_kill=sig == signal.SIGKILL)
    if sig != signal.SIGKILL:  # a clean end: one line saying where the partial results are
        assert err.strip().splitlines() == [
            f"corridor-rl: interrupted by {sig.name}; partial results (no summary.json) "
            f"in {run_dir}"
        ]
    for name in ("eval.csv", "train.csv"):  # nothing was lost from the last complete row on
        assert (run_dir / name).read_bytes().endswith(b"\n") or sig == signal.SIGKILL


def test_plot_skips_killed_runs_with_a_warning(killed, smoke_run, tmp_path):
    if importlib.util.find_spec("corridor_rl.cli.plot") is None:
        pytest.skip("corridor_rl.cli.plot is not there yet")
    root = tmp_path / "runs"
    shutil.copytree(smoke_run, root / "complete")
    for sig, (run_dir, *_) in killed.items():
        shutil.copytree(run_dir, root / sig.name)
    proc = run_cli("plot", str(root), "--out", str(tmp_path / "plots"))
    assert "Traceback" not in proc.stderr
    for sig in killed:
        named = [line for line in proc.stderr.splitlines() if str(root / sig.name) in line]
        assert len(named) == 1 and "skipped" in named[0], proc.stderr
    assert any((tmp_path / "plots").iterdir())


def test_rerun_after_a_kill_starts_afresh_and_agrees(killed, tmp_path):
    """An interrupted run holds no completed run: running it again writes it from scratch, and
    the rows the killed run kept are exactly the first rows of the complete run."""
    run_dir, *_, extra = killed[signal.SIGKILL]
    rerun = tmp_path / "rerun"
    shutil.copytree(run_dir, rerun)
    kept = {name: complete_text(rerun / name) for name in ("eval.csv", "paths.csv")}
    run_cli("train", "progress=false", f"hydra.run.dir={rerun}", *extra)
    assert (rerun / "summary.json").exists()
    assert data_rows(rerun / "train.csv") == DEFAULT.schedule.total
    for name, text in kept.items():
        assert (rerun / name).read_text().startswith(text)
