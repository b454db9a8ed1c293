"""What `corridor-rl train` says when it ends: one line for a run, a table for a sweep.

A Hydra callback (conf/config.yaml), so it sees every launcher's jobs: after a single run, its
final steps to goal (× optimum), where it is and the command that draws it; after a sweep, the
table that `corridor-rl plot` would show over the sweep's runs. `progress=false` keeps it quiet,
for scripts. Printed to stdout, where Hydra's own job lines go.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig


def _quiet(config: DictConfig) -> bool:
    return not bool(config.get("progress", True))


def run_line(summary: dict, run_dir: Path) -> str:
    steps, optimum = summary["final_steps"], summary["optimal_steps"]
    return (
        f"corridor-rl: final steps to goal {steps:.1f} ({steps / optimum:.2f}× the optimum "
        f"{optimum:g}); run in {run_dir}; draw it with: corridor-rl plot {run_dir}"
    )


def sweep_report(sweep_dir: Path) -> str:
    """The Markdown table of `corridor-rl plot` over the sweep's completed runs."""
    from corridor_rl.report import analysis as an

    runs, _ = an.load_runs(sweep_dir)
    groups, _ = an.group_runs(runs)
    table = an.markdown_table(an.summarize(groups))
    return f"{table}\ncorridor-rl: {len(runs)} runs in {sweep_dir}; draw them with: " + (
        f"corridor-rl plot {sweep_dir}"
    )


class ClosingReport(Callback):
    def on_run_end(self, config: DictConfig, job_return=None, **kwargs) -> None:
        if _quiet(config) or job_return is None:
            return
        try:
            summary = job_return.return_value
        except BaseException:  # the run failed: its own error is what the user sees
            return
        if isinstance(summary, dict) and "final_steps" in summary:
            try:
                print(run_line(summary, Path(str(config.hydra.run.dir))), flush=True)
            except BrokenPipeError:  # `train ... | true`: Hydra would warn of it
                from corridor_rl.cli.main import silenced_if_reader_left

                if not silenced_if_reader_left():
                    raise

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        if _quiet(config):
            return
        from corridor_rl.report.analysis import PlotError

        sweep_dir = Path(str(config.hydra.sweep.dir))
        try:
            print(sweep_report(sweep_dir), flush=True)
        except PlotError as ex:  # e.g. no job completed: say so, the jobs' errors came first
            print(f"corridor-rl: no table for {sweep_dir}: {ex}", file=sys.stderr, flush=True)
