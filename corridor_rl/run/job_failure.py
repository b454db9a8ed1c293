"""Which job of a cluster sweep failed, and where its log is, for a one-line report.

A sweep through the submitit launchers fails in the submitting process in one of two ways:
Hydra's `JobReturn.return_value` re-raises an error that the task raised inside its job, which
the job's own `JobReport` callback (`on_job_end`) has named; and submitit's `Job.results()`
raises when a job ended without a result (cancelled, killed, out of memory or time, or crashed
before the task ran), where no callback ran: that job is submitit's Job object, found among the
frames its error passed through.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import traceback
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from corridor_rl.common.checks import first_line

FAILED_JOB = "corridor_rl_failed_job"  # the attribute JobReport sets on a job's error


@dataclasses.dataclass(frozen=True)
class FailedJob:
    job_id: str
    log: Path  # the job's stderr, where submitit and the task write
    reason: str  # one line
    config_error: bool = False  # the task refused its config (a user error, exit 2)
    on_slurm: bool = True  # else submitit_local's, a process on this machine

    def report(self) -> str:
        array = self.job_id.partition("_")[0]
        where = f" (squeue -j {array})" if self.on_slurm else ""
        return (
            f"job {self.job_id} failed: {self.reason}; log: {self.log}; rerun the sweep with "
            f"resume=true once its other jobs have ended{where}"
        )


class JobReport(Callback):
    """A Hydra callback (conf/config.yaml): when a task fails inside a submitit job, the job
    names itself on the error (`FAILED_JOB`), which travels back to the submitting process
    with Hydra's JobReturn; the sweeper there re-raises it and `failed_job` reads it."""

    def on_job_end(self, config: DictConfig, job_return=None, **kwargs) -> None:
        from hydra.core.utils import JobStatus

        if job_return is None or job_return.status != JobStatus.FAILED:
            return
        where = current_submitit_job()
        if where is None:  # a local or joblib job: its error reaches the user as it is
            return
        from corridor_rl.common.checks import ConfigError

        ex = job_return._return_value  # noqa: SLF001 (JobReturn.return_value would raise it)
        job_id, log, on_slurm = where
        config_error = isinstance(ex, ConfigError)
        reason = f"config error: {ex}" if config_error else f"{type(ex).__name__}: {ex}"
        try:
            setattr(
                ex, FAILED_JOB, FailedJob(job_id, log, first_line(reason), config_error, on_slurm)
            )
        except (AttributeError, TypeError):  # an error that takes no attributes: unnamed
            pass


def current_submitit_job() -> tuple[str, Path, bool] | None:
    """(job id, its stderr log, on SLURM) of the submitit job this process is, if any."""
    if not os.environ.get("SUBMITIT_FOLDER"):
        return None
    import submitit

    env = submitit.JobEnvironment()
    return str(env.job_id), Path(env.paths.stderr), env.name() == "slurm"


def failed_job(ex: BaseException) -> FailedJob | None:
    """The cluster job behind `ex`, or None when `ex` did not come from one: named by the job
    itself (JobReport), or, for a job that ended without a result (killed, cancelled, out of
    time), by submitit's Job, found among the frames its error passed through."""
    named = getattr(ex, FAILED_JOB, None)
    if isinstance(named, FailedJob):
        return named
    for frame, _ in reversed(list(traceback.walk_tb(ex.__traceback__))):  # innermost first
        found = from_submitit_job(frame.f_locals.get("self"), ex)
        if found is not None:
            return found
    return None


def from_submitit_job(job, ex: BaseException) -> FailedJob | None:
    """A job that ended without a result: submitit's error carries the job's own traceback (if
    the job got as far as writing it), whose last line says what went wrong."""
    try:
        from submitit.core.core import Job
    except ImportError:
        return None
    if not isinstance(job, Job):
        return None
    state = job.watcher.get_state(job.job_id, mode="cache")
    if "has not produced any output" in str(ex):
        reason = f"ended {state} without a result"
    else:
        reason = last_error_line(str(ex)) or f"ended {state}"
    on_slurm = type(job).__name__ == "SlurmJob"
    return FailedJob(str(job.job_id), job.paths.stderr, reason, on_slurm=on_slurm)


def log_in_job(ex: Exception) -> None:
    """Inside a submitit job, write the task's error to the job's stderr log, which the report
    names: Hydra hands the error back to the submitting process without writing it anywhere.
    A config error is one line; anything else is a bug and gets its traceback."""
    if not os.environ.get("SUBMITIT_FOLDER"):
        return
    from corridor_rl.common.checks import ConfigError

    if isinstance(ex, ConfigError):
        print(f"corridor-rl: config error: {ex}", file=sys.stderr)
    else:
        traceback.print_exception(ex, file=sys.stderr)
    sys.stderr.flush()


def last_error_line(text: str) -> str:
    """`ValueError: ...`, the line of a Python traceback that names the error."""
    lines = [s.strip() for s in text.splitlines() if s.strip() and not s.strip().startswith("-")]
    errors = [s for s in lines if ": " in s and s.split(":")[0].replace(".", "").isidentifier()]
    return errors[-1] if errors else ""
