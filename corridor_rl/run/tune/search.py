"""One `corridor-rl tune` command: open (or resume) the study, run the workers with a bar over
trials, then write tune.out's files from the whole study."""

from __future__ import annotations

import contextlib
import threading
import time

from corridor_rl.run.tune.config import Search
from corridor_rl.run.tune.output import write_outputs
from corridor_rl.run.tune.study import FINISHED, load, open_study, run_workers, submit_workers


@contextlib.contextmanager
def progress_bar(search: Search, show: bool):
    """A bar over the study's finished trials (every worker's, read from the storage)."""
    stop = threading.Event()

    def poll() -> None:
        from tqdm import tqdm

        study = load(search)
        done = lambda: len(study.get_trials(deepcopy=False, states=FINISHED))  # noqa: E731
        with tqdm(total=search.settings.trials, initial=done(), desc="tune", unit="trial") as bar:
            while not stop.wait(2.0):
                bar.update(min(done(), bar.total) - bar.n)
            bar.update(min(done(), bar.total) - bar.n)

    thread = threading.Thread(target=poll, daemon=True)
    if show:
        thread.start()
    try:
        yield
    finally:
        stop.set()
        if show:
            thread.join()


def run_search(search: Search, command: str) -> dict:
    """The study to its tune.trials, then its files; returns counts, the best trial, what was
    written, how many trials this command ran and its wall time."""
    start = time.monotonic()
    open_study(search)  # every refusal happens here, before a trial runs
    try:
        with progress_bar(search, search.settings.progress):
            ran = submit_workers(search) if search.settings.submit.jobs else run_workers(search)
    finally:
        # Also after an interruption: the files then show the study as far as it got.
        result = write_outputs(search, load(search), command)
    result["ran"] = ran
    result["wall_s"] = time.monotonic() - start
    return result
