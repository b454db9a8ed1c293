"""`corridor-rl plot DIR`: Figure 4, Figure 5, the Q-value map and summary.csv from finished runs.

Problems with the input end in one line on stderr and exit code 2; a bad run among good ones is
skipped with a one-line warning. Nothing is written outside --out.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from corridor_rl.cli.args import fail, parse
from corridor_rl.cli.parser import command_parser
from corridor_rl.common.checks import one_line


def plot_command(argv: list[str]) -> int:
    args = parse(command_parser("plot"), argv)
    return args if isinstance(args, int) else run(args)


def run(args: argparse.Namespace) -> int:
    from corridor_rl.report.analysis import PlotError

    try:
        written, table = make_plots(args.dir, args.out, args.format, x=args.x)
    except PlotError as ex:
        return fail(str(ex))
    try:
        print(table)
        print(f"\nwrote {', '.join(str(p) for p in written)}")
        sys.stdout.flush()
    except BrokenPipeError:  # `corridor-rl plot DIR | head`: the reader left, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def make_plots(root: Path, out: Path | None, fmt: str, x: str = "round") -> tuple[list[Path], str]:
    """Everything `corridor-rl plot` draws; returns the files written and the Markdown table."""
    from corridor_rl.report import analysis as an

    runs, warnings = an.load_runs(root)
    groups, duplicate_warnings = an.group_runs(runs)
    for message in warnings + duplicate_warnings:
        warn(message)
    out = Path(root) / "plots" if out is None else Path(out)
    if out.exists() and not out.is_dir():
        raise an.PlotError(f"{out}: exists and is not a directory (--out)")
    representative = groups[0].runs[0]  # the lowest seed of the first group
    paths = an.load_paths(representative)
    # The Q map needs HEDGER's training set: the lowest seed of the first HEDGER group, if any.
    learners = [g.runs[0] for g in groups if g.config.agent.name == "hedger"]
    qmap_run = learners[0] if learners else None
    qmap = an.q_map(qmap_run) if qmap_run is not None else None
    summary = an.summarize(groups)
    curves = {g.label: an.learning_curve(g) for g in groups}

    from corridor_rl.report import figures as pl

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as ex:
        raise an.PlotError(f"{out}: cannot create the output directory ({one_line(ex)})") from None

    env = representative.config.env
    who = f"seed {representative.seed}" + (
        f", {groups[0].label}" if groups[0].label != "default" else ""
    )
    ax = pl.plot_steps_to_goal(
        curves,
        optimal_steps=[g.optimal_steps for g in groups],
        phase_switch=[
            g.config.schedule.phase1_rounds for g in groups if g.config.schedule.phase2_rounds
        ],
        cutoff=max(g.config.env.max_steps for g in groups),
        episodes=groups[0].config.eval.episodes
        if len({g.config.eval.episodes for g in groups}) == 1
        else None,
    )
    figures = {"steps_to_goal": ax.figure}
    axes = pl.plot_paths_early_late(
        paths, representative.eval, env, title=f"Evaluation paths early and late ({who})"
    )
    figures["paths"] = axes[0].figure
    if qmap is not None:
        label = groups[[g.runs[0] for g in groups].index(qmap_run)].label
        qwho = f"seed {qmap_run.seed}" + (f", {label}" if label != "default" else "")
        ax = pl.plot_q_map(qmap, env, title=f"Learned value at the end of training ({qwho})")
        figures["q_map"] = ax.figure

    written = []
    try:
        for name, fig in figures.items():
            written.append(pl.save(fig, out / f"{name}.{fmt}"))
        summary.to_csv(out / "summary.csv", index=False)
        written.append(out / "summary.csv")
        if len(groups) > 1:
            an.improvements(groups).to_csv(out / "improvement.csv", index=False)
            written.append(out / "improvement.csv")
    except OSError as ex:
        raise an.PlotError(f"{out}: cannot write ({one_line(ex)})") from None
    return written, an.markdown_table(summary)


def warn(message: str) -> None:
    print(f"corridor-rl: warning: {message}", file=sys.stderr)
