"""Two checkouts side by side: `make bench`'s in-process rows (default, best, direction, tuned
continuous; one more PRESET with --preset) run by each checkout's own venv, alternating, in one
run of the machine, so a change is measured against the code before it under the same load.

usage: python scripts/bench_checkouts.py OLD NEW [--repeats N] [--preset NAME[:KEY=VALUE;...]]

Each measurement is one process: a two-round run of the same preset first (the compiled kernels
load from numba's cache), then the 80-round run of `bench_run.timed_experiment`, whose CPU and
wall seconds are what is reported (process start and compilation left out). Prints a Markdown
table with the median over repeats and new/old ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
from pathlib import Path

ROWS = ("default", "best", "direction", "tuned_continuous")

CODE = """
import json, sys
from pathlib import Path
sys.path.insert(0, str(Path({root!r}) / "scripts"))
from bench_run import experiment_config, preset, timed_experiment
import yaml
from corridor_rl.run.config import ScheduleConfig

def config(name):
    name, _, extra = name.partition(":")
    cfg = experiment_config("grid") if name == "default" else preset(name)
    for item in filter(None, extra.split(";")):  # key=value;key=value, e.g. agent.bandwidth=0.04
        key, value = item.split("=")
        node = cfg
        *path, last = key.split(".")
        for part in path:
            node = getattr(node, part)
        setattr(node, last, yaml.safe_load(value))
    return cfg

warm = config({name!r})
warm.schedule = ScheduleConfig(phase1_rounds=1, phase2_rounds=1)
timed_experiment(warm, Path({out!r}) / "warm")
wall, _, info = timed_experiment(config({name!r}), Path({out!r}) / "run")
print(json.dumps({{"wall_s": wall, "cpu_s": info["cpu_s"], "steps": info["steps"],
                  "final_steps": info["final_steps"]}}))
"""


def measure(root: Path, name: str) -> dict:
    with tempfile.TemporaryDirectory() as out:
        for sub in ("warm", "run"):
            (Path(out) / sub).mkdir()
        code = CODE.format(root=str(root), name=name, out=out)
        proc = subprocess.run(
            [str(root / ".venv" / "bin" / "python"), "-c", code],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--preset", action="append", default=None)
    parser.add_argument("--only-new", action="store_true", help="one checkout: NEW alone")
    args = parser.parse_args()
    names = args.preset or list(ROWS)
    sides = {"new": args.new} if args.only_new else {"old": args.old, "new": args.new}
    results = {(side, name): [] for side in sides for name in names}
    for _ in range(args.repeats):
        for name in names:
            for side, root in sides.items():
                results[side, name].append(measure(root.resolve(), name))
    print("| run | " + " | ".join(f"{s} CPU s" for s in sides) + " | steps | final steps |"
          + (" new/old CPU |" if "old" in sides else ""))  # fmt: skip
    print("|---" * (len(sides) + 3 + ("old" in sides)) + "|")
    for name in names:
        cpu = {s: statistics.median(r["cpu_s"] for r in results[s, name]) for s in sides}
        last = results["new", name][-1]
        row = f"| {name} | " + " | ".join(f"{cpu[s]:.2f}" for s in sides)
        row += f" | {last['steps']} | {last['final_steps']}"
        if "old" in sides:
            row += f" | {cpu['new'] / cpu['old']:.3f}"
        print(row + " |")
    every = {f"{s}:{n}": [round(r["cpu_s"], 2) for r in v] for (s, n), v in results.items()}
    print("\nevery measurement (CPU s):", json.dumps(every))


if __name__ == "__main__":
    main()
