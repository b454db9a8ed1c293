"""`corridor-rl plot DIR`: Figure 4, Figure 5, the Q-value map and summary.csv from finished runs.

Problems with the input end in one line on stderr and exit code 2; a bad run among good ones is
skipped with a one-line warning. Nothing is written outside --out, and --out holds only what
this plot made of plot's own files (`stale_files`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from corridor_rl.cli.args import fail, parse
from corridor_rl.cli.parser import FORMATS, command_parser
from corridor_rl.common.checks import one_line

FIGURES = ("steps_to_goal", "paths", "q_map")
TABLES = ("summary.csv", "improvement.csv")


def plot_command(argv: list[str]) -> int:
    args = parse(command_parser("plot"), argv)
    return args if isinstance(args, int) else run(args)


def run(args: argparse.Namespace) -> int:
    """Ctrl-C or SIGTERM end it in one line through cli/main.run_command (plot computes in this
    one process: no worker to stop)."""
    from corridor_rl.report.analysis import PlotError

    try:
        written, table = make_plots(args.dir, args.out, args.format, x=args.x)
    except PlotError as ex:
        return fail(str(ex))
    print(table)  # `corridor-rl plot DIR | head`: cli/main.main ends it quietly
    print(f"\nwrote {', '.join(str(p) for p in written)}")
    return 0


def make_plots(root: Path, out: Path | None, fmt: str, x: str = "round") -> tuple[list[Path], str]:
    """Everything `corridor-rl plot` draws; returns the files written and the Markdown table.

    A folder of several sweeps gets Figure 4 as one panel per sweep, its groups named among
    that sweep's (a layout that stays legible at 30 groups); Figure 5 and the Q map show one
    run, as for a single sweep; summary.csv and the table cover every group, improvement.csv
    the pairs within each sweep. Everything is read and drawn before anything is written, so
    bad input leaves nothing behind."""
    from corridor_rl.report import analysis as an
    from corridor_rl.report import figures as pl

    runs, warnings = an.load_runs(root)
    groups, duplicate_warnings = an.group_by_sweep(runs, root)
    for message in warnings + duplicate_warnings:
        warn(message)
    out = Path(root) / "plots" if out is None else Path(out)
    if out.exists() and not out.is_dir():
        raise an.PlotError(f"{out}: exists and is not a directory (--out)")
    sweeps: dict[str, list] = {}
    for group in groups:
        sweeps.setdefault(group.sweep, []).append(group)
    if len(sweeps) == 1:
        figures = {"steps_to_goal": steps_to_goal(groups, x).figure}
    else:
        fig = pl.panels(len(sweeps))
        for ax, (sweep, members) in zip(fig.axes, sweeps.items(), strict=False):
            steps_to_goal(members, x, ax=ax, title=f": {sweep}")
        figures = {"steps_to_goal": fig}
    figures.update(run_figures(groups))
    summary = an.summarize(groups)
    pairs = [an.improvements(members) for members in sweeps.values() if len(members) > 1]

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as ex:
        raise an.PlotError(f"{out}: cannot create the output directory ({one_line(ex)})") from None
    written = []
    try:
        for name, fig in figures.items():
            written.append(pl.save(fig, out / f"{name}.{fmt}"))
        summary.to_csv(out / "summary.csv", index=False)
        written.append(out / "summary.csv")
        if pairs:
            improvement = pairs[0] if len(pairs) == 1 else pd_concat(pairs)
            improvement.to_csv(out / "improvement.csv", index=False)
            written.append(out / "improvement.csv")
        for path in stale_files(out, written):
            path.unlink()
    except OSError as ex:
        raise an.PlotError(f"{out}: cannot write ({one_line(ex)})") from None
    return written, an.markdown_table(summary)


def stale_files(out: Path, written: list[Path]) -> list[Path]:
    """Files of plot's own names in `out` that this plot did not write (an earlier plot's
    improvement.csv, Q map or other format), which would describe other runs; nothing else."""
    own = [out / f"{name}.{fmt}" for name in FIGURES for fmt in FORMATS] + [out / t for t in TABLES]
    return [path for path in own if path not in written and path.is_file()]


def pd_concat(frames):
    import pandas as pd

    return pd.concat(frames, ignore_index=True)


def steps_to_goal(groups, x: str, ax=None, title: str = ""):
    """Figure 4 over `groups` (one sweep's), each line named as in its sweep."""
    from corridor_rl.report import analysis as an
    from corridor_rl.report import figures as pl

    curves = {g.local or g.label: an.learning_curve(g, x) for g in groups}
    return pl.plot_steps_to_goal(
        curves,
        optimal_steps=[g.optimal_steps for g in groups],
        phase_switch=phase_two_starts(groups, x),
        cutoff=[g.config.env.max_steps for g in groups],
        episodes=groups[0].config.eval.episodes
        if len({g.config.eval.episodes for g in groups}) == 1
        else None,
        ax=ax,
        x=x,
        title=title,
    )


def phase_two_starts(groups, x: str):
    """Where Figure 4 marks phase two's start: after the last round of phase one or, against
    env_steps, at each group's mean over seeds of the steps taken by then (the x at which its
    curve's point of that round stands)."""
    from corridor_rl.report import analysis as an

    phased = [g for g in groups if g.config.schedule.phase2_rounds]
    if x == "round":
        return [g.config.schedule.phase1_rounds for g in phased]
    starts = {}
    for g in phased:
        steps = [an.env_steps_after(run, g.config.schedule.phase1_rounds) for run in g.runs]
        steps = [s for s in steps if s is not None]  # None: a run that stopped in phase one
        if steps:
            starts[g.local or g.label] = sum(steps) / len(steps)
    return starts


def run_figures(groups) -> dict:
    """Figure 5 (the first group's lowest seed) and the Q map (the first HEDGER group's; none,
    and a line why, without one): the only runs whose paths.csv and hedger.npz are read."""
    from corridor_rl.report import analysis as an
    from corridor_rl.report import figures as pl

    def who(group) -> str:
        return f"seed {group.runs[0].seed}" + (
            f", {group.label}" if group.label != "default" else ""
        )

    representative = groups[0].runs[0]
    env = representative.config.env
    paths = an.load_paths(representative)
    title = pl.wrap_title(f"Evaluation paths early and late ({who(groups[0])})")
    figures = {"paths": pl.plot_paths_early_late(paths, representative.eval, env, title)[0].figure}
    learners = [g for g in groups if g.config.agent.name == "hedger"]
    if learners:
        an.check_agent_data(learners[0].runs[0])
        qmap = an.q_map(learners[0].runs[0])
        title = pl.wrap_title(f"Learned value at the end of training ({who(learners[0])})")
        figures["q_map"] = pl.plot_q_map(qmap, learners[0].config.env, title=title).figure
    else:  # a controller learns no value; tabular's table is not mapped
        agents = ", ".join(sorted({g.config.agent.name for g in groups}))
        why = f"it maps HEDGER's learned values, and no group here is agent=hedger (agent={agents})"
        warn(f"no Q map: {why}")
    return figures


def warn(message: str) -> None:
    print(f"corridor-rl: warning: {message}", file=sys.stderr)
