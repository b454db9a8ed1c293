"""`corridor-rl tune` with `tune.submit` on a real SLURM cluster (`make test-slurm` stands up a
one-node one; the test fails, never skips, without one): a tiny search whose workers run as
SLURM array jobs, all on one journal file, ends with exactly tune.trials trials, each asked and
run inside one of those jobs (the trial records the SLURM job that ran it)."""

from __future__ import annotations

import optuna
import pytest
from helpers import run_cli
from test_slurm import accounting, partition, slurm  # noqa: F401 (partition: a fixture)

pytestmark = pytest.mark.slurm

TRIALS = 4


def test_submitted_search_runs_its_trials_as_slurm_jobs_on_one_storage(tmp_path, partition):  # noqa: F811
    out, journal = tmp_path / "tune", tmp_path / "study.journal"
    proc = run_cli(
        "tune",
        "tune=smoke",
        f"tune.out={out}",
        f"tune.storage={journal}",
        f"tune.trials={TRIALS}",
        "tune.progress=false",
        "tune.submit.jobs=2",
        f"tune.submit.partition={partition}",
        "tune.submit.timeout_min=10",
        "tune.submit.mem_gb=1",
        timeout=600,
    )
    assert f"this command ran {TRIALS} trials" in proc.stdout, proc.stdout

    logs = sorted((out / ".submitit").glob("*_*_log.out"))  # ARRAY_TASK_0_log.out
    arrays = {p.name.partition("_")[0] for p in logs}
    assert len(logs) == 2 and len(arrays) == 1, logs
    (array,) = arrays
    jobs = {f"{array}_0", f"{array}_1"}
    assert accounting(array, tasks=len(jobs)) == dict.fromkeys(jobs, "COMPLETED")

    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(journal))
    )
    trials = optuna.load_study(study_name="smoke", storage=storage).get_trials()
    assert [t.number for t in trials] == list(range(TRIALS))
    assert all(t.state.name in ("COMPLETE", "PRUNED") for t in trials)
    # Each trial was asked in a job of the array: SLURM's job ids, as the jobs saw them.
    ran_in = {t.user_attrs["owner"]["slurm_job"] for t in trials}
    assert ran_in <= jobs, ran_in
    assert sorted(int(p.name) for p in (out / "trials").iterdir()) == list(range(TRIALS))
    for trial in trials:
        assert (out / "trials" / str(trial.number) / "seed0" / "summary.json").is_file()
    assert (out / "trials.csv").read_text().count("\n") == TRIALS + 1
    # Nothing of the search is left in the queue.
    assert not slurm("squeue", "-h", "-j", array, "-o", "%i", check=False)
