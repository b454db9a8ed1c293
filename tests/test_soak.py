"""Soak: 20 seeds of the default experiment in one process (`make soak`, about half a minute).

Every run completes, no NaN or inf appears in anything it writes, HEDGER's fallbacks are counted
(and agree between train.csv and the summary), and the process's memory does not grow from run
to run once the first few have warmed up numba and the allocator.
"""

from __future__ import annotations

import gc
import math
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from corridor_rl.common.schema import REASONS
from corridor_rl.run.config import TrainConfig
from corridor_rl.run.experiment import run_experiment
from corridor_rl.run.files import write_summary

SEEDS = range(20)
WARM_UP = 3  # runs before the memory baseline
GROWTH_LIMIT = 32 * 2**20  # bytes of RSS the later runs may add over the baseline, in all


def rss_bytes() -> int | None:
    """Resident set size now (not the peak), from /proc; None where there is no /proc."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE")


def check_run(out: Path, summary: dict, cfg: TrainConfig) -> None:
    for name in ("eval.csv", "train.csv", "paths.csv"):
        df = pd.read_csv(out / name)
        assert len(df) > 0, name
        values = df.to_numpy(dtype=np.float64)
        assert np.all(np.isfinite(values)), f"{out / name}: NaN or inf"
    train = pd.read_csv(out / "train.csv")
    assert train["round"].tolist() == list(range(1, cfg.schedule.total + 1))
    agent = np.load(out / "hedger.npz")
    for key in agent.files:
        assert np.all(np.isfinite(agent[key])), f"hedger.npz[{key}]: NaN or inf"
    assert len(agent["values"]) == summary["training_points"] == train["training_points"].iloc[-1]
    numbers = [v for k, v in summary.items() if isinstance(v, int | float) and k != "fallbacks"]
    assert all(math.isfinite(v) for v in numbers)
    assert all(math.isfinite(v) for v in summary["q_bounds"])
    fallbacks = summary["fallbacks"]
    assert set(fallbacks) == set(REASONS[1:])
    assert all(isinstance(n, int) and n >= 0 for n in fallbacks.values())
    assert sum(fallbacks.values()) == train["fallbacks"].sum()
    assert 0 < sum(fallbacks.values()) < summary["predictions"]
    assert (out / "summary.json").exists()


@pytest.mark.slow
def test_twenty_seeds_in_one_process(tmp_path):
    rss, wall = [], []
    for seed in SEEDS:
        cfg = TrainConfig(seed=seed)
        out = tmp_path / f"seed{seed}"
        out.mkdir()
        start = time.perf_counter()
        summary = run_experiment(cfg, out, progress=False)
        write_summary(out / "summary.json", summary)
        wall.append(time.perf_counter() - start)
        check_run(out, summary, cfg)
        del summary
        gc.collect()
        rss.append(rss_bytes())
    print(f"\nsoak: {len(wall)} runs, {sum(wall):.1f} s in all, {max(wall):.1f} s the slowest")
    if rss[0] is None:
        pytest.skip("no /proc/self/statm: memory not checked")
    baseline = rss[WARM_UP - 1]
    print("soak: RSS after each run (MiB):", [round(r / 2**20) for r in rss])
    assert max(rss[WARM_UP:]) - baseline < GROWTH_LIMIT, "memory grows from run to run"
    # No steady climb either: the later half no higher, on average, than a few MiB over the first.
    later, earlier = np.mean(rss[-5:]), np.mean(rss[WARM_UP : WARM_UP + 5])
    assert later - earlier < GROWTH_LIMIT / 4
