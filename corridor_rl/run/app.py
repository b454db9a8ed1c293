"""`corridor-rl train`: the Hydra app around one run, with the guards that keep results safe.

Before Hydra writes anything, `Preflight` (a Hydra callback, see `conf/config.yaml`) composes
every job of the run or sweep, checks its config and refuses a run directory that already holds
a completed run. Each job then runs `train`, which writes `summary.json` last: its presence means
the run completed, so an interrupted run is one without it.
"""

from __future__ import annotations

import contextlib
import copy
import signal
import sys
import threading
from pathlib import Path

import hydra
from hydra._internal.hydra import Hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from corridor_rl.common.checks import ConfigError, config_error_from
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

BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}  # 128 + the signal's number, as a shell reports

# Where the current run or sweep writes, for the message when it is interrupted.
output_location: Path | None = None


def find_conf_dir() -> Path:
    """`conf/` ships inside the installed package; in a source checkout it sits beside it."""
    here = Path(__file__).resolve().parent.parent  # the package, corridor_rl/
    for candidate in (here / "conf", here.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(f"no conf/config.yaml beside {here}: the installation is broken")


class Refusal(BaseException):
    """Carries a ConfigError or RunDirError out of `Preflight`: Hydra turns an Exception raised
    in a callback into a warning and carries on, and lets only BaseExceptions through."""

    @property
    def error(self) -> Exception:
        return self.args[0]


class Interrupted(Exception):
    """SIGTERM, raised like SIGINT's KeyboardInterrupt so that the same cleanup runs."""


def raise_interrupted(signum, frame):
    raise Interrupted(signal.Signals(signum).name)


def interruption(ex: BaseException | None) -> str | None:
    """The signal behind `ex`, if any: KeyboardInterrupt (SIGINT) or Interrupted (SIGTERM),
    raised directly or as the cause of another error. A signal that arrives while numba calls
    back into Python (it does so to box every array a kernel returns) surfaces as a SystemError
    raised from the KeyboardInterrupt."""
    seen = set()
    while ex is not None and id(ex) not in seen:
        seen.add(id(ex))
        if isinstance(ex, KeyboardInterrupt):
            return "SIGINT"
        if isinstance(ex, Interrupted):
            return ex.args[0] if ex.args else "SIGTERM"
        ex = ex.__cause__ if ex.__cause__ is not None or ex.__suppress_context__ else ex.__context__
    return None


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


def check_job(cfg: DictConfig, run_dir: Path) -> None:
    """Everything that can be refused before a job starts: its config, then its directory."""
    task = task_config(cfg)
    config = build(task)
    check_teacher(config)  # demonstrations: missing, malformed, another corridor, diverging
    check_agent(config)  # a peer without the `peers` extra
    summary = completed_run(run_dir)
    if summary is not None:
        check_completed_run(run_dir, summary, task, config.resume)


def sweep_jobs(config: DictConfig):
    """(job config, run dir, overrides) of every job the basic sweeper will launch, composed
    as its launchers compose them."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    sweeper = config.hydra.sweeper
    loader = GlobalHydra.instance().config_loader()
    params = [f"{k}={v}" for k, v in (sweeper.get("params") or {}).items()]
    params += list(config.hydra.overrides.task)
    parsed = OverridesParser.create(config_loader=loader).parse_overrides(params)
    joblib = "joblib" in str(config.hydra.launcher.get("_target_", ""))
    num = 0
    for batch in BasicSweeper.split_arguments(parsed, sweeper.get("max_batch_size")):
        for overrides in batch:
            try:
                job = loader.load_sweep_config(config, list(overrides))
            except Exception as ex:  # composition errors: unknown key, wrong type, ...
                raise config_error_from(ex, overrides) from None
            with open_dict(job):
                job.hydra.job.id = f"{job.hydra.job.name}_{num}" if joblib else num
                job.hydra.job.num = num
            yield job, Path(str(job.hydra.sweep.dir)) / str(job.hydra.sweep.subdir), overrides
            num += 1


class Preflight(Callback):
    """Refuse a bad config or a completed run directory before Hydra writes anything, for a
    single run and for every job of a sweep, whichever launcher runs them."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        global output_location
        output_location = Path(str(config.hydra.run.dir))
        with refused_on_error(), hydra_config_set(config):
            check_job(config, output_location)

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        global output_location
        output_location = Path(str(config.hydra.sweep.dir))
        if config.hydra.sweeper.get("_target_") != BASIC_SWEEPER:
            return  # other sweepers choose their jobs as they go: each is checked in `train`
        with refused_on_error():
            for job, run_dir, _ in sweep_jobs(config):
                with hydra_config_set(job):
                    check_job(job, run_dir)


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


def plainly_one_run(args: list[str], conf_dir: Path) -> bool:
    """True when nothing in `args` can make this a sweep: no --multirun, no sweep preset, no
    hydra.mode, and no experiment preset that sets hydra.mode. Hydra otherwise composes the
    whole config once more, before the run's own composition, only to learn its mode."""
    for arg in args:
        if arg in ("-m", "--multirun") or "sweep" in arg or "hydra.mode" in arg:
            return False
        key, _, value = arg.lstrip("+~").partition("=")
        if key == "experiment":
            preset = OmegaConf.load(conf_dir / "experiment" / f"{value}.yaml")
            if OmegaConf.select(preset, "hydra.mode") is not None:
                return False
    return True


def _mode_of(original):
    def get_mode(self, config_name, overrides):
        args = sys.argv[1:]
        if not any(a.startswith("-") and a not in ("-m", "--multirun") for a in args):
            try:
                if plainly_one_run(args, find_conf_dir()):
                    return None  # Hydra then runs with hydra.mode=RUN
            except OSError:  # a preset that does not exist: Hydra's own composition says so
                pass
        return original(self, config_name, overrides)

    return get_mode


Hydra.get_mode = _mode_of(Hydra.get_mode)
register_configs()
hydra_main = hydra.main(version_base="1.3", config_path=str(find_conf_dir()), config_name="config")(
    train_task
)
