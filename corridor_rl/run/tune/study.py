"""The study: storage, the trials' loop in every worker, and one trial's seeds in stages.

A trial draws its settings, then runs seeds first_seed.. in stages (tune.stages, e.g. 4, 10 and
20 seeds in all), each seed a full `run_experiment` in tune.out/trials/<n>/seed<k>/, skipped
when that run already completed there (run/resume.py, as `train`'s resume). After each stage it
reports its score so far to the pruner at step reduction_factor**stage, which makes every stage
one rung of successive halving (the best 1/reduction_factor of a rung go on).

Workers (tune.jobs processes here, cluster jobs, or other commands on the same storage) share one
study. Under a lock file in tune.out each worker counts the study's trials and asks for a new one
only while complete + pruned + running < tune.trials, so the study ends with exactly tune.trials.
A trial whose process is gone is failed and queued again with the same settings and directory
(Optuna's RetryHeartbeatStaleTrialCallback): at once for a dead pid on this host, else after
tune.grace_s without a heartbeat (Optuna's own on a database; a user attribute on a journal file,
which has none), so an interrupted study resumes where it stopped.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import math
import os
import signal
import socket
import threading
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
from corridor_rl.common.schema import reached_goal_late
from corridor_rl.run.files import SUMMARY
from corridor_rl.run.resume import record_completed, same_completed_run
from corridor_rl.run.tune.config import Search, baseline_params, check_enqueued, train_config

SIGNATURE = "corridor_rl"  # the study's user attribute: what its scores mean
MARKER = "study.json"  # in tune.out: which study its trial directories belong to
LOCK = ".ask.lock"
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)
# What a study's numbers depend on (resuming with any of it changed is refused), and its name.
SIGNATURE_NAMES = {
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
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
# Our Heartbeat beats around ask and tell as optimize's own thread would.
warnings.filterwarnings("ignore", "Heartbeat of storage is supposed to be used with")


class TrialTimeout(Exception):
    """A trial ran past tune.timeout_s."""


# -- storage, study and tune.out -----------------------------------------------------------------
def open_storage(search: Search):
    """An SQLAlchemy URL (anything with ://), with Optuna's heartbeat and retry of stale trials,
    else a journal file (several processes, NFS)."""
    where = search.storage
    path = Path(where.partition("sqlite:///")[2] if "://" in where else where)
    if path != Path() and not path.parent.is_dir():
        raise ConfigError("tune.storage", where, f"no directory {path.parent}")
    try:
        if "://" not in where:
            return JournalStorage(optuna.storages.journal.JournalFileBackend(where))
        return optuna.storages.RDBStorage(
            where,
            engine_kwargs={"connect_args": {"timeout": 120}} if where.startswith("sqlite") else {},
            heartbeat_interval=heartbeat_every(search),
            grace_period=math.ceil(search.settings.grace_s),
            heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(),
        )
    except Exception as ex:  # a driver missing, a server unreachable, a file unwritable
        raise ConfigError("tune.storage", where, f"cannot open: {first_line(ex)}") from None


def heartbeat_every(search: Search) -> int:
    """Seconds between a running trial's heartbeats: five or more in tune.grace_s."""
    return max(1, min(30, int(search.settings.grace_s / 5)))


def signature(search: Search) -> dict:
    s = search.settings
    ours = {"space": s.space, "experiment": search.tasks, "stages": list(s.stages)}
    ours.update(first_seed=s.first_seed, late_penalty=s.late_penalty)
    ours.update(reduction_factor=s.reduction_factor)
    return json.loads(json.dumps(ours, sort_keys=True))


def make_pruner(search: Search):
    s = search.settings
    if s.pruner == "none" or len(s.stages) == 1:
        return optuna.pruners.NopPruner()
    if s.pruner == "hyperband":
        top = s.reduction_factor ** (len(s.stages) - 1)
        return optuna.pruners.HyperbandPruner(1, top, reduction_factor=s.reduction_factor)
    return optuna.pruners.SuccessiveHalvingPruner(1, s.reduction_factor, 0)


def load(search: Search, storage=None):
    storage = storage if storage is not None else open_storage(search)
    sampler = SAMPLERS[search.settings.sampler](seed=search.settings.seed)
    return optuna.load_study(
        study_name=search.study_name, storage=storage, sampler=sampler, pruner=make_pruner(search)
    )


def check_out_dir(search: Search) -> None:
    """tune.out is absent, empty, or this study's own folder (its marker names this study)."""
    out, marker = search.out, search.out / MARKER
    if out.exists() and not out.is_dir():
        raise ConfigError("tune.out", str(out), "exists and is not a directory")
    try:
        owner = json.loads(marker.read_text()) if marker.is_file() else None
    except ValueError:
        owner = "unreadable"
    if owner == {"storage": search.storage, "study_name": search.study_name}:
        return
    if owner is not None:
        why = f"holds the trials of another study ({marker}: {owner}); choose another tune.out"
        raise ConfigError("tune.out", str(out), why)
    ours = {LOCK, "study.db"} if search.settings.storage is None else {LOCK}
    others = sorted(p.name for p in out.iterdir() if p.name not in ours) if out.is_dir() else []
    if others:
        why = f"holds other files ({', '.join(others[:3])}...), not this study's; choose a new one"
        raise ConfigError("tune.out", str(out), why)


@contextlib.contextmanager
def out_made(out: Path):
    """tune.out made (refused in one line when it cannot be), and taken away again if the
    command is refused before its study is open."""
    new = [p for p in (out, *out.parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as ex:
        raise ConfigError("tune.out", str(out), f"cannot be made ({ex.strerror})") from None
    try:
        yield
    except BaseException:
        if new:
            (out / LOCK).unlink(missing_ok=True)
            for path in new:
                with contextlib.suppress(OSError):
                    path.rmdir()
        raise


def open_study(search: Search):
    """The study, created with its first trials queued, or loaded and checked against this
    search. Every refusal comes before anything is written (the storage aside, when new)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sub = search.settings.submit
    if sub.jobs and sub.cluster == "slurm" and search.storage.startswith("sqlite"):
        raise ConfigError(
            "tune.storage",
            search.storage,
            "SQLite does not take jobs on several nodes: give a journal file on a shared file "
            "system (or a database URL) with tune.submit",
        )
    queued = check_enqueued(search)
    if search.settings.baseline:
        queued.insert(0, baseline_params(search))
    check_out_dir(search)
    with out_made(search.out), ask_lock(search.out):  # one process sets a new study up
        storage = open_storage(search)
        try:
            study = optuna.create_study(
                study_name=search.study_name, storage=storage, load_if_exists=True
            )
        except Exception as ex:
            why = f"cannot open: {first_line(ex)}"
            raise ConfigError("tune.storage", search.storage, why) from None
        if SIGNATURE in study.user_attrs or study.get_trials(deepcopy=False):
            check_signature(search, study.user_attrs.get(SIGNATURE))
        else:
            study.set_user_attr(SIGNATURE, signature(search))
            for params in queued:
                study.enqueue_trial(params, user_attrs={"queued": True})
    if not (search.out / MARKER).is_file():
        owner = {"storage": search.storage, "study_name": search.study_name}
        (search.out / MARKER).write_text(json.dumps(owner, indent=2) + "\n")
    return study


def check_signature(search: Search, theirs: dict | None) -> None:
    ours = signature(search)
    where = f"exists in {search.storage}"
    if theirs is None:
        why = f"{where} but was not made by corridor-rl tune; choose another"
        raise ConfigError("tune.study_name", search.study_name, why)
    for key, what in SIGNATURE_NAMES.items():
        if theirs.get(key) != ours.get(key):
            why = f"{where} with {what}; choose another tune.study_name or tune.storage"
            raise ConfigError("tune.study_name", search.study_name, f"{why} to start a new study")


# -- the workers --------------------------------------------------------------------------------
@contextlib.contextmanager
def ask_lock(out: Path):
    out.mkdir(parents=True, exist_ok=True)
    with open(out / LOCK, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def requeue(study, number: int) -> None:
    """Mark a lost trial failed and queue its settings again, for the same directory."""
    study.tell(number, state=TrialState.FAIL, skip_if_finished=True)
    RetryHeartbeatStaleTrialCallback()(study, study.get_trials(deepcopy=False)[number])


def requeue_lost(study, search: Search) -> None:
    """Running trials whose process is gone: on this host a dead pid; anywhere a heartbeat
    older than tune.grace_s (on a database, Optuna's fail_stale_trials finds and retries them)."""
    optuna.storages.fail_stale_trials(study)
    journal = isinstance(study._storage, JournalStorage)
    host, now = socket.gethostname(), time.time()
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        owner = trial.user_attrs.get("owner") or {}
        gone = owner.get("host") == host and not pid_alive(int(owner.get("pid", -1)))
        silent = journal and now - trial.user_attrs.get("heartbeat", now) > search.settings.grace_s
        if gone or silent:
            requeue(study, trial.number)


def owner() -> dict:
    """Who runs a trial: this host and process, and the SLURM job when in one."""
    env = os.environ
    job = env.get("SLURM_ARRAY_JOB_ID", env.get("SLURM_JOB_ID"))
    if "SLURM_ARRAY_TASK_ID" in env:
        job = f"{job}_{env['SLURM_ARRAY_TASK_ID']}"
    return {"host": socket.gethostname(), "pid": os.getpid(), **({"slurm_job": job} if job else {})}


def next_trial(study, search: Search):
    """A new trial, or None when the study has its tune.trials (counted under the lock)."""
    with ask_lock(search.out):
        requeue_lost(study, search)
        trials = study.get_trials(deepcopy=False)
        if (
            sum(t.state in (*FINISHED, TrialState.RUNNING) for t in trials)
            >= search.settings.trials
        ):
            return None, None
        # Trial n draws with seed + n: reproducible alone, and no two workers draw alike.
        study.sampler = SAMPLERS[search.settings.sampler](seed=search.settings.seed + len(trials))
        trial = study.ask()
        trial.set_user_attr("owner", owner())
        trial.set_user_attr("heartbeat", time.time())
        values = {}
        for param in search.space.values():
            values.update(param.assignments(param.suggest(trial)))
    return trial, values


def work(search: Search, worker: int = 0) -> int:
    """One worker: trials until the study has its total. Returns how many it ran."""
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study, ran = load(search), 0
    while (asked := next_trial(study, search))[0] is not None:
        run_trial(study, *asked, search)
        ran += 1
    return ran


@contextlib.contextmanager
def heartbeat(study, trial, every: float):
    """While a trial runs, a thread beats every few seconds: Optuna's heartbeat on a database,
    the time in a user attribute on a journal file."""
    if isinstance(study._storage, JournalStorage):
        record = lambda: trial.set_user_attr("heartbeat", time.time())  # noqa: E731
    else:
        record = lambda: study._storage.record_heartbeat(trial._trial_id)  # noqa: E731
    stop = threading.Event()

    def beat():
        while True:
            with contextlib.suppress(Exception):  # finished meanwhile, or the storage busy
                record()
            if stop.wait(every):
                return

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


@contextlib.contextmanager
def time_limit(seconds: float):
    """TrialTimeout after `seconds` (SIGALRM; only on a main thread, as workers run)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if seconds <= 0:
        raise TrialTimeout

    def expire(signum, frame):
        raise TrialTimeout

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def timed_out(ex: BaseException | None) -> bool:
    """Whether `ex` is, or was raised from, a TrialTimeout (numba wraps it in a SystemError
    when the alarm fires while a kernel calls back into Python)."""
    seen = set()
    while ex is not None and id(ex) not in seen and not isinstance(ex, TrialTimeout):
        seen.add(id(ex))
        ex = ex.__cause__ or ex.__context__
    return isinstance(ex, TrialTimeout)


def trial_dir(search: Search, study, trial) -> Path:
    """trials/<n>, n the first trial of a series of retries."""
    frozen = study.get_trials(deepcopy=False)[trial.number]
    first = RetryHeartbeatStaleTrialCallback.retried_trial_number(frozen)
    return search.out / "trials" / str(trial.number if first is None else first)


def run_trial(study, trial, values: dict, search: Search) -> None:
    """The trial's seeds, stage by stage, each stage reported to the pruner; it ends complete,
    pruned (by the pruner or the time limit), or queued again when interrupted."""
    from corridor_rl.run.app import interruption

    s, tasks = search.settings, search.tasks
    deadline = time.monotonic() + s.timeout_s
    where = trial_dir(search, study, trial)
    rows: list[dict] = []
    state, score = TrialState.COMPLETE, None
    try:
        with heartbeat(study, trial, every=heartbeat_every(search)):
            for stage, seeds in enumerate(s.stages):
                for seed in range(s.first_seed + len(rows) // len(tasks), s.first_seed + seeds):
                    for task, plain in tasks.items():
                        run_dir = where / (
                            f"seed{seed}" if len(tasks) == 1 else f"{task}/seed{seed}"
                        )
                        with time_limit(deadline - time.monotonic()):
                            rows.append(run_seed(plain, values, seed, run_dir, task))
                score = objective(rows, s.late_penalty)
                trial.set_user_attr("runs", rows)
                trial.report(score, step=s.reduction_factor**stage)
                if stage < len(s.stages) - 1 and trial.should_prune():
                    state = TrialState.PRUNED
                    break
    except BaseException as ex:
        if not timed_out(ex):
            if interruption(ex) is None:
                study.tell(trial, state=TrialState.FAIL)
            else:
                with ask_lock(search.out):  # so no worker counts the study between the steps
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

    config, comparable = train_config(plain, values, seed)
    summary = same_completed_run(run_dir, comparable)
    if summary is None:
        (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
        (run_dir / SUMMARY).unlink(missing_ok=True)
        cfg = OmegaConf.create({**comparable, "progress": False, "resume": False})
        OmegaConf.save(cfg, run_dir / ".hydra" / "config.yaml")  # what `train` keeps there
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
    """Per task: the median over seeds of final steps / optimum, plus late_penalty per seed
    that misses the goal in an evaluation after the middle of training; then the mean over
    tasks. Lower is better."""
    scores = []
    for task in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == task]
        ratio = float(np.median([r["ratio"] for r in mine]))
        scores.append(ratio + late_penalty * sum(not r["goal_late"] for r in mine))
    return float(np.mean(scores))


def run_workers(search: Search) -> int:
    """tune.jobs workers on the study (this process alone when one is enough); returns how
    many trials they ran."""
    done = len(load(search).get_trials(deepcopy=False, states=FINISHED))
    workers = max(1, min(search.settings.workers, search.settings.trials - done))
    if workers == 1:
        return work(search)
    from joblib import Parallel, delayed

    ran = Parallel(n_jobs=workers, backend="loky")(delayed(work)(search, i) for i in range(workers))
    return int(sum(ran))


class SubmittedJobFailed(RuntimeError):
    """A cluster job of the search ended without its result; the message names its log."""


def submit_workers(search: Search) -> int:
    """tune.submit.jobs cluster jobs through submitit, each running tune.submit.cpus_per_task
    workers on the study; waits for them all and returns how many trials they ran."""
    import submitit

    sub = search.settings.submit
    executor = submitit.AutoExecutor(folder=search.out / ".submitit", cluster=sub.cluster)
    params = {"timeout_min": sub.timeout_min, "cpus_per_task": sub.cpus_per_task}
    params["name"] = f"tune-{search.study_name}"
    if sub.cluster == "slurm":
        params["mem_gb"] = sub.mem_gb
        if sub.partition:
            params["slurm_partition"] = sub.partition
    executor.update_parameters(**params)
    settings = dataclasses.replace(search.settings, jobs=sub.cpus_per_task, progress=False)
    jobs = executor.map_array(
        run_workers, [dataclasses.replace(search, settings=settings)] * sub.jobs
    )
    ran = 0
    for job in jobs:
        try:
            ran += job.result()
        except Exception as ex:
            why = f"job {job.job_id} failed ({first_line(ex)}); log: {job.paths.stderr}"
            raise SubmittedJobFailed(why) from None
    return ran
