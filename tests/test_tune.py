"""`corridor-rl tune`: a tiny search end to end, resume, two processes on one journal file,
pruning, the YAML space as Optuna's distributions, and every refusal (one line, exit 2,
nothing written or overwritten). Every search here is the smoke experiment, 1-4 trials of
1-2 seeds, so each command takes seconds."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pandas as pd
import pytest
from helpers import CLI, alive, descendants, run_cli, signal_on_call
from omegaconf import OmegaConf

from corridor_rl.cli.main import main
from corridor_rl.common.checks import ConfigError
from corridor_rl.run.app import find_conf_dir
from corridor_rl.run.tune.config import compose_search, parse_space

QUIET = ("tune.progress=false", "tune.plots=false")  # the plots: test_tiny_search_end_to_end
# A space whose two settings score apart whatever the learner does: the smoke experiment
# never reaches the goal, so its steps are the step limit.
CUTOFF_SPACE = "++tune.space={env.max_steps:{type:categorical,choices:[150,300]}}"


def tune(out: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    """`corridor-rl tune tune=smoke ...` in this process (the command's own entry point, without
    a new interpreter's start-up), as a CompletedProcess."""
    import contextlib
    import io

    argv = ["tune", "tune=smoke", f"tune.out={out}", *QUIET, *args]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(argv)
    proc = subprocess.CompletedProcess(argv, code, stdout.getvalue(), stderr.getvalue())
    if check and code != 0:
        raise AssertionError(f"corridor-rl {' '.join(argv)} exited {code}:\n{proc.stderr}")
    return proc


def study_of(out: Path, name: str = "smoke", storage: str | None = None):
    return optuna.load_study(study_name=name, storage=storage or f"sqlite:///{out}/study.db")


def snapshot(root: Path) -> dict[str, bytes]:
    if not root.exists():
        return {}
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def summaries(out: Path) -> dict[str, int]:
    return {
        str(p.relative_to(out)): p.stat().st_mtime_ns for p in out.glob("trials/*/*/summary.json")
    }


# -- the space ----------------------------------------------------------------------------------
def smoke_experiment() -> dict:
    return next(iter(compose_search("smoke", [], [], find_conf_dir()).tasks.values()))


def test_yaml_space_maps_to_optunas_distributions():
    space = {
        "agent.alpha": {"type": "float", "low": 0.4, "high": 1.0},
        "agent.kappa": {"type": "float", "low": 0.003, "high": 0.03, "log": True},
        "policy.epsilon": {"type": "float", "low": 0.0, "high": 0.12, "step": 0.01},
        "agent.min_points": {"type": "int", "low": 5, "high": 9, "step": 2},
        "agent.gamma": {"type": "categorical", "choices": [0.95, 0.99]},
        "schedule": {
            "type": "categorical",
            "choices": [
                {"phase1_rounds": 2, "phase2_rounds": 6},
                {"phase1_rounds": 4, "phase2_rounds": 4},
            ],
        },
    }
    params = parse_space(space, smoke_experiment())
    d = {name: p.distribution for name, p in params.items()}
    assert d["agent.alpha"] == optuna.distributions.FloatDistribution(0.4, 1.0)
    assert d["agent.kappa"] == optuna.distributions.FloatDistribution(0.003, 0.03, log=True)
    assert d["policy.epsilon"] == optuna.distributions.FloatDistribution(0.0, 0.12, step=0.01)
    assert d["agent.min_points"] == optuna.distributions.IntDistribution(5, 9, step=2)
    assert d["agent.gamma"] == optuna.distributions.CategoricalDistribution([0.95, 0.99])
    labels = ["phase1_rounds=2 phase2_rounds=6", "phase1_rounds=4 phase2_rounds=4"]
    assert d["schedule"] == optuna.distributions.CategoricalDistribution(labels)
    assert params["schedule"].assignments(labels[1]) == {
        "schedule.phase1_rounds": 4,
        "schedule.phase2_rounds": 4,
    }
    assert params["agent.alpha"].assignments(0.5) == {"agent.alpha": 0.5}


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"agent.alpha": {"type": "uniform"}}, "tune.space.agent.alpha.type='uniform'"),
        ({"agent.alpha": {"type": "float", "low": 1.0, "high": 0.5}}, "must be > low"),
        ({"agent.alpha": {"type": "float", "low": 0.1, "high": 2.0}}, "must be in (0, 1]"),
        ({"agent.kappa": {"type": "float", "low": 0.0, "high": 0.1, "log": True}}, "log: true"),
        ({"agent.alpha": {"type": "float", "low": 0.1, "high": 1.0, "lo": 0}}, "unknown"),
        ({"agent.min_points": {"type": "int", "low": 5.5, "high": 8}}, "an integer"),
        ({"agent.gamma": {"type": "categorical", "choices": []}}, "non-empty"),
        ({"agent.nope": {"type": "float", "low": 0.1, "high": 1.0}}, "no key agent.nope"),
        ({"agent.alpha": 0.5}, "must be a mapping"),
    ],
)
def test_a_malformed_space_is_one_config_error(spec, message):
    with pytest.raises(ConfigError) as err:
        parse_space(spec, smoke_experiment())
    assert message in str(err.value)
    assert "\n" not in str(err.value)


# -- searches -----------------------------------------------------------------------------------
def test_tiny_search_end_to_end(tmp_path):
    out = tmp_path / "tune"
    proc = tune(out, "tune.plots=true")
    trials = pd.read_csv(out / "trials.csv")
    assert len(trials) == 3
    assert set(trials["state"]) <= {"COMPLETE", "PRUNED"}
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs.columns) >= {"trial", "seed", "final_steps", "ratio", "goal_late"}
    for _, run in runs.iterrows():
        assert (
            out / "trials" / str(run["trial"]) / f"seed{run['seed']}" / "summary.json"
        ).is_file()
    # the score is the median ratio plus 0.1 per seed missing the goal late, as in the study
    for number, group in runs.groupby("trial"):
        row = trials[trials["number"] == number].iloc[0]
        if row["state"] == "COMPLETE":
            want = group["ratio"].median() + 0.1 * (~group["goal_late"]).sum()
            assert row["score"] == pytest.approx(want)
    best = trials[trials["state"] == "COMPLETE"].sort_values("score").iloc[0]
    preset = OmegaConf.load(out / "best.yaml")
    assert preset.agent.alpha == pytest.approx(best["agent.alpha"])
    assert preset.agent.min_points == best["agent.min_points"]
    assert list(preset.defaults) == ["smoke", "_self_"]  # the tuned experiment, +experiment=smoke
    assert "@package _global_" in (out / "best.yaml").read_text().splitlines()[0]
    for name in ("optimization_history", "intermediate_values", "param_importances", "slice"):
        assert (out / f"{name}.png").stat().st_size > 1000
    assert f"best: trial {int(best['number'])}" in proc.stdout
    # each seed is a run `corridor-rl plot` reads
    run_cli("plot", str(out / "trials" / "0"), "--out", str(tmp_path / "plots"))
    # rerun without plots (QUIET): the earlier plots, which would go stale, are gone
    tune(out)
    assert not list(out.glob("*.png")) and (out / "trials.csv").is_file()


def test_best_yaml_of_a_search_with_group_choices_is_a_preset_train_takes(tmp_path):
    """`tune ... env=pillar teacher=scripted`: best.yaml's defaults hold `override /env: pillar`
    as the mapping Hydra reads (it was written as a quoted string, which Hydra took for the
    name of a config: "Could not load 'experiment/override /env: pillar'"), after the preset
    whichever was typed first."""
    from optuna.distributions import FloatDistribution
    from optuna.trial import create_trial

    from corridor_rl.run.tune.output import best_preset

    # a group choice typed before the preset: Hydra wants the `override`s after it
    ordered = ["tune.overrides=['env=pillar','+experiment=smoke']"]
    search = compose_search("smoke", ordered, ["teacher=scripted"], find_conf_dir())
    name = next(iter(search.space))
    trial = create_trial(params={name: 0.5}, distributions={name: FloatDistribution(0, 1)},
                         value=1.5)  # fmt: skip
    text = best_preset(search, trial, "corridor-rl tune ...", {"COMPLETE": 1, "PRUNED": 0})
    presets = tmp_path / "conf" / "experiment"
    presets.mkdir(parents=True)
    (presets / "mine.yaml").write_text(text)
    searchpath = f"hydra.searchpath=[file://{tmp_path / 'conf'}]"
    proc = run_cli("train", "+experiment=mine", searchpath, "--cfg", "job")
    cfg = OmegaConf.create(proc.stdout)
    assert cfg.env.obstacles == [[150.0, 400.0, 50.0]] and cfg.teacher.name == "scripted"
    assert OmegaConf.select(cfg, name) == 0.5


def test_rerun_finishes_the_study_without_rerunning_a_trial(tmp_path):
    out = tmp_path / "tune"
    tune(out, "tune.trials=2")
    before = summaries(out)
    assert before
    proc = tune(out, "tune.trials=3")
    assert "this command ran 1 trials" in proc.stdout
    after = summaries(out)
    assert {k: after[k] for k in before} == before  # no finished seed ran again
    assert (
        len(
            study_of(out).get_trials(
                states=(optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
            )
        )
        == 3
    )
    proc = tune(out, "tune.trials=3")  # finished: nothing to do
    assert "this command ran 0 trials" in proc.stdout
    assert summaries(out) == after
    assert not list(out.glob("*.png"))  # tune.plots=false


def test_killed_search_resumes_where_it_stopped(tmp_path):
    """SIGKILL in the middle of a trial's second seed: the rerun queues that trial again in
    the same directory, keeps its finished first seed, and finishes the study."""
    out = tmp_path / "tune"
    slow = ("tune.trials=1", "tune.stages=[2]", "schedule.phase2_rounds=60", "tune.jobs=1")
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    args = [*CLI, "tune", "tune=smoke", f"tune.out={out}", *QUIET, *slow]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = out / "trials" / "0" / "seed0" / "summary.json"
    second = out / "trials" / "0" / "seed1" / "eval.csv"
    deadline = time.monotonic() + 240
    while not second.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.is_file() and not (second.parent / "summary.json").exists(), "killed too late"
    kept = first.stat().st_mtime_ns
    tune(out, *slow)
    assert first.stat().st_mtime_ns == kept  # the finished seed did not run again
    assert (second.parent / "summary.json").is_file()
    trials = pd.read_csv(out / "trials.csv")
    assert list(trials["state"]) == ["FAIL", "COMPLETE"]  # the lost one, then its retry
    assert trials["retry_of"].iloc[1] == 0
    assert sorted(p.name for p in (out / "trials").iterdir()) == ["0"]


@pytest.mark.parametrize("how", ["ctrl-c to the group", "sigterm to it", "sigkill to it"])
def test_an_interrupted_search_of_two_workers_queues_both_trials_again(tmp_path, how):
    """Ctrl-C at a terminal (SIGINT to the process group), SIGTERM to the command alone
    (passed on to its workers), or SIGKILL to it (Linux sends each worker SIGTERM as its
    parent dies): each worker queues its running trial again before it ends, and none is
    left running. joblib's pool killed them with SIGKILL mid-way: a trial was left failed
    with no copy, its settings never run."""
    out = tmp_path / "tune"
    slow = ("tune.trials=2", "tune.stages=[2]", "schedule.phase2_rounds=60", "tune.jobs=2")
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    args = [*CLI, "tune", "tune=smoke", f"tune.out={out}", *QUIET, *slow]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    started = [out / "trials" / str(n) / "seed0" / "eval.csv" for n in (0, 1)]
    deadline, workers = time.monotonic() + 240, set()
    while not all(p.exists() for p in started) and proc.poll() is None:
        assert time.monotonic() < deadline, "the workers did not start"
        workers |= descendants(proc.pid)
        time.sleep(0.05)
    workers |= descendants(proc.pid)
    if how == "ctrl-c to the group":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM if how == "sigterm to it" else signal.SIGKILL)
    _, err = proc.communicate(timeout=180)
    code = {"ctrl-c to the group": 130, "sigterm to it": 143, "sigkill to it": -9}[how]
    assert proc.returncode == code, err
    if how != "sigkill to it":
        assert "rerun the same command" in err.strip().splitlines()[-1]
    deadline = time.monotonic() + 60  # killed, the command did not wait for its workers
    while [p for p in workers if alive(p)] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(workers) >= 2 and not [p for p in workers if alive(p)], "workers outlived tune"
    trials = study_of(out).get_trials()
    lost = [t.number for t in trials if t.state.name == "FAIL"]
    copies = [optuna.storages.RetryHeartbeatStaleTrialCallback.retried_trial_number(t)
              for t in trials if t.state.name == "WAITING"]  # fmt: skip
    assert sorted(lost) == sorted(copies) and len(lost) >= 1, [t.state for t in trials]
    assert all(t.state.name in ("FAIL", "WAITING", "COMPLETE") for t in trials)


def test_requeue_queues_a_trial_once(tmp_path):
    """A process stopped between requeue's two steps left the trial running with its copy
    queued: the next requeue only fails it."""
    from corridor_rl.run.tune.study import requeue

    study = optuna.create_study(storage=f"sqlite:///{tmp_path}/s.db")
    trial = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    optuna.storages.RetryHeartbeatStaleTrialCallback()(study, study.get_trials()[0])
    requeue(study, trial.number)
    requeue(study, trial.number)  # again: nothing more
    assert [t.state.name for t in study.get_trials()] == ["FAIL", "WAITING"]
    fresh = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    assert fresh.number == 1  # the copy is asked first
    requeue(study, fresh.number)
    assert [t.state.name for t in study.get_trials()] == ["FAIL", "FAIL", "WAITING"]
    copy = study.get_trials()[2]
    assert optuna.storages.RetryHeartbeatStaleTrialCallback.retried_trial_number(copy) == 0


def test_sigterm_queues_the_running_trial_again(tmp_path):
    out = tmp_path / "tune"
    slow = ("tune.trials=1", "tune.stages=[2]", "schedule.phase2_rounds=60", "tune.jobs=1")
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    args = [*CLI, "tune", "tune=smoke", f"tune.out={out}", *QUIET, *slow]
    proc = subprocess.Popen(
        args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    started = out / "trials" / "0" / "seed0" / "eval.csv"
    deadline = time.monotonic() + 240
    while not started.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "rerun the same command" in err.strip().splitlines()[-1]
    states = [t.state.name for t in study_of(out).get_trials()]
    assert states == ["FAIL", "WAITING"]


def test_a_ctrl_c_while_the_search_composes_says_nothing_was_written(tmp_path, monkeypatch):
    """Interrupted before the study exists, tune said the study "keeps every finished trial"
    and to rerun the command to finish it: there was no study."""
    import corridor_rl.run.tune.config as tune_config

    signal_on_call(tune_config, "build", 1, signal.SIGINT, monkeypatch)  # the first task's
    out = tmp_path / "tune"
    proc = run_cli("tune", "tune=smoke", f"tune.out={out}", *QUIET, check=False)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "corridor-rl: interrupted by SIGINT before the search started; nothing was written"
    ]
    assert not out.exists()


def test_two_processes_on_one_journal_file_finish_one_study(tmp_path):
    out = tmp_path / "tune"
    journal = tmp_path / "study.log"
    args = [*CLI, "tune", "tune=smoke", f"tune.out={out}", f"tune.storage={journal}", *QUIET]
    args += ["tune.trials=4", "tune.jobs=1"]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    procs = [
        subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    for p, (_, stderr) in zip(procs, outputs, strict=True):
        assert p.returncode == 0, stderr
    ran = [int(s.split("this command ran ")[1].split()[0]) for s, _ in outputs]
    assert sum(ran) == 4
    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(journal))
    )
    trials = optuna.load_study(study_name="smoke", storage=storage).get_trials()
    assert [t.number for t in trials] == [0, 1, 2, 3]
    assert all(t.state.name in ("COMPLETE", "PRUNED") for t in trials)
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 4  # no two alike
    assert sorted(int(p.name) for p in (out / "trials").iterdir()) == [0, 1, 2, 3]


def test_submitted_jobs_share_the_study(tmp_path):
    """tune.submit through submitit's local cluster: the same jobs a SLURM array would run."""
    out = tmp_path / "tune"
    journal = tmp_path / "study.journal"
    args = ("tune.trials=2", "tune.submit.jobs=2", "tune.submit.cluster=local")
    proc = tune(out, *args, f"tune.storage={journal}")
    assert "this command ran 2 trials" in proc.stdout
    assert len(list((out / ".submitit").glob("*_log.out"))) == 2
    assert sorted(p.name for p in (out / "trials").iterdir()) == ["0", "1"]
    # on SLURM the default SQLite file is refused before anything is written
    other = tmp_path / "other"
    proc = tune(other, "tune.submit.jobs=2", check=False)
    assert proc.returncode == 2 and "SQLite does not take jobs" in proc.stderr
    assert not other.exists()


def test_pruner_stops_a_weak_trial_after_its_first_stage(tmp_path):
    out = tmp_path / "tune"
    enqueue = "tune.enqueue=[{env.max_steps:150},{env.max_steps:300}]"
    tune(out, CUTOFF_SPACE, enqueue, "tune.trials=2")
    trials = pd.read_csv(out / "trials.csv")
    assert list(trials["state"]) == ["COMPLETE", "PRUNED"]
    assert list(trials["seeds"]) == [2, 1]
    assert trials["stopped_by"].iloc[1] == "pruner"
    assert not (out / "trials" / "1" / "seed1").exists()


def test_a_trial_over_its_time_limit_is_pruned_and_recorded(tmp_path):
    out = tmp_path / "tune"
    proc = tune(
        out, "tune.trials=1", "tune.timeout_s=0.05", "schedule.phase2_rounds=60", check=False
    )
    assert proc.returncode == 1 and "no trial has completed yet" in proc.stderr
    trials = pd.read_csv(out / "trials.csv")
    assert list(trials["state"]) == ["PRUNED"]
    assert trials["stopped_by"].iloc[0] == "time limit"
    assert not (out / "best.yaml").exists()


# -- refusals -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("tune.trails=3",), "tune.trails=3: unknown key"),
        (("+tune.nope=1",), "tune.nope=1: unknown key"),  # + and ++ add keys Hydra allows
        (("++tune.submit.nope=2",), "tune.submit.nope=2: unknown key"),
        (("agent.nope=1",), "agent.nope=1: unknown key"),
        (("tune.stages=[3,2]",), "tune.stages"),
        (("++tune.space={agent.gamma:{type:float,low:0.1}}",), "tune.space.agent.gamma.high"),
        (("++tune.space={agent.nope:{type:float,low:0,high:1}}",), "no key agent.nope"),
        (("tune.storage=postgresql://nobody@127.0.0.1:1/none",), "tune.storage="),
        (("tune.storage=sqlite:////nonexistent/dir/study.db",), "no directory /nonexistent"),
        (("tune.storage=/nonexistent/dir/study.log",), "no directory /nonexistent"),
        (("seed=3",), "set by the search"),
        (("++tune.space={seed:{type:int,low:0,high:3}}",), "tune.space.seed: set by the search"),
        (("tune.space.agent.alpha.low=2",), "++tune.space={agent.alpha:{low:2}} changes it"),
    ],
)
def test_refusals_are_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "tune"
    code = main(["tune", "tune=smoke", f"tune.out={out}", *QUIET, *args])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert not out.exists()


def test_no_search_named_or_an_unknown_one_is_refused(capsys):
    assert main(["tune", "agent.alpha=0.5"]) == 2
    assert "tune=NAME; available: " in capsys.readouterr().err
    assert main(["tune", "tune=nope"]) == 2
    err = capsys.readouterr().err
    assert "no such config in tune/" in err and len(err.strip().splitlines()) == 1


def test_a_study_name_with_another_space_is_refused_and_nothing_overwritten(tmp_path):
    out = tmp_path / "tune"
    tune(out, "tune.trials=1")
    before = snapshot(out)
    proc = tune(out, "tune.trials=2", CUTOFF_SPACE, check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "exists in" in lines[0] and "another search space" in lines[0]
    assert snapshot(out) == before
    # another experiment is refused too, and another tune.out for the same study is fine
    proc = tune(out, "tune.trials=2", "eval.episodes=3", check=False)
    assert proc.returncode == 2 and "another experiment" in proc.stderr
    other = tmp_path / "other"
    proc = tune(other, "tune.trials=2", f"tune.storage=sqlite:///{out}/study.db", check=False)
    assert proc.returncode == 0, proc.stderr


def test_an_output_folder_of_another_study_is_refused(tmp_path):
    out = tmp_path / "tune"
    tune(out, "tune.trials=1")
    before = snapshot(out)
    proc = tune(out, "tune.study_name=another", check=False)
    assert proc.returncode == 2 and "holds the trials of another study" in proc.stderr
    assert snapshot(out) == before


def test_every_shipped_search_composes():
    for path in sorted((find_conf_dir() / "tune").glob("*.yaml")):
        search = compose_search(path.stem, [], [], find_conf_dir())
        assert search.space, path
    default = compose_search("default", [], ["env=pillar"], find_conf_dir())
    assert default.tasks["default"]["env"]["obstacles"], "env=pillar reaches the experiment"


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))


@pytest.mark.parametrize("name", ["tpe", "random", "cmaes"])
def test_every_documented_sampler_draws_from_the_space(name):
    """docs/tuning.md's samplers (cmaes needs its own package, a dependency): each draws
    three trials inside the smoke search's ranges."""
    from corridor_rl.run.tune.study import SAMPLERS

    distributions = {
        "agent.alpha": optuna.distributions.FloatDistribution(0.1, 1.0),
        "agent.kappa": optuna.distributions.FloatDistribution(0.001, 0.1, log=True),
    }
    study = optuna.create_study(sampler=SAMPLERS[name](seed=0))
    for _ in range(3):
        trial = study.ask(distributions)
        assert 0.1 <= trial.params["agent.alpha"] <= 1.0
        assert 0.001 <= trial.params["agent.kappa"] <= 0.1
        study.tell(trial, trial.params["agent.alpha"])
