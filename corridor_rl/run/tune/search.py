"""One `corridor-rl tune` command: open (or resume) the study, run the workers with a bar over
trials, then write tune.out's files from the whole study."""

from __future__ import annotations

import threading
import time

from corridor_rl.run.tune.config import Search
from corridor_rl.run.tune.output import write_outputs
from corridor_rl.run.tune.study import (
    finished_states,
    load,
    open_study,
    run_workers,
    submit_workers,
)


class ProgressBar:
    """A bar over the study's finished trials (every worker's, read from the storage)."""

    def __init__(self, search: Search, show: bool):
        self.search, self.show = search, show
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.poll, daemon=True)

    def poll(self) -> None:
        from tqdm import tqdm

        study = load(self.search)
        done = lambda: len(study.get_trials(deepcopy=False, states=finished_states()))  # noqa: E731
        bar = tqdm(total=self.search.settings.trials, initial=done(), desc="tune", unit="trial")
        while not self.stop.wait(2.0):
            bar.update(min(done(), bar.total) - bar.n)
        bar.update(min(done(), bar.total) - bar.n)
        bar.close()

    def __enter__(self):
        if self.show:
            self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        if self.show:
            self.thread.join()


def run_search(search: Search, command: str) -> dict:
    """The study to its tune.trials, then its files; returns counts, the best trial, what was
    written, how many trials this command ran and its wall time."""
    start = time.monotonic()
    open_study(search)  # every refusal happens here, before a trial runs
    try:
        with ProgressBar(search, search.settings.progress):
            ran = submit_workers(search) if search.settings.submit.jobs else run_workers(search)
    finally:
        # Also after an interruption: the files then show the study as far as it got.
        result = write_outputs(search, load(search), command)
    result["ran"] = ran
    result["wall_s"] = time.monotonic() - start
    return result
