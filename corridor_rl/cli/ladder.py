"""`corridor-rl ladder DIR`: the value ladder (docs/design.md §7) of every HEDGER run under DIR.

Each completed HEDGER run, of every kind that declares a ladder (Q over (s, a), real actions,
afterstates, directions; with or without obstacles), gets its `ladder.csv` (Rungs 0-3: the
planner on Q*_ideal, the stored points with exact values, fitted Q or V iteration, the learned
values), made once and reused by a rerun with the same options (recorded beside it, in
ladder.json); a kind it cannot climb is named in one line. The table over seeds goes to stdout
and to DIR/ladder.csv. Runs go through joblib, on every core.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from corridor_rl.cli.args import fail, parse
from corridor_rl.cli.parser import command_parser
from corridor_rl.common.checks import one_line
from corridor_rl.common.signals import (
    EXIT_CODES,
    interruption,
    sigterm_raises,
    stop_joblib_workers,
)

LOKY_TRACKER_QUIET = "ignore::UserWarning:joblib.externals.loky.backend.resource_tracker"


def ladder_command(argv: list[str]) -> int:
    args = parse(command_parser("ladder"), argv)
    return args if isinstance(args, int) else run(args)


def run(args: argparse.Namespace) -> int:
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
    climbing = []
    for run_ in (r for r in runs if ld.can_climb(r)):
        try:
            an.check_agent_data(run_)  # plot reads hedger.npz only where it draws; so here
        except an.RunError as ex:
            print(f"corridor-rl: warning: {ex}; skipped", file=sys.stderr)
            continue
        climbing.append(run_)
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
    frames, whys = {}, []
    # loky's resource tracker, a process of its own, warns as it exits about the semaphores of
    # workers stopped mid-task: after an interruption, lines after the command's one line.
    # It takes its warning filters from this process's -W options when it starts.
    if LOKY_TRACKER_QUIET not in sys.warnoptions:
        sys.warnoptions.append(LOKY_TRACKER_QUIET)
    try:
        with sigterm_raises(then_ignored=True):
            work = Parallel(n_jobs=args.jobs, return_as="generator")(
                delayed(ld.ladder_of_run)(r, args.episodes, r.path in fqi_runs, args.fresh)
                for r in climbing
            )
            for run_, (frame, why) in zip(climbing, work, strict=True):
                frames[run_.path] = frame
                whys.append(why)
                bar.update()
    except ld.LadderError as ex:  # a training set the ladder cannot read, in one line
        bar.close()
        return fail(str(ex))
    except BaseException as ex:
        name = interruption(ex)
        if name is None:
            raise
        bar.close()
        stop_joblib_workers()
        fail(
            f"ladder: interrupted by {name} after {len(frames)} of {len(climbing)} runs; each "
            "finished run keeps its ladder.csv, which a rerun with the same options reuses"
        )
        return EXIT_CODES[name]
    bar.close()
    if (line := ld.reuse_line(whys)) is not None:
        print(f"corridor-rl: {line}", file=sys.stderr)
    summary = ld.summarize_ladder(groups, frames)
    out = Path(args.dir) / "ladder.csv" if Path(args.dir).is_dir() else None
    try:
        if out is not None and not (out.parent / "summary.json").exists():
            summary.to_csv(out, index=False)  # a sweep's summary; a single run keeps its own
    except OSError as ex:
        return fail(f"{out}: cannot write ({one_line(ex)})")
    print(ld.markdown_ladder(summary))
    return 0
