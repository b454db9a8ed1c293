"""Running the study's sweeps and ladders, a few at a time (the first half of scripts/study.py).

The study's sweeps differ a lot in cost (a whole tabular sweep costs less than one best_scratch
run), and each sweep's own process spends time on its own: before any job starts it composes
every job's config twice (our Preflight, then Hydra's own check), and it plots at the end. Run
one sweep at a time on every core, and a core idles through those parts, and while a sweep's
last long run finishes: the obstacle sweep waits minutes on one run stuck behind a gate. So
the study runs `lanes` sweeps at once, each with cores // lanes joblib workers. A sweep's
ladder follows it in its lane. A lane that comes free takes the next sweep in the order given
(study.yaml lists the costliest first). The runs are the same; only who runs them when differs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "corridor_rl.cli.main"]
HYDRA = threading.Lock()  # Hydra's global state takes one composition at a time


def composed(name: str):
    """The config `+sweep=NAME` composes to, Hydra's part included (conf/sweep/NAME.yaml with
    its defaults)."""
    from hydra import compose, initialize_config_dir

    from corridor_rl.run.config import register_configs

    register_configs()
    with HYDRA, initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        return compose("config", [f"+sweep={name}"], return_hydra_config=True)


def job_count(name: str) -> int:
    """How many runs the sweep has: the product of its sweeper parameters' lengths."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params = composed(name).hydra.sweeper.params
    overrides = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    count = 1
    for override in overrides:
        count *= len(list(override.sweep_iterator())) if override.is_sweep_override() else 1
    return count


class Stopped(Exception):
    """A lane asked to start a command after the study stopped (another lane failed)."""


class Lanes:
    """Runs the study's commands on `count` lanes, each command's joblib part on `jobs` cores:
    each command's output to its log, a progress bar per lane, every command stopped when one
    fails or the study is interrupted."""

    def __init__(self, count: int, cores: int | None = None):
        self.count = count
        self.jobs = max(1, (cores or os.cpu_count() or 1) // count)
        self.free_rows = list(range(count, 0, -1))  # a bar's row under the study's own bar
        self.running: set[subprocess.Popen] = set()
        self.lock = threading.Lock()
        self.stopped = False

    def run(self, command: list[str], log: Path, bar=None, mode: str = "w") -> int:
        """Run `command` with its output to `log` (opened in `mode`); `bar` (name, total,
        done()) shows its progress, polled every 5 s. Returns its exit code."""
        with self.lock:
            if self.stopped:
                raise Stopped(command)
            row = self.free_rows.pop()
            out = open(log, mode)
            job = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
            self.running.add(job)
        name, total, done = bar or (None, 0, lambda: 0)
        progress = tqdm(total=total, initial=done(), desc=name, unit="run", leave=False,
                        position=row, disable=bar is None)  # fmt: skip
        try:
            while True:
                try:
                    return job.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    progress.update(done() - progress.n)
        finally:
            progress.close()
            out.close()
            with self.lock:
                self.running.discard(job)
                self.free_rows.append(row)

    def stop(self) -> None:
        """Stop every running command (SIGTERM: each keeps its completed runs) and start no
        more."""
        with self.lock:
            self.stopped = True
            for job in self.running:
                job.terminate()

    def each(self, chains: list, step, desc: str) -> None:
        """Run `step(item)` for each item of each chain, a chain's items in order on one lane,
        the chains taken in order by whichever lane is free; the first error stops the rest
        and is raised here."""
        with (  # the lanes' bars closed before the study's: else they were left on screen
            tqdm(total=sum(map(len, chains)), desc=desc, unit="step", position=0) as bar,
            ThreadPoolExecutor(self.count) as pool,
        ):

            def chain(items: list) -> None:
                for item in items:
                    step(item)
                    bar.update()

            futures = [pool.submit(chain, items) for items in chains]
            try:
                done, _ = wait(futures, return_when=FIRST_EXCEPTION)
                for future in done:
                    future.result()
            except BaseException:
                self.stop()
                for future in futures:
                    future.cancel()  # the chains no lane has started
                raise


def check(code: int, what: str, log: Path) -> None:
    """Stop the study at a failed command, with its log's last line."""
    if code != 0:
        tail = log.read_text().strip().splitlines()[-1:]
        raise SystemExit(f"study: {what}: {tail[0] if tail else ''} ({log})")


def run_sweep(lanes: Lanes, name: str, runs: Path, figures: Path, extra: list[str]) -> float:
    """Run the sweep into runs/NAME (its completed runs kept), then plot it into figures/NAME;
    returns the wall time in seconds."""
    start = time.perf_counter()
    out = runs / name
    out.mkdir(parents=True, exist_ok=True)
    log = runs / f"{name}.log"
    train = [*CLI, "train", f"+sweep={name}", f"hydra.sweep.dir={out}", "hydra/launcher=joblib",
             f"hydra.launcher.n_jobs={lanes.jobs}", "progress=false", "resume=true",
             *extra]  # fmt: skip
    bar = (name, job_count(name), lambda: sum(1 for _ in out.glob("*/summary.json")))
    plot = [*CLI, "plot", str(out), "--out", str(figures / name)]
    code = lanes.run(train, log, bar) or lanes.run(plot, log, mode="a")
    check(code, f"{name} failed ({code})", log)
    return time.perf_counter() - start


def run_ladder(lanes: Lanes, name: str, runs: Path, fqi_seeds: int) -> float:
    """`corridor-rl ladder` over a sweep's runs (each run's ladder.csv is made once)."""
    start = time.perf_counter()
    log = runs / f"ladder-{name}.log"
    command = [*CLI, "ladder", str(runs / name), "--fqi-seeds", str(fqi_seeds),
               "--jobs", str(lanes.jobs)]  # fmt: skip
    check(lanes.run(command, log), f"ladder of {name} failed", log)
    return time.perf_counter() - start
