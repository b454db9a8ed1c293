"""`corridor-rl train`: the Hydra app around one run, with the guards that keep results safe.

Before Hydra writes anything, `Preflight` (a Hydra callback, see `conf/config.yaml`) composes
every job of the run or sweep, checks its config and refuses a run directory that already holds
a completed run. Each job then runs `train`, which writes `summary.json` last: its presence means
the run completed, so an interrupted run is one without it.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, open_dict, read_write

from corridor_rl.common.checks import ConfigError, config_error_from, one_line
from corridor_rl.common.conf_dir import find_conf_dir
from corridor_rl.common.processes import FolderInUse, claim_folder, release_folders
from corridor_rl.common.signals import (  # Interrupted: re-exported for its old importers
    EXIT_CODES,
    Interrupted,  # noqa: F401
    interruption,
    raise_interrupted,
)
from corridor_rl.learn.registry import check_agent
from corridor_rl.learn.teachers import check_teacher
from corridor_rl.run.config import TrainConfig, build, register_configs
from corridor_rl.run.experiment import run_experiment
from corridor_rl.run.files import SUMMARY
from corridor_rl.run.job_failure import log_in_job
from corridor_rl.run.resume import (  # noqa: F401 (same_config: part of this module's API)
    RunDirError,
    comparable_config,
    completed_run,
    record_completed,
    same_config,
)
from corridor_rl.sim.env import CorridorEnv, optimal_steps

BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"

# Where the current run or sweep writes, for the message when it is interrupted.
output_location: Path | None = None


class Refusal(BaseException):
    """Carries a ConfigError or RunDirError out of `Preflight`: Hydra turns an Exception raised
    in a callback into a warning and carries on, and lets only BaseExceptions through."""

    @property
    def error(self) -> Exception:
        return self.args[0]


def check_completed_run(run_dir: Path, summary: dict, cfg: DictConfig, resume: bool) -> bool:
    """True when the completed run in `run_dir` is to be skipped; RunDirError when refused."""
    same = same_config(summary["config"], comparable_config(cfg))
    if same and resume:
        return True
    if same:
        raise RunDirError(
            f"{run_dir}: already holds this completed run; pass resume=true to "
            "skip it, or choose another hydra.run.dir / hydra.sweep.dir"
        )
    raise RunDirError(
        f"{run_dir}: already holds a completed run with a different config; "
        "choose another hydra.run.dir / hydra.sweep.dir"
    )


def guard_completed_run(run_dir: Path, cfg: DictConfig, resume: bool) -> dict | None:
    """A completed run is kept as it is: skipped on resume with the same config, else refused.

    Hydra has already rewritten `.hydra/` when a job starts, so its files are put back."""
    summary = completed_run(run_dir)
    if summary is None:
        return None
    for name, text in summary["hydra_files"].items():
        (run_dir / ".hydra" / name).write_text(text)
    check_completed_run(run_dir, summary, cfg, resume)
    print(
        f"corridor-rl: {run_dir} already completed with this config; skipped (resume=true)",
        file=sys.stderr,
    )
    return summary


def task_config(cfg: DictConfig) -> DictConfig:
    """The job's config without Hydra's own node, as Hydra hands it to the task."""
    task = copy.deepcopy(cfg)
    with read_write(task), open_dict(task):
        del task["hydra"]
    return task


def check_job(cfg: DictConfig, run_dir: Path) -> TrainConfig:
    """Everything that can be refused before a job starts: its config, then its directory."""
    task = task_config(cfg)
    config = build(task)
    check_teacher(config)  # demonstrations: missing, malformed, another corridor, diverging
    check_agent(config)  # a peer without the `peers` extra
    summary = completed_run(run_dir)
    if summary is not None:
        check_completed_run(run_dir, summary, task, config.resume)
    return config


def short_episodes(config: TrainConfig) -> str | None:
    """A warning where no episode can reach the goal: env.max_steps below the corridor's
    optimum. Steps to goal are then capped below the optimum, and their ratio to it says
    nothing of the learner (40-step episodes scored 0.56× the optimum of 71)."""
    env = config.env
    optimum = optimal_steps(CorridorEnv.from_config(env).geometry, env.start_y, env.start_x)
    if env.max_steps >= optimum:
        return None
    return (
        f"corridor-rl: warning: env.max_steps={env.max_steps} is below this corridor's optimum "
        f"({optimum} steps): no episode can reach the goal, and steps to goal are capped at "
        f"{env.max_steps}"
    )


def warn_once(warnings: list[str | None]) -> None:
    for line in dict.fromkeys(w for w in warnings if w):
        print(line, file=sys.stderr)


def job_overrides(params: list[str]) -> list[list[str]]:
    """Every job's overrides, in the basic sweeper's order: one value of each key's sweep, the
    keys in the order they first appear (a key given again takes its later values), the last
    key varying fastest."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    choices: dict[str, list[str]] = {}
    for override in OverridesParser.create().parse_overrides(params):
        key = override.get_key_element()
        if override.is_sweep_override():
            if not override.is_discrete_sweep():
                raise ConfigError(key, None, "the basic sweeper takes lists of values only")
            choices[key] = [f"{key}={v}" for v in override.sweep_string_iterator()]
        else:
            choices[key] = [f"{key}={override.get_value_element_as_str()}"]
    return [list(job) for job in itertools.product(*choices.values())]


def sweep_jobs(config: DictConfig):
    """(job config, run dir, overrides) of every job the basic sweeper will launch, composed
    as its launchers compose them (Hydra's config loader, `load_sweep_config`)."""
    from hydra.core.global_hydra import GlobalHydra

    sweeper = config.hydra.sweeper
    loader = GlobalHydra.instance().config_loader()
    params = [f"{k}={v}" for k, v in (sweeper.get("params") or {}).items()]
    params += list(config.hydra.overrides.task)
    try:
        jobs = job_overrides(params)
    except Exception as ex:  # an override that does not parse
        raise config_error_from(ex, params) from None
    joblib = "joblib" in str(config.hydra.launcher.get("_target_", ""))
    for num, overrides in enumerate(jobs):
        try:
            job = loader.load_sweep_config(config, list(overrides))
        except Exception as ex:  # composition errors: unknown key, wrong type, ...
            raise config_error_from(ex, overrides) from None
        with open_dict(job):
            job.hydra.job.id = f"{job.hydra.job.name}_{num}" if joblib else num
            job.hydra.job.num = num
        yield job, Path(str(job.hydra.sweep.dir)) / str(job.hydra.sweep.subdir), overrides


def check_can_make(folder: Path, key: str) -> None:
    """Refuse, before anything is written, an output folder that cannot be made: its nearest
    existing ancestor must be a folder this process can create a folder in (tried, then
    removed)."""
    folder = Path(folder)
    ancestor = folder
    while not os.path.lexists(ancestor) and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise RunDirError(f"{key}={folder}: {ancestor} is not a folder; choose another {key}")
    if ancestor == folder and os.access(folder, os.W_OK | os.X_OK):
        return
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".corridor-rl-probe-", dir=ancestor))
    except OSError as ex:
        raise RunDirError(
            f"{key}={folder}: cannot be made in {ancestor} ({ex.strerror or one_line(ex)}); "
            f"choose another {key}"
        ) from None


def claim(folder: Path, key: str) -> None:
    """Hold the run's or sweep's folder while this process writes into it; refuse one that
    another corridor-rl process is writing into. Two runs started in the same second get the
    same default folder (outputs/runs/DATE/HH-MM-SS), and the later one overwrote the earlier's
    files, both ending well."""
    try:
        claim_folder(folder)
    except FolderInUse:
        raise RunDirError(
            f"{key}={folder}: another corridor-rl process is writing there; wait for it to end, "
            f"or choose another {key}"
        ) from None


class Preflight(Callback):
    """Refuse a bad config, a completed run directory or one another process is writing into
    before Hydra writes anything, for a single run and for every job of a sweep, whichever
    launcher runs them; then hold the run's or sweep's folder until it ends."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        global output_location
        output_location = Path(str(config.hydra.run.dir))
        with refused_on_error(), hydra_config_set(config):
            job = check_job(config, output_location)
            check_can_make(output_location, "hydra.run.dir")
            claim(output_location, "hydra.run.dir")
        warn_once([short_episodes(job)])

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        global output_location
        output_location = Path(str(config.hydra.sweep.dir))
        checked = []
        with refused_on_error():
            check_can_make(output_location, "hydra.sweep.dir")
            if config.hydra.sweeper.get("_target_") == BASIC_SWEEPER:
                for job, run_dir, _ in sweep_jobs(config):
                    with hydra_config_set(job):
                        checked.append(check_job(job, run_dir))
            # other sweepers choose their jobs as they go: each is checked in `train`
            claim(output_location, "hydra.sweep.dir")
        warn_once([short_episodes(job) for job in checked])

    def on_run_end(self, config: DictConfig, **kwargs) -> None:
        release_folders()

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        release_folders()


@contextlib.contextmanager
def refused_on_error():
    try:
        yield
    except (ConfigError, RunDirError) as ex:
        raise Refusal(ex) from None


@contextlib.contextmanager
def hydra_config_set(cfg: DictConfig):
    """Resolve ${hydra:...} in `cfg` as its job will, and put the previous one back after."""
    previous = HydraConfig.instance().cfg
    HydraConfig.instance().set_config(cfg)
    try:
        yield
    finally:
        HydraConfig.instance().cfg = previous


def train(cfg: DictConfig) -> dict:
    """One run: check the config, guard the directory, run, write summary.json last."""
    config: TrainConfig = build(cfg)  # Preflight checked it already; this covers other sweepers
    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    done = guard_completed_run(run_dir, cfg, config.resume)
    if done is not None:
        return done
    (run_dir / "summary.json.tmp").unlink(missing_ok=True)
    on_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, raise_interrupted) if on_main_thread else None
    try:
        summary = record_completed(run_dir, run_experiment(config, run_dir), cfg)
    except BaseException as ex:
        name = interruption(ex)
        if name is None:
            raise
        if (run_dir / SUMMARY).exists():
            print(f"corridor-rl: interrupted by {name} after {run_dir} completed", file=sys.stderr)
        else:
            again = (
                "; rerun the sweep with resume=true to finish it"
                if hydra_cfg.mode == RunMode.MULTIRUN
                else ""
            )
            print(
                f"corridor-rl: interrupted by {name}; partial results (no summary.json) "
                f"in {run_dir}{again}",
                file=sys.stderr,
            )
        raise SystemExit(EXIT_CODES[name]) from None
    finally:
        if on_main_thread:
            signal.signal(signal.SIGTERM, previous)
    return summary


def train_task(cfg: DictConfig) -> dict:
    """`train` as Hydra's task: in a cluster job, an error is also written to the job's log."""
    try:
        return train(cfg)
    except Exception as ex:
        log_in_job(ex)
        raise


register_configs()
hydra_main = hydra.main(version_base="1.3", config_path=str(find_conf_dir()), config_name="config")(
    train_task
)
