"""`corridor-rl ladder DIR`: the value ladder (docs/design.md §7) of every HEDGER run under DIR.

Each completed HEDGER run, of every kind (Q over (s, a), real actions, afterstates, directions;
with or without obstacles), gets its `ladder.csv` (Rungs 0-3: the planner on Q*_ideal, the
stored points with exact values, fitted Q or V iteration, the learned values), made once and
reused; the table over seeds goes to stdout and to DIR/ladder.csv. Runs go through joblib, on
every core. A HEDGER run of a kind without rungs is skipped with a warning.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from corridor_rl.cli.args import Parser, fail, parse
from corridor_rl.common.checks import one_line


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="corridor-rl ladder",
        label="ladder",
        description="Where the steps are lost: Rungs 0-3 of every completed HEDGER run under "
        "DIR (every kind, with or without obstacles), each evaluated like the learner.",
    )
    parser.add_argument("dir", metavar="DIR", type=Path, help="a run, a sweep, or outputs/")
    parser.add_argument("--episodes", type=int, default=30, help="evaluation episodes per rung")
    parser.add_argument(
        "--fqi-seeds",
        type=int,
        default=None,
        metavar="N",
        help="Rung 2 (fitted Q or V iteration, the slow rung) on the N lowest seeds of each group "
        "only (default: every seed; 0: none)",
    )
    parser.add_argument("--fresh", action="store_true", help="remake every run's ladder.csv")
    parser.add_argument("--jobs", type=int, default=-1, help="parallel runs (joblib; -1: all)")
    return parser


def ladder_command(argv: list[str]) -> int:
    args = parse(build_parser(), argv)
    if isinstance(args, int):
        return args
    if args.episodes < 1:
        return fail(f"ladder: --episodes={args.episodes}: must be >= 1")
    from joblib import Parallel, delayed
    from tqdm import tqdm

    from corridor_rl.report import analysis as an
    from corridor_rl.report import ladder as ld

    try:
        runs, warnings = an.load_runs(args.dir)
        groups, more = an.group_runs(runs)
    except an.PlotError as ex:
        return fail(str(ex))
    for message in warnings + more:
        print(f"corridor-rl: warning: {message}", file=sys.stderr)
    climbing = [r for r in runs if ld.can_climb(r)]
    fqi_runs = set()
    for group in groups:
        seeds = [r for r in group.runs if ld.can_climb(r)]
        fqi_runs |= {
            r.path for r in seeds[: len(seeds) if args.fqi_seeds is None else args.fqi_seeds]
        }
    refused = sorted({ld.no_ladder(r) for r in runs} - {None})
    if not climbing:
        if refused:
            return fail(f"{args.dir}: {'; '.join(refused)}")
        return fail(f"{args.dir}: no completed HEDGER run to climb")
    for message in refused:  # a mixed directory: the runs of the kinds it can climb
        print(f"corridor-rl: warning: {message}: its runs are left out", file=sys.stderr)
    bar = tqdm(total=len(climbing), desc="ladder", unit="run", disable=not sys.stderr.isatty())
    work = Parallel(n_jobs=args.jobs, return_as="generator")(
        delayed(ld.ladder_of_run)(r, args.episodes, r.path in fqi_runs, args.fresh)
        for r in climbing
    )
    frames = {}
    try:
        for run, frame in zip(climbing, work, strict=True):
            frames[run.path] = frame
            bar.update()
    except ld.LadderError as ex:
        return fail(str(ex))
    finally:
        bar.close()
    summary = ld.summarize_ladder(groups, frames)
    out = Path(args.dir) / "ladder.csv" if Path(args.dir).is_dir() else None
    try:
        if out is not None and not (out.parent / "summary.json").exists():
            summary.to_csv(out, index=False)  # a sweep's summary; a single run keeps its own
    except OSError as ex:
        return fail(f"{out}: cannot write ({one_line(ex)})")
    print(ld.markdown_ladder(summary))
    return 0
