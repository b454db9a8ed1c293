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
    """Everything `corridor-rl plot` draws; returns the files written and the Markdown table.

    A folder of several sweeps gets a set of figures per sweep, in OUT/SWEEP/, its groups
    named among that sweep's; summary.csv and the table cover every group. Everything is read
    and drawn before anything is written, so bad input leaves nothing behind."""
    from corridor_rl.report import analysis as an

    runs, warnings = an.load_runs(root)
    groups, duplicate_warnings = an.group_by_sweep(runs, root)
    for message in warnings + duplicate_warnings:
        warn(message)
    out = Path(root) / "plots" if out is None else Path(out)
    if out.exists() and not out.is_dir():
        raise an.PlotError(f"{out}: exists and is not a directory (--out)")
    sweeps = sorted({g.sweep for g in groups})
    if len(sweeps) == 1:
        sets = [(out, groups)]
    else:
        sets = [(out / (s or "runs"), [g for g in groups if g.sweep == s]) for s in sweeps]
    drawn = [(folder, members, figures_of(members, x)) for folder, members in sets]
    summary = an.summarize(groups)
    from corridor_rl.report import figures as pl

    written = []
    try:
        for folder, members, figures in drawn:
            folder.mkdir(parents=True, exist_ok=True)
            for name, fig in figures.items():
                written.append(pl.save(fig, folder / f"{name}.{fmt}"))
            if len(members) > 1:
                an.improvements(members).to_csv(folder / "improvement.csv", index=False)
                written.append(folder / "improvement.csv")
        summary.to_csv(out / "summary.csv", index=False)
        written.append(out / "summary.csv")
    except OSError as ex:
        raise an.PlotError(f"{out}: cannot write ({one_line(ex)})") from None
    return written, an.markdown_table(summary)


def figures_of(groups, x: str) -> dict:
    """Figure 4, Figure 5 and the Q map of one sweep's groups (named as in that sweep)."""
    from corridor_rl.report import analysis as an
    from corridor_rl.report import figures as pl

    named = {g.local or g.label: g for g in groups}
    representative = groups[0].runs[0]  # the lowest seed of the first group
    paths = an.load_paths(representative)
    # The Q map needs HEDGER's training set: the lowest seed of the first HEDGER group, if any.
    learners = [g for g in groups if g.config.agent.name == "hedger"]
    qmap_group = learners[0] if learners else None
    qmap = None
    if qmap_group is not None:
        an.check_agent_data(qmap_group.runs[0])
        qmap = an.q_map(qmap_group.runs[0])
    curves = {name: an.learning_curve(g, x) for name, g in named.items()}
    where = f" ({groups[0].sweep})" if groups[0].sweep else ""

    def who(group) -> str:
        name = group.local or group.label
        return f"seed {group.runs[0].seed}" + (f", {name}" if name != "default" else "")

    env = representative.config.env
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
        x=x,
        title=where,
    )
    figures = {"steps_to_goal": ax.figure}
    axes = pl.plot_paths_early_late(
        paths,
        representative.eval,
        env,
        title=pl.wrap_title(f"Evaluation paths early and late{where} ({who(groups[0])})"),
    )
    figures["paths"] = axes[0].figure
    if qmap is not None:
        title = f"Learned value at the end of training{where} ({who(qmap_group)})"
        ax = pl.plot_q_map(qmap, env, title=pl.wrap_title(title))
        figures["q_map"] = ax.figure
    return figures


def warn(message: str) -> None:
    print(f"corridor-rl: warning: {message}", file=sys.stderr)
