"""One `corridor-rl tune` command: open (or resume) the study, run the workers with a bar over
trials, then write tune.out's files from the whole study."""

from __future__ import annotations

import contextlib
import time

from corridor_rl.run.tune.config import Search
from corridor_rl.run.tune.output import write_outputs
from corridor_rl.run.tune.study import (
    FINISHED,
    load,
    open_study,
    repeating,
    run_workers,
    submit_workers,
)


@contextlib.contextmanager
def progress_bar(search: Search):
    """A bar over the study's finished trials (every worker's, read from the storage)."""
    from tqdm import tqdm

    study, total = load(search), search.settings.trials
    done = lambda: min(len(study.get_trials(deepcopy=False, states=FINISHED)), total)  # noqa: E731
    with tqdm(total=total, initial=done(), desc="tune", unit="trial") as bar:
        with repeating(lambda: bar.update(done() - bar.n), 2.0):
            yield
        bar.update(done() - bar.n)


def run_search(search: Search, command: str) -> dict:
    """The study to its tune.trials, then its files; returns counts, the best trial, what was
    written, how many trials this command ran and its wall time."""
    start = time.monotonic()
    open_study(search)  # every refusal happens here, before a trial runs
    try:
        with progress_bar(search) if search.settings.progress else contextlib.nullcontext():
            ran = submit_workers(search) if search.settings.submit.jobs else run_workers(search)
    finally:
        # Also after an interruption: the files then show the study as far as it got.
        result = write_outputs(search, load(search), command)
    return {**result, "ran": ran, "wall_s": time.monotonic() - start}
