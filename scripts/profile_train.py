"""Where a whole `corridor-rl train` process spends its CPU, phase by phase (docs/speed.md).

usage: .venv/bin/python scripts/profile_train.py [--repeats N] [OVERRIDE ...]

Each repeat is one fresh process of the Python that runs this script; it imports what `corridor-rl
train` imports, one group at a time, then runs the command in a new folder with CPU-second counters
(`time.process_time`) wrapped around its phases: Hydra's compositions, the config checks, numba's
first-use set-up and cache loads, the episodes' kernels, the writes. A counter holds the phase's own
time, the phases nested in it left out, so the rows add up to the process. Measuring only: it wraps
Hydra's and numba's functions in its own process; the package never does. Prints the median of each
phase over the repeats and its share of the whole, as a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import time
start = time.process_time()  # Python's own start-up, site-packages included
import collections, json, sys
from pathlib import Path
spent, calls = collections.Counter(), collections.Counter()
nested = []

def counted(phase, function):
    def wrapper(*args, **kwargs):
        begin = time.process_time()
        nested.append(0.0)
        try:
            return function(*args, **kwargs)
        finally:
            elapsed = time.process_time() - begin
            spent[phase] += elapsed - nested.pop()
            calls[phase] += 1
            if nested:
                nested[-1] += elapsed
    return wrapper

IMPORTS = {
    "import: Hydra, OmegaConf": ("omegaconf", "hydra", "hydra._internal.hydra", "hydra.core.utils"),
    "import: NumPy": ("numpy",),
    "import: numba": ("numba",),
    "import: Gymnasium": ("gymnasium",),
    "import: corridor_rl (kernels' dispatchers, ConfigStore)": ("corridor_rl.run.app",),
}
for phase, modules in IMPORTS.items():
    counted(phase, lambda modules=modules: [__import__(m) for m in modules])()

import hydra._internal.hydra as hydra_impl
from hydra.core import utils as hydra_utils
from numba.core import base, dispatcher
import corridor_rl.cli.main as cli
import corridor_rl.kernels as kernels
import corridor_rl.run.app as app
import corridor_rl.run.experiment as experiment
import corridor_rl.run.files as files

H = hydra_impl.Hydra
H.compose_config = counted("Hydra: composing the config", H.compose_config)
hydra_utils.run_job = hydra_impl.run_job = counted(
    "Hydra: the job (logging, .hydra/*.yaml)", hydra_utils.run_job)
app.Preflight.on_run_start = counted("config checks", app.Preflight.on_run_start)
app.build = counted("config checks", app.build)
base.BaseContext.refresh = counted(
    "numba: first-use set-up (registries, scipy.linalg)", base.BaseContext.refresh)
dispatcher.Dispatcher._compile_for_args = counted(
    "numba: loading cached kernels", dispatcher.Dispatcher._compile_for_args)
app.run_experiment = counted("experiment: Python around the kernels", experiment.run_experiment)
for name in ("train_episode", "eval_episode"):
    setattr(kernels, name, counted("experiment: the episodes' kernels", getattr(kernels, name)))
for owner, name in ((files.CsvLog, "write"), (files.CsvLog, "write_many"),
                    (experiment, "save_agent"), (app, "record_completed")):
    setattr(owner, name, counted("writing the run's files", getattr(owner, name)))
code = counted("the rest (parsing, callbacks, Hydra's set-up)", cli.main)(sys.argv[1:])
spent["Python's start-up"] = start
total = time.process_time()
compositions = calls["Hydra: composing the config"]
where = str(Path(cli.__file__).parents[2])
print(json.dumps({"code": code, "total": total, "compositions": compositions, "where": where,
                  **spent}))
"""


def one_process(overrides: list[str]) -> dict:
    """The counters of one `corridor-rl train` in a new folder (its last line of output)."""
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-c", CHILD, "train", f"hydra.run.dir={out}/run", *overrides]
        proc = subprocess.run(command, capture_output=True, text=True, check=True)
    counters = json.loads(proc.stdout.strip().splitlines()[-1])
    if counters["code"] != 0:  # a refused override: nothing to profile
        raise SystemExit(proc.stderr.strip().splitlines()[-1])
    return counters


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for `corridor-rl train`")
    args = parser.parse_args()
    runs = [one_process(args.overrides) for _ in range(args.repeats)]
    phases = [k for k in runs[0] if k not in ("code", "total", "compositions", "where")]
    median = {k: statistics.median(r.get(k, 0.0) for r in runs) for k in phases}
    whole = sum(median.values())
    print(f"| phase ({runs[0]['where']}: {runs[0]['compositions']} compositions) | CPU s | share |")
    print("|---|---:|---:|")
    for phase in sorted(phases, key=lambda k: -median[k]):
        print(f"| {phase} | {median[phase]:.3f} | {100 * median[phase] / whole:.1f}% |")
    print(f"| the whole process, to its exit (median of {args.repeats}) | "
          f"{statistics.median(r['total'] for r in runs):.3f} | |")  # fmt: skip


if __name__ == "__main__":
    main()
