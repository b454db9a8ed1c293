"""Which job of a cluster sweep failed, and where its log is, for a one-line report.

A sweep through the submitit launchers fails in the submitting process in one of two ways:
submitit's `Job.results()` raises when a job ended without a result (cancelled, killed, out of
memory or time, or crashed before the task ran), and Hydra's `JobReturn.return_value` re-raises
an error that the task raised inside its job. Neither error names the job, so the job is found
among the objects of the frames the error passed through.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import traceback
from pathlib import Path

from corridor_rl.common.checks import first_line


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


def failed_job(ex: BaseException) -> FailedJob | None:
    """The cluster job behind `ex`, or None when `ex` did not come from one."""
    frames = [frame for frame, _ in traceback.walk_tb(ex.__traceback__)]
    owners = [frame.f_locals.get("self") for frame in frames]
    for owner in reversed(owners):  # innermost first
        found = from_submitit_job(owner, ex)
        if found is None:
            found = from_job_return(owner, owners, ex)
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


def from_job_return(job_return, owners: list, ex: BaseException) -> FailedJob | None:
    """A task that raised inside a submitit job: Hydra re-raises its error in the sweeper,
    whose launcher knows the folder of the job's log."""
    from hydra.core.utils import JobReturn, JobStatus

    if not isinstance(job_return, JobReturn) or job_return.status != JobStatus.FAILED:
        return None
    launchers = [getattr(o, "launcher", None) for o in owners]
    submitit = [la for la in launchers if la and getattr(la, "params", {}).get("submitit_folder")]
    if not submitit:
        return None  # not a submitit sweep: the caller reports the error as it always has
    folder = submitit[0].params["submitit_folder"]
    on_slurm = getattr(submitit[0], "_EXECUTOR", "") == "slurm"
    from submitit.core.utils import JobPaths

    from corridor_rl.common.checks import ConfigError

    job_id = str(job_return.hydra_cfg.hydra.job.id)
    config_error = isinstance(ex, ConfigError)
    reason = f"config error: {ex}" if config_error else f"{type(ex).__name__}: {ex}"
    log = JobPaths(folder, job_id).stderr
    return FailedJob(job_id, log, first_line(reason), config_error, on_slurm)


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
