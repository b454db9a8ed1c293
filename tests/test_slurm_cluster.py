"""scripts/slurm_cluster.sh itself: bad usage gets one line, and taking its cluster down ends
every process that cluster started.

The teardown tests (marked slurm: they need root and the packages `make test-slurm` installs)
stand up a second cluster, nested in the one of `make test-slurm`, with its own private
directory. Its command submits a job whose step (srun) runs a sleep and which also starts a
process in a session of its own (setsid: SLURM's proctrack/pgid loses it, so scancel does not
end it). Then the command cancels the job and returns at once, or, with the job still running,
the script's process group gets SIGINT (a Ctrl-C, which also reaches whatever of the cluster
shares the group). Once the script has returned, no process of that cluster is left:
no daemon, no slurmstepd, no srun, no job script, no sleep. The processes are found from
outside the script (whatever names its private directory in its environment, command line or
working directory), so the check does not take the script's word for it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "slurm_cluster.sh"

JOB = """#!/bin/bash
#SBATCH --job-name=teardown --ntasks=1 --cpus-per-task=1 --mem=100M --time=5
setsid sleep 600 </dev/null >/dev/null 2>&1 &
srun --ntasks=1 sleep 600
"""

# Run by the nested cluster's script. Waits until the job's step runs, tells the test the
# cluster's private directory, waits until the test has looked at the processes, then either
# cancels the job and returns (cancel) or waits to be interrupted (ctrl-c).
COMMAND = r"""
set -eu
cd "$WORK"
job=$(sbatch --parsable --output="$WORK/job.out" job.sh)
for _ in $(seq 600); do
    squeue -h -s -j "$job" -o %i | grep -qx "$job.0" && break
    sleep 0.2
done
dirname "$SLURM_CONF" >running.tmp && mv running.tmp running
while [ ! -e go ]; do sleep 0.1; done
if [ "$HOW" = cancel ]; then
    scancel "$job"
else
    sleep 600
fi
"""


def stat_fields(pid: int) -> list[str]:
    """/proc/PID/stat from the state on (field 3), so that index i is field i + 3."""
    return Path(f"/proc/{pid}/stat").read_text().rpartition(") ")[2].split()


def comm(pid: int) -> str:
    text = Path(f"/proc/{pid}/stat").read_text()
    return text[text.index("(") + 1 : text.rindex(")")]


def cluster_processes(state: str) -> dict[int, tuple[str, str]]:
    """pid -> (start time, name) of the live processes that name the cluster's private
    directory in their environment (SLURM_CONF, which every process of the cluster inherits),
    command line or working directory."""
    found = {}
    conf = f"SLURM_CONF={state}/slurm.conf".encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        pid = int(entry.name)
        try:
            fields = stat_fields(pid)
            if fields[0] == "Z":
                continue
            environ = (entry / "environ").read_bytes().split(b"\0")
            cmdline = (entry / "cmdline").read_bytes()
            try:
                cwd = os.readlink(entry / "cwd")
            except OSError:
                cwd = ""
            if conf in environ or state.encode() in cmdline or cwd.startswith(state):
                found[pid] = (fields[19], comm(pid))
        except (OSError, IndexError):
            continue  # ended meanwhile
    return found


def still_alive(pid: int, start_time: str) -> bool:
    try:
        fields = stat_fields(pid)
    except OSError:
        return False
    return fields[19] == start_time and fields[0] != "Z"


@pytest.mark.slurm
@pytest.mark.parametrize("how", ["cancel", "ctrl-c"])
def test_taking_the_cluster_down_leaves_no_process_of_it(tmp_path, how):
    (tmp_path / "job.sh").write_text(JOB)
    proc = subprocess.Popen(
        [str(SCRIPT), "bash", "-c", COMMAND],
        cwd=tmp_path,
        env={**os.environ, "WORK": str(tmp_path), "HOW": how},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # a process group of its own, as a terminal's foreground job
    )
    state = None
    try:
        deadline = time.monotonic() + 180
        while not (tmp_path / "running").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the nested cluster never ran the job's step"
            time.sleep(0.2)
        state = (tmp_path / "running").read_text().strip()
        assert state.startswith("/tmp/corridor-slurm."), state
        running = cluster_processes(state)
        names = sorted(name for _, name in running.values())
        for name in ("munged", "mariadbd", "slurmdbd", "slurmctld", "slurmd", "srun"):
            assert name in names, (name, names)
        assert names.count("slurmstepd") >= 2, names  # the batch step and step 0
        assert "slurm_script" in names, names  # the job's script, under the spool
        escaped = [
            p for p, (_, name) in running.items() if name == "sleep" and p == int(stat_fields(p)[3])
        ]
        assert len(escaped) == 1, names  # the sleep in a session of its own

        (tmp_path / "go").touch()
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=150)
        assert proc.returncode == (0 if how == "cancel" else 130), err

        left = {p: name for p, (start, name) in running.items() if still_alive(p, start)}
        assert not left, f"still running after the script returned: {left}\n{err}"
        assert not cluster_processes(state), err
        (down,) = [line for line in err.splitlines() if line.startswith("slurm_cluster: down")]
        # The script's own check found the process SLURM had lost, and ended it; the job's steps
        # had ended before, in the orderly teardown.
        assert f"sleep[{escaped[0]}]" in down, down
        assert "slurmstepd[" not in down, down
        assert not Path(state).exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        if state is not None:  # a failed check leaves nothing behind either
            for pid in cluster_processes(state):
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "usage: scripts/slurm_cluster.sh CMD [ARGS ...]"),
        (["--keep"], "unknown option --keep"),
        (["no-such-command-here", "-x"], "cannot run: no command no-such-command-here"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(args, message):
    proc = subprocess.run([str(SCRIPT), *args], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert len(proc.stderr.splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("slurm_cluster: ") and message in proc.stderr
