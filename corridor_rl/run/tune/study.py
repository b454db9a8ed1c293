"""The study of one `corridor-rl tune` command: its storage, folder and workers, and each
trial's seeds in stages, stage k's score reported at step reduction_factor**k (a rung of
successive halving). Workers ask under a lock in tune.out, so the study ends with exactly
tune.trials; a trial whose process is gone is queued again for its directory (docs/tuning.md)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
from omegaconf import OmegaConf
from optuna.storages import JournalStorage, RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from corridor_rl.common.checks import ConfigError, first_line
from corridor_rl.common.processes import (
    is_gone,
    locked,
    repeating,
    run_in_processes,
    this_process,
)
from corridor_rl.common.schema import reached_goal_late
from corridor_rl.common.signals import held, interruption, time_limit
from corridor_rl.run.files import SUMMARY
from corridor_rl.run.job_failure import last_error_line
from corridor_rl.run.resume import comparable_config, record_completed, same_completed_run
from corridor_rl.run.tune.config import Search, queued_trials, train_config
from corridor_rl.run.tune.output import write_outputs

SIGNATURE = "corridor_rl"  # the study's user attribute: what its scores mean
MARKER, LOCK = "study.json", ".ask.lock"  # in tune.out: the study it belongs to; the ask lock
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)
SIGNATURE_NAMES = {  # what a study's scores depend on: resuming with any of it changed is refused
    "space": "another search space (tune.space)",
    "experiment": "another experiment (its overrides or tune.tasks)",
    "stages": "other stages (tune.stages)",
    "first_seed": "other seeds (tune.first_seed)",
    "late_penalty": "another late-goal penalty (tune.late_penalty)",
    "reduction_factor": "another tune.reduction_factor",
}
SAMPLERS = {
    "tpe": optuna.samplers.TPESampler,
    "random": optuna.samplers.RandomSampler,
    "cmaes": lambda seed: optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False),
}
PRUNERS = {  # of the reduction factor and the last stage's step
    "successive_halving": lambda rf, top: optuna.pruners.SuccessiveHalvingPruner(1, rf, 0),
    "hyperband": lambda rf, top: optuna.pruners.HyperbandPruner(1, top, reduction_factor=rf),
    "none": lambda rf, top: optuna.pruners.NopPruner(),
}
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
# Our heartbeat beats around ask and tell as optimize's own thread would.
warnings.filterwarnings("ignore", "Heartbeat of storage is supposed to be used with")


class SubmittedJobFailed(RuntimeError):
    """A cluster job of the search ended without its result; the message names its log."""


def run_search(search: Search, command: str) -> dict:
    """The study to its tune.trials, then its files; returns counts, the best trial, what was
    written, how many trials this command ran and its wall time."""
    start = time.monotonic()
    open_study(search)  # every refusal happens here, before a trial runs
    try:
        with progress_bar(search) if search.settings.progress else contextlib.nullcontext():
            ran = submit_workers(search) if search.settings.submit.jobs else run_workers(search)
    finally:
        # Also after an interruption: the files then show the study as far as it got.
        result = write_outputs(search, load(search), command)
    return {**result, "ran": ran, "wall_s": time.monotonic() - start}


@contextlib.contextmanager
def progress_bar(search: Search):
    """A bar over the study's finished trials (every worker's, read from the storage), on a
    terminal only, as train's and ladder's: in a log its redraws are one long line."""
    from tqdm import tqdm

    study, total = load(search), search.settings.trials
    done = lambda: min(len(study.get_trials(deepcopy=False, states=FINISHED)), total)  # noqa: E731
    terminal = sys.stderr.isatty()
    with tqdm(total=total, initial=done(), desc="tune", unit="trial", disable=not terminal) as bar:
        with repeating(lambda: bar.update(done() - bar.n), 2.0):
            yield
        bar.update(done() - bar.n)


def load(search: Search):
    """The study on its storage: an SQLAlchemy URL (anything with ://) with Optuna's heartbeat
    and retry of stale trials, else a journal file (several processes, NFS)."""
    s, where = search.settings, search.storage
    if "://" not in where:
        storage = JournalStorage(optuna.storages.journal.JournalFileBackend(where))
    else:
        storage = optuna.storages.RDBStorage(
            where,
            engine_kwargs={"connect_args": {"timeout": 120}} if where.startswith("sqlite") else {},
            heartbeat_interval=heartbeat_every(search),
            grace_period=math.ceil(s.grace_s),
            heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(),
        )
    rf, rungs = s.reduction_factor, len(s.stages)
    pruner = PRUNERS[s.pruner if rungs > 1 else "none"](rf, rf ** (rungs - 1))
    sampler, name = SAMPLERS[s.sampler](seed=s.seed), search.study_name
    return optuna.create_study(
        storage=storage, sampler=sampler, pruner=pruner, study_name=name, load_if_exists=True
    )


def heartbeat_every(search: Search) -> int:
    return max(1, min(30, int(search.settings.grace_s / 5)))  # five or more in tune.grace_s


def open_study(search: Search):
    """The study, created with its first trials queued, or loaded and checked against this
    search. Every refusal comes before anything is written (the storage aside, when new)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sub, where = search.settings.submit, search.storage
    if sub.jobs and sub.cluster == "slurm" and where.startswith("sqlite"):
        why = "SQLite does not take jobs on several nodes: give a journal file on a shared file"
        why += " system (or a database URL) with tune.submit"
        raise ConfigError("tune.storage", where, why)
    path = Path(where.partition("sqlite:///")[2] if "://" in where else where)
    ours = {key: getattr(search.settings, key, None) for key in SIGNATURE_NAMES}
    ours = json.loads(json.dumps({**ours, "experiment": search.tasks}, sort_keys=True))  # as kept
    queued = queued_trials(search)
    with taken_out(search):  # one process at a time sets a new study up
        if path != Path() and not path.parent.is_dir():
            raise ConfigError("tune.storage", where, f"no directory {path.parent}")
        try:
            study = load(search)
        except Exception as ex:  # a driver missing, a server unreachable, a file unwritable
            raise ConfigError("tune.storage", where, f"cannot open: {first_line(ex)}") from None
        theirs, exists = study.user_attrs.get(SIGNATURE), f"exists in {where}"
        if theirs is None and study.get_trials(deepcopy=False):
            why = f"{exists} but was not made by corridor-rl tune; choose another"
            raise ConfigError("tune.study_name", search.study_name, why)
        for key, what in SIGNATURE_NAMES.items():
            if theirs is not None and theirs.get(key) != ours[key]:
                why = f"{exists} with {what}; choose another tune.study_name or tune.storage to"
                raise ConfigError("tune.study_name", search.study_name, f"{why} start a new study")
        if theirs is None:
            study.set_user_attr(SIGNATURE, ours)
            for params in queued:
                study.enqueue_trial(params, user_attrs={"queued": True})
    return study


@contextlib.contextmanager
def taken_out(search: Search):
    """tune.out, absent, empty, or this study's own folder (its marker names this study), made
    and locked for the block, marked after it, and taken away again if it refuses the command."""
    out, path = search.out, search.out / MARKER
    owner = owner_of(search)
    ours = {LOCK, "study.db"} if search.settings.storage is None else {LOCK}
    others = sorted(p.name for p in out.iterdir() if p.name not in ours) if out.is_dir() else []
    if owner is None and others:
        why = f"holds other files ({', '.join(others[:3])}...), not this study's; choose a new one"
        raise ConfigError("tune.out", str(out), why)
    new = [p for p in (out, *out.parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as ex:
        why = "exists and is not a directory" if out.exists() else f"cannot be made ({ex.strerror})"
        raise ConfigError("tune.out", str(out), why) from None
    try:
        with locked(out / LOCK):
            yield
            if owner_of(search) is None:  # looked at again: another first command may be done
                path.write_text(json.dumps(marker(search), indent=2) + "\n")
    except BaseException:
        for folder in new:  # the lock and folders made here, left if the storage is in them
            (folder / LOCK).unlink(missing_ok=True)
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


def marker(search: Search) -> dict:
    """What tune.out's MARKER holds: the study it belongs to."""
    return {"storage": search.storage, "study_name": search.study_name}


def owner_of(search: Search) -> dict | str | None:
    """What tune.out's marker names (None: no marker); a ConfigError if another study."""
    path = search.out / MARKER
    try:
        owner = json.loads(path.read_text()) if path.is_file() else None
    except ValueError:
        owner = "unreadable"
    if owner is not None and owner != marker(search):
        why = f"holds the trials of another study ({path}: {owner}); choose another tune.out"
        raise ConfigError("tune.out", str(search.out), why)
    return owner


def requeue(study, number: int) -> None:
    """Queue a lost trial's settings again, for the same directory, then mark it failed: in
    that order, once, and with signals held, so that a process stopped between the two steps
    loses nothing (the next requeue finds the copy and only fails the trial). Failed first, a
    worker killed in between left a failed trial and no copy: its settings never ran."""
    with held():
        trials = study.get_trials(deepcopy=False)
        retry = RetryHeartbeatStaleTrialCallback
        if not any(number in retry.retry_history(t) for t in trials):
            retry()(study, trials[number])
        study.tell(number, state=TrialState.FAIL, skip_if_finished=True)


def requeue_lost(study, search: Search) -> None:
    """Running trials whose process is gone: on this host a dead pid; anywhere a heartbeat
    older than tune.grace_s (on a database, Optuna's fail_stale_trials finds and retries them)."""
    optuna.storages.fail_stale_trials(study)
    journal = isinstance(study._storage, JournalStorage)
    now = time.time()
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        silent = journal and now - trial.user_attrs.get("heartbeat", now) > search.settings.grace_s
        if is_gone(trial.user_attrs.get("owner") or {}) or silent:
            requeue(study, trial.number)


def next_trial(study, search: Search):
    """A new trial and the experiment keys it sets, or (None, None) once the study is full."""
    s = search.settings
    with locked(search.out / LOCK):
        requeue_lost(study, search)
        trials = study.get_trials(deepcopy=False)
        if sum(t.state in (*FINISHED, TrialState.RUNNING) for t in trials) >= s.trials:
            return None, None
        # Trial n draws with seed + n: reproducible alone, and no two workers draw alike.
        study.sampler = SAMPLERS[s.sampler](seed=s.seed + len(trials))
        with held():  # a trial running with no owner would never be found lost
            trial = study.ask({name: p.distribution for name, p in search.space.items()})
            trial.set_user_attr("owner", this_process())
            trial.set_user_attr("heartbeat", time.time())
    params = {name: p.assignments(trial.params[name]) for name, p in search.space.items()}
    return trial, {key: value for sets in params.values() for key, value in sets.items()}


def work(search: Search) -> int:
    """One worker: trials until the study has its total. Returns how many it ran."""
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study, ran = load(search), 0
    while (asked := next_trial(study, search))[0] is not None:
        run_trial(study, *asked, search)
        ran += 1
    return ran


def trial_dir(search: Search, study, trial) -> Path:
    """trials/<n>, n the first trial of a series of retries."""
    frozen = study.get_trials(deepcopy=False)[trial.number]
    first = RetryHeartbeatStaleTrialCallback.retried_trial_number(frozen)
    return search.out / "trials" / str(trial.number if first is None else first)


def run_trial(study, trial, values: dict, search: Search) -> None:
    """The trial's seeds, stage by stage, each stage reported to the pruner; it ends complete,
    pruned (by the pruner or the time limit), or queued again when interrupted."""
    s, tasks, where = search.settings, search.tasks, trial_dir(search, study, trial)
    deadline = time.monotonic() + s.timeout_s
    rows, state, score = [], TrialState.COMPLETE, None
    if isinstance(study._storage, JournalStorage):  # which has no heartbeat of Optuna's
        beat = lambda: trial.set_user_attr("heartbeat", time.time())  # noqa: E731
    else:
        beat = lambda: study._storage.record_heartbeat(trial._trial_id)  # noqa: E731
    try:
        with repeating(beat, heartbeat_every(search)):
            for stage, seeds in enumerate(s.stages):
                for seed in range(s.first_seed + len(rows) // len(tasks), s.first_seed + seeds):
                    for task, plain in tasks.items():
                        run_dir = where / (f"{task}/" if len(tasks) > 1 else "") / f"seed{seed}"
                        with time_limit(deadline - time.monotonic()):
                            rows.append(run_seed(plain, values, seed, run_dir, task))
                score = objective(rows, s.late_penalty)
                trial.set_user_attr("runs", rows)
                trial.report(score, step=s.reduction_factor**stage)
                if stage < len(s.stages) - 1 and trial.should_prune():
                    state = TrialState.PRUNED
                    break
    except BaseException as ex:
        signame = interruption(ex)
        if signame != "SIGALRM":  # an error (the trial failed), SIGINT or SIGTERM (queued again)
            if signame is None:
                study.tell(trial, state=TrialState.FAIL)
            else:
                with held(), locked(search.out / LOCK):  # no worker counts between the steps
                    requeue(study, trial.number)
            raise
        trial.set_user_attr("runs", rows)
        trial.set_user_attr("timed_out", True)
        state = TrialState.PRUNED
    trial.set_user_attr("wall_s", round(s.timeout_s - (deadline - time.monotonic()), 3))
    study.tell(trial, score if state == TrialState.COMPLETE else None, state=state)


def run_seed(plain: dict, values: dict, seed: int, run_dir: Path, task: str) -> dict:
    """One run of the trial, or this run completed in run_dir already (as `train` resumes)."""
    from corridor_rl.run.experiment import run_experiment

    cfg, config = train_config(plain, values, seed)
    summary = same_completed_run(run_dir, comparable_config(cfg))
    if summary is None:
        (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
        (run_dir / SUMMARY).unlink(missing_ok=True)
        OmegaConf.save(cfg, run_dir / ".hydra" / "config.yaml")
        summary = record_completed(run_dir, run_experiment(config, run_dir), cfg)
    evals = pd.read_csv(run_dir / "eval.csv", usecols=["round", "success"])
    return {
        "task": task,
        "seed": seed,
        "final_steps": summary["final_steps"],
        "optimal_steps": summary["optimal_steps"],
        "ratio": summary["final_steps"] / summary["optimal_steps"],
        "goal_late": reached_goal_late(evals["round"], evals["success"], config.schedule.total),
        "wall_s": round(summary["wall_s"], 3),
    }


def objective(rows: list[dict], late_penalty: float) -> float:
    """Per task the median over seeds of final steps / optimum, plus late_penalty per seed
    missing the goal after the middle of training; the mean over tasks. Lower is better."""
    scores = []
    for task in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == task]
        ratio = float(np.median([r["ratio"] for r in mine]))
        scores.append(ratio + late_penalty * sum(not r["goal_late"] for r in mine))
    return float(np.mean(scores))


def run_workers(search: Search) -> int:
    """tune.jobs workers on the study, each a process of its own (its time limit is its own
    SIGALRM), or one in this process; returns the trials they ran. Interrupted, each is sent
    SIGTERM and waited for while it queues its trial again (common/processes.run_in_processes):
    joblib's pool, used before, killed them at once (SIGKILL), mid-way through that."""
    s, done = search.settings, len(load(search).get_trials(deepcopy=False, states=FINISHED))
    workers = max(1, min(s.jobs or os.cpu_count() or 1, s.trials - done))
    return work(search) if workers == 1 else sum(run_in_processes(work, search, workers))


def submit_workers(search: Search) -> int:
    """tune.submit.jobs cluster jobs through submitit, each running tune.submit.cpus_per_task
    workers on the study; waits for them all and returns how many trials they ran."""
    import submitit

    sub = search.settings.submit
    executor = submitit.AutoExecutor(folder=search.out / ".submitit", cluster=sub.cluster)
    shared = {key: getattr(sub, key) for key in ("timeout_min", "cpus_per_task", "mem_gb")}
    # submitit drops a None and, on another cluster, the slurm_ parameters
    executor.update_parameters(
        name=f"tune-{search.study_name}", slurm_partition=sub.partition, **shared
    )
    settings = dataclasses.replace(search.settings, jobs=sub.cpus_per_task, progress=False)
    job_search = dataclasses.replace(search, settings=settings)
    jobs = executor.map_array(run_workers, [job_search] * sub.jobs)
    ran = 0
    for job in jobs:
        try:
            ran += job.result()
        except Exception as ex:  # submitit's error holds the job's traceback: its error line
            why = last_error_line(str(ex)) or first_line(ex)
            why = f"job {job.job_id} failed ({why}); log: {job.paths.stderr}"
            raise SubmittedJobFailed(why) from None
    return ran
