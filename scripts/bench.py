"""`make bench`: HEDGER's q_values with the grid and brute force (outputs/bench/hedger.csv) and
the end-to-end runs (outputs/bench/run.csv), printed with the machine they ran on."""

from __future__ import annotations

import os
import platform
import sys
from importlib.metadata import version
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_hedger  # noqa: E402
import bench_run  # noqa: E402

OUT = Path("outputs/bench")
LIBRARIES = ("corridor-rl", "numpy", "numba", "scipy", "hydra-core", "hydra-joblib-launcher")


def machine() -> str:
    libs = ", ".join(f"{name} {version(name)}" for name in LIBRARIES)
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}; {libs}")  # fmt: skip


def main() -> None:
    pd.set_option("display.width", 200)
    pd.set_option("display.max_columns", 30)
    print(f"machine: {machine()}\n")
    hedger = pd.DataFrame(bench_hedger.run(OUT))
    print("q_values, one call for all 12 actions (outputs/bench/hedger.csv):")
    print(hedger.to_string(index=False, float_format=lambda v: f"{v:.4g}"), "\n")
    runs, replay = bench_run.run(OUT)
    print("end to end (outputs/bench/run.csv):")
    print(runs.T.to_string(header=False, float_format=lambda v: f"{v:.4g}"), "\n")
    print("learner seconds per training step at sampled sizes (outputs/bench/replay.csv):")
    print(replay.to_string(index=False, float_format=lambda v: f"{v:.4g}"))


if __name__ == "__main__":
    main()
