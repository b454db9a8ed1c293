"""`corridor-rl tune`'s storage and folders: tune.out is new, empty or this study's own (else one
line, exit 2, nothing written); a lost trial is failed and retried into the same directory by
Optuna's RetryHeartbeatStaleTrialCallback, found by Optuna's heartbeat on a database and by a
user attribute on a journal file; and a seed run counts as done by the same check `train`'s
resume makes."""

from __future__ import annotations

import json
import os
import time

import pytest
from omegaconf import OmegaConf
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from corridor_rl.cli.main import main
from corridor_rl.run.app import check_completed_run, find_conf_dir
from corridor_rl.run.resume import completed_run
from corridor_rl.run.tune.config import compose_search
from corridor_rl.run.tune.study import next_trial, open_study, requeue_lost, run_seed, trial_dir


def refused(capsys, out, *args: str) -> str:
    code = main(["tune", "tune=smoke", f"tune.out={out}", "tune.progress=false", *args])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def files(root) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_an_output_folder_with_other_files_is_refused_and_left_as_it_was(tmp_path, capsys):
    out = tmp_path / "runs"
    (out / "2026-01-01").mkdir(parents=True)
    (out / "2026-01-01" / "summary.json").write_text("{}\n")
    (out / "notes.txt").write_text("mine\n")
    before = files(out)
    line = refused(capsys, out)
    assert f"tune.out='{out}': holds other files (2026-01-01, notes.txt...)" in line
    assert files(out) == before


def test_an_output_folder_that_cannot_be_made_is_refused(tmp_path, capsys):
    line = refused(capsys, "/proc/x/t")
    assert "config error: tune.out='/proc/x/t': cannot be made (" in line, line
    a_file = tmp_path / "file"
    a_file.write_text("x\n")
    assert "exists and is not a directory" in refused(capsys, a_file)
    assert "cannot be made" in refused(capsys, a_file / "t")
    assert a_file.read_text() == "x\n"


def test_an_empty_folder_is_taken(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    search = compose_search("smoke", [f"tune.out={out}"], [], find_conf_dir())
    open_study(search)
    assert json.loads((out / "study.json").read_text())["study_name"] == "smoke"


def search_on(storage: str, out) -> object:
    overrides = [f"tune.out={out}", f"tune.storage={storage}", "tune.grace_s=1"]
    return compose_search("smoke", overrides, [], find_conf_dir())


@pytest.mark.parametrize("kind", ["database", "journal"])
def test_a_trial_whose_heartbeat_stopped_is_retried_in_its_own_directory(tmp_path, kind):
    out = tmp_path / "tune"
    storage = f"sqlite:///{tmp_path}/s.db" if kind == "database" else str(tmp_path / "s.journal")
    search = search_on(storage, out)
    study = open_study(search)
    trial, _ = next_trial(study, search)
    trial.set_user_attr("owner", {"host": "another-host", "pid": 1})  # no pid to look at
    if kind == "database":
        study._storage.record_heartbeat(trial._trial_id)  # as the Heartbeat thread does
    else:
        trial.set_user_attr("heartbeat", time.time())
    requeue_lost(study, search)  # a fresh heartbeat: still running
    assert [t.state for t in study.get_trials()] == [TrialState.RUNNING]

    time.sleep(2.5)  # past tune.grace_s=1 (Optuna's grace period rounds it up to 1 s)
    requeue_lost(study, search)
    lost, retry = study.get_trials()
    assert (lost.state, retry.state) == (TrialState.FAIL, TrialState.WAITING)
    assert retry.params == lost.params
    assert RetryHeartbeatStaleTrialCallback.retried_trial_number(retry) == 0
    assert trial_dir(search, study, retry) == out / "trials" / "0"


def test_a_lost_trial_of_a_dead_process_on_this_host_is_retried_at_once(tmp_path):
    out = tmp_path / "tune"
    search = search_on(f"sqlite:///{tmp_path}/s.db", out)
    study = open_study(search)
    trial, _ = next_trial(study, search)
    dead = os.fork()
    if dead == 0:
        os._exit(0)
    os.waitpid(dead, 0)
    trial.set_user_attr("owner", {"host": os.uname().nodename, "pid": dead})
    requeue_lost(study, search)
    assert [t.state for t in study.get_trials()] == [TrialState.FAIL, TrialState.WAITING]


def test_a_seed_run_is_done_by_the_check_train_resumes_with(tmp_path):
    """A completed run whose recorded config lacks a key added since (at its default) is the
    same run for tune's seeds and for `train`'s resume; another config is run again."""
    search = compose_search("smoke", [], [], find_conf_dir())
    plain = search.tasks["default"]
    run_dir = tmp_path / "seed0"
    first = run_seed(plain, {"agent.alpha": 0.5}, 0, run_dir, "default")
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text())
    assert summary["config"]["agent"]["alpha"] == 0.5
    assert summary["config"]["agent"].pop("ivh") is True  # as if recorded before ivh existed
    summary_path.write_text(json.dumps(summary))
    kept = summary_path.stat().st_mtime_ns

    assert run_seed(plain, {"agent.alpha": 0.5}, 0, run_dir, "default") == first
    assert summary_path.stat().st_mtime_ns == kept  # not run again
    cfg = OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    assert check_completed_run(run_dir, completed_run(run_dir), cfg, resume=True)

    run_seed(plain, {"agent.alpha": 0.6}, 0, run_dir, "default")  # another config: run again
    assert json.loads(summary_path.read_text())["config"]["agent"]["alpha"] == 0.6


def test_the_trials_bar_shows_on_a_terminal_only(tmp_path, capsys, monkeypatch):
    """In a log (stderr not a terminal) tqdm's redraws were one long line joined by \\r."""
    from corridor_rl.run.tune.study import progress_bar

    out = tmp_path / "out"
    out.mkdir()
    search = compose_search("smoke", [f"tune.out={out}"], [], find_conf_dir())
    open_study(search)
    with progress_bar(search):
        pass
    assert "tune" not in capsys.readouterr().err  # pytest's capture is no terminal
    monkeypatch.setattr("sys.stderr.isatty", lambda: True)
    with progress_bar(search):
        pass
    assert "trial" in capsys.readouterr().err
