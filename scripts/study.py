"""`make study`: does the report's conclusion hold, and how close to the optimum can HEDGER get?

Runs every sweep of the study (scripts/study.yaml lists them; their settings are
conf/sweep/*.yaml) through Hydra's joblib launcher, two at a time on half the cores each
(scripts/study_runs.py says why), draws each with `corridor-rl plot`, and writes docs/study.md
from the template scripts/study.md.j2: one section per claim, its tables and numbers from the
runs by corridor_rl/report/ (sections.py, peers.py, tables.py), its figures and the commands
behind them. Runs already complete with the same config are kept (resume=true), so a second
`make study` only redraws; `--fresh` starts from nothing.

    .venv/bin/python scripts/study.py [--fresh] [--only NAME ...]
    .venv/bin/python scripts/study.py --only peers  # `make study-peers`: the peers' section
    .venv/bin/python scripts/study.py --report-only --runs R --docs D  # from runs there are
"""

from __future__ import annotations

import argparse
import json
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import jinja2
import pandas as pd
import yaml
from study_runs import (  # scripts/, beside this file
    Lanes,
    composed,
    job_count,
    run_ladder,
    run_sweep,
)

from corridor_rl.common.signals import EXIT_CODES, interruption, sigterm_raises
from corridor_rl.report import analysis as an
from corridor_rl.report import headline as hl
from corridor_rl.report import ladder as ld
from corridor_rl.report import peers as pr
from corridor_rl.report import sections as sc
from corridor_rl.report import tables as tb
from corridor_rl.sim.env import CorridorEnv, optimal_steps

ROOT = Path(__file__).resolve().parent.parent
STUDY = yaml.safe_load((ROOT / "scripts" / "study.yaml").read_text())
PEERS_START, PEERS_END = "<!-- study:peers -->", "<!-- /study:peers -->"
HEADLINE_START, HEADLINE_END = "<!-- study:headline -->", "<!-- /study:headline -->"
HEADLINE = "## Headline\n\n"  # the page's headline table follows this
TABLES_START, TABLES_END = "<!-- study:peers-tables -->", "<!-- /study:peers-tables -->"


@dataclass(frozen=True)
class Places:
    """Where the runs are and the report goes (the defaults, or a scratch place for a check)."""

    runs: Path
    docs: Path

    @property
    def figures(self) -> Path:
        return self.docs / "study"

    @property
    def report(self) -> Path:
        return self.docs / "study.md"

    @property
    def is_the_project(self) -> bool:  # only the project's own study.md updates README
        return self.report == ROOT / "docs" / "study.md"


# -- the words ------------------------------------------------------------------------------
def fmt(value, spec: str = "") -> str:
    """A number in a format spec ('.2f', ',', '.0%'); '–' for a missing one."""
    if value is None or (isinstance(value, float) and value != value):
        return "–"
    return format(value, spec)


TEMPLATE = jinja2.Environment(
    loader=jinja2.FileSystemLoader(ROOT / "scripts"),
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
)
WORDS_FOR = "zero one two three four five six seven eight nine ten eleven twelve".split()
TEMPLATE.filters.update(
    fmt=fmt,
    bullets=lambda lines: "\n".join(f"- {x}" for x in lines),
    spelled=lambda n: WORDS_FOR[n] if 0 <= n < len(WORDS_FOR) else f"{n:,}",  # "ten rounds"
)
WORDS = TEMPLATE.get_template("study.md.j2").module


def common(places: Places) -> dict:
    """What every section's words may use: the commands, and each section's title."""
    names = [*STUDY["sweeps"], *STUDY["peers"]]
    lab = STUDY["lab"]
    return {
        "cmd": {n: STUDY["command"].format(name=n) for n in names},
        "plot": {n: STUDY["plot"].format(name=n) for n in names},
        "tune": STUDY["tune"],
        "fqi_seeds": STUDY["ladder_fqi_seeds"],
        "ladder": {"tol": ld.FQI_TOL, "sweeps": ld.FQI_SWEEPS, "episodes": ld.EPISODES},
        "searches": [search_files(n, cmd, places) for n, cmd in STUDY["searches"].items()],
        "lab_command": lab["command"],
        "lab_commit": lab["commit"],
        "start": PEERS_START,
        "end": PEERS_END,
    }


SEARCH_FILES = ("trials.csv", "runs.csv", "best.yaml", "optimization_history.png")


def kept_search(name: str, places: Places) -> Path:
    """Where a search's files are kept beside the study: those of outputs/tune/NAME (what
    `corridor-rl tune` wrote) when they are there, or as the last study kept them."""
    found = ROOT / "outputs" / "tune" / name
    kept = places.figures / ("tuning" if name == "default" else f"tuning_{name}")
    if (found / "trials.csv").is_file():
        kept.mkdir(parents=True, exist_ok=True)
        for file in SEARCH_FILES:
            if (found / file).is_file():
                shutil.copy(found / file, kept / file)
    return kept


def tuning_files(places: Places) -> tuple[pd.DataFrame | None, int | None]:
    """The default search's trials (behind conf/experiment/tuned.yaml) and how many runs it
    made."""
    kept = kept_search("default", places)
    if not (kept / "trials.csv").is_file():
        return None, None
    runs = kept / "runs.csv"
    return pd.read_csv(kept / "trials.csv"), (len(pd.read_csv(runs)) if runs.is_file() else None)


def search_files(name: str, command: str, places: Places) -> dict:
    """A best preset's search for the words: its command, trials and where they are kept."""
    kept = kept_search(name, places)
    if not (kept / "trials.csv").is_file():
        return {"command": command, "trials": None}
    trials = pd.read_csv(kept / "trials.csv")
    return {
        "command": command,
        "trials": len(trials),
        "pruned": int((trials["state"] == "PRUNED").sum()),
        "table": f"study/{kept.name}/trials.csv",
    }


def write_section(entry: dict, by: dict, places: Places, c: dict) -> str:
    """A section's words, or, when a sweep it needs has no completed run yet, a line saying so."""
    missing = [n for n in entry["needs"] if not by.get(n)]
    if missing:
        return WORDS.not_run(entry["title"], ", ".join(f"outputs/study/{n}" for n in missing))
    partial = {n: (sum(len(g.runs) for g in by[n]), job_count(n)) for n in entry["needs"]}
    partial = {n: done for n, done in partial.items() if done[0] < done[1]}
    if partial:  # still running: a section over some of its arms would compare the wrong ones
        return WORDS.partial_sweeps(entry["title"], partial)
    trials = tuning_files(places) if entry["macro"] == "tuned" else (None, None)
    numbers = sc.numbers(entry["macro"], by, ROOT, places.figures, STUDY["names"], trials)
    return getattr(WORDS, entry["macro"])(numbers, {**c, "title": entry["title"]})


def peer_section(by: dict, places: Places, c: dict, walls: dict) -> str:
    """docs/study.md §10, the peers, with HEDGER's arms beside them (the report's and the
    tuned sweeps at least)."""
    missing = [n for n in ("report", "tuned") if not by.get(n)]
    if missing:
        where = ", ".join(f"outputs/study/{n}" for n in missing)
        stub = WORDS.not_run(
            "10. Peers: Stable-Baselines3's DQN and SAC through the same experiment", where
        )
        return f"{PEERS_START}\n{stub}{PEERS_END}\n"
    arms = pr.hedger_arms(by, STUDY["peers_reference"])
    hedger, sweeps = {n: g for n, _, g in arms}, {n: s for n, s, _ in arms}
    peers = {n: by[n][0] for n in STUDY["peers"] if by.get(n)}
    against = pr.hedger_teacher(by.get("phases", []), by["report"][0])
    names = [n for n in [*STUDY["sweeps"], *STUDY["peers"]] if n in walls]
    timed = {n: f"{pr.duration(walls[n])} (timed from nothing{beside(walls, n)})" for n in names}
    s = pr.section(hedger, peers, places.figures, timed, against, sweeps)
    s["sched"] = {n: dict(composed(n).schedule) for n in STUDY["peers"]}
    s["hedger_seeds"] = [tb.seed_range(g) for g in list(hedger.values())[:2]]
    rows = [
        {"peer": STUDY["peers"][n], **r}
        for n in STUDY["peers"]
        for r in pr.incomplete_runs(places.runs / n)
    ]
    s["partial"] = WORDS.partial(rows).rstrip("\n")
    if places.is_the_project:
        between(
            ROOT / "docs" / "peers.md", TABLES_START, TABLES_END, f"{s['short']}\n\n{s['reach']}"
        )
    return WORDS.peers(s, c)


def headline(by: dict) -> str:
    rows, seeds = hl.rows(by, list(STUDY["peers"]))
    return WORDS.headline(rows, seeds).rstrip("\n")


def beside(walls: dict, key: str) -> str:
    """How a timed sweep or ladder ran: alone on every core, or beside others (lanes)."""
    lanes = walls.get("lanes", {}).get(key, 1)
    return f", {lanes} sweeps at a time" if lanes > 1 else ""


def timing(walls: dict, by: dict) -> str:
    """The header's line on time: the whole study's, when it ran from nothing, then each sweep's
    and ladder's, and how many ran at once (with two lanes, each on half the cores)."""
    study = {n: walls[n] for n in STUDY["sweeps"] if n in walls}
    ladders = {n[7:]: walls[n] for n in walls if n.startswith("ladder ")}
    keys = [*study, *(f"ladder {n}" for n in ladders)]
    lanes = {walls.get("lanes", {}).get(k, 1) for k in keys}
    alike = len(lanes) == 1  # then said once, not after each
    mark = (lambda key: "") if alike else (lambda key: beside(walls, key))
    text = f"{walls['study'] / 60:.1f} min from nothing; " if "study" in walls else ""
    if alike and lanes != {1}:
        text += f"{lanes.pop()} sweeps at a time, each on its share of the cores: "
    text += ", ".join(f"{n} {s / 60:.1f} min{mark(n)}" for n, s in study.items())
    text += ", each timed when it ran from nothing"
    untimed = [n for n in STUDY["sweeps"] if n not in walls and by.get(n)]
    if untimed:
        text += f" ({', '.join(untimed)}: run before it with the same commands, not timed)"
    if ladders:
        named = [f"{n} {s:.0f} s{mark(f'ladder {n}')}" for n, s in ladders.items()]
        text += f"; the ladders {', '.join(named)}, each timed when it ran from nothing"
    return text


def between(path: Path, start: str, end: str, block: str) -> None:
    """Put the block between its markers in a page, if they are there."""
    text = path.read_text()
    if start in text and end in text:
        before, rest = text.split(start, 1)
        path.write_text(f"{before}{start}\n{block}\n{end}{rest.split(end, 1)[1]}")


def update_readme(table: str, places: Places) -> None:
    """README's headline table, from the project's own study only."""
    if places.is_the_project:
        between(ROOT / "README.md", HEADLINE_START, HEADLINE_END, table)


def load_all(places: Places) -> dict:
    """Each sweep's groups of completed runs; none for a sweep with none yet."""
    by = {}
    for name in [*STUDY["sweeps"], *STUDY["peers"]]:
        try:
            by[name] = an.group_runs(an.load_runs(places.runs / name)[0])[0]
        except an.PlotError:
            by[name] = []
    return by


def write_report(places: Places, walls: dict) -> None:
    by = load_all(places)
    c = common(places)
    direction = by["direction"][0].config.agent.bandwidth if by["direction"] else None
    c["lab"] = sc.lab(ROOT / STUDY["lab"]["results"], STUDY["lab"]["options"], direction)
    sections = [write_section(e, by, places, c) for e in STUDY["sections"]]
    table = headline(by)
    if any((places.runs / n).is_dir() for n in STUDY["peers"]):  # `make study-peers` ran
        sections.append(peer_section(by, places, c, walls))
    else:
        rows, section = kept_peers(places, table)
        table, sections = "\n".join([table, *rows]), sections + ([section] if section else [])
    runs = sum(len(g.runs) for n in STUDY["sweeps"] for g in by[n])
    env = CorridorEnv()  # the default corridor's optimum
    optimum = optimal_steps(env.geometry, env.config.start_y)
    header = WORDS.header({"runs": runs, "timing": timing(walls, by), "optimum": optimum})
    places.report.write_text(header + "\n" + HEADLINE + table + "\n\n" + "\n".join(sections))
    update_readme(table, places)


def kept_peers(places: Places, table: str) -> tuple[list[str], str]:
    """Without the peers' runs (`make study-peers` makes them, in hours): the page's peers rows
    of the headline and its peers section, kept where the rows before them are unchanged."""
    text = places.report.read_text() if places.report.is_file() else ""
    if PEERS_START not in text:
        return [], ""
    old = text.split(HEADLINE, 1)[1].split("\n\n", 1)[0].splitlines()
    new = table.splitlines()
    if old[: len(new)] != new:
        print("study: HEDGER's headline moved; `make study-peers` writes the peers' part anew")
        return [], ""
    inside = text.split(PEERS_START, 1)[1].split(PEERS_END, 1)[0]
    return old[len(new) :], f"{PEERS_START}{inside}{PEERS_END}\n"


def write_peers(places: Places, walls: dict) -> None:
    """`--only peers`: the peers' section of docs/study.md (replaced between its markers, or
    added at the end) and README's headline table."""
    by = load_all(places)
    if not any((places.runs / n).is_dir() for n in STUDY["peers"]):
        raise SystemExit(f"study: no peer runs under {places.runs}")
    section = peer_section(by, places, common(places), walls)
    text = places.report.read_text() if places.report.is_file() else ""
    if PEERS_START in text:  # replaced between its markers, else added at the end
        before, rest = text.split(PEERS_START, 1)
        places.report.write_text(before + section.strip() + rest.split(PEERS_END, 1)[1])
    else:
        places.report.write_text(text.rstrip() + "\n\n" + section)
    update_readme(headline(by), places)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fresh", action="store_true", help="delete the runs first")
    parser.add_argument("--only", nargs="*", help="run only these sweeps (no report)")
    parser.add_argument(
        "--report-only", action="store_true", help="write docs/study.md from the runs there are"
    )
    parser.add_argument("--runs", type=Path, default=ROOT / "outputs" / "study")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs", help="where study.md goes")
    parser.add_argument(
        "--set", nargs="*", default=[], metavar="OVERRIDE", help="added to every sweep"
    )
    parser.add_argument(
        "--lanes", type=int, default=2, help="sweeps run at once, on cores/LANES workers each"
    )
    args = parser.parse_args()
    if args.lanes < 1:
        parser.error(f"--lanes {args.lanes}: must be at least 1")
    places = Places(args.runs.resolve(), args.docs.resolve())
    if args.fresh and places.runs.exists():
        shutil.rmtree(places.runs)
    places.figures.mkdir(parents=True, exist_ok=True)
    walls_path = places.runs / "walls.json"
    walls = json.loads(walls_path.read_text()) if walls_path.is_file() else {}
    peers_only = args.only == ["peers"]  # `make study-peers`: HEDGER's reference sweeps too
    known = [*STUDY["sweeps"], *STUDY["peers"]]
    unknown = [n for n in args.only or [] if n not in known and not peers_only]
    if unknown:
        parser.error(f"--only {unknown[0]}: not a sweep of the study ({', '.join(known)})")
    if peers_only:
        chosen = [*STUDY["peers_reference"], *STUDY["peers"]]
    else:
        chosen = [n for n in known if n in args.only] if args.only else list(STUDY["sweeps"])

    lanes = Lanes(args.lanes)
    timed = []  # what ran from nothing (its runs or ladder.csv files not made yet)
    walls_lock = threading.Lock()

    def step(item: tuple[str, str]) -> None:
        """A sweep or a ladder; its wall time kept only if it ran from nothing."""
        what, name = item
        made = "summary.json" if what == "sweep" else "ladder.csv"
        fresh = not any((places.runs / name).glob(f"*/{made}"))
        if what == "sweep":
            seconds = run_sweep(lanes, name, places.runs, places.figures, args.set)
        else:
            seconds = run_ladder(lanes, name, places.runs, STUDY["ladder_fqi_seeds"][name])
        if fresh:  # a resumed sweep only redraws; a rerun ladder reuses its ladder.csv files
            key = name if what == "sweep" else f"ladder {name}"
            with walls_lock:  # the lanes' threads finish steps at any time
                walls[key] = seconds
                walls.setdefault("lanes", {})[key] = args.lanes  # how many ran beside it
                timed.append(key)
                walls_path.write_text(json.dumps(walls, indent=2))

    def ladder(name: str) -> bool:
        return name in STUDY["ladders"] and not peers_only and (not args.only or name in args.only)

    start = time.perf_counter()
    chains = [[("sweep", n)] + [("ladder", n)] * ladder(n) for n in chosen]
    try:
        with sigterm_raises():
            lanes.each([] if args.report_only else chains, step, "study")
    except BaseException as ex:
        name = interruption(ex)
        if name is None:
            raise
        print(f"study: interrupted by {name}; completed runs are kept, a rerun resumes them")
        raise SystemExit(EXIT_CODES[name]) from None
    if len(timed) == sum(map(len, chains)) and chosen == list(STUDY["sweeps"]):
        walls["study"] = time.perf_counter() - start  # the whole study, from nothing
        walls_path.write_text(json.dumps(walls, indent=2))
    if peers_only or (args.only and set(args.only) <= set(STUDY["peers"])):
        write_peers(places, walls)
    elif not args.only or args.report_only:
        write_report(places, walls)
    else:
        print(f"ran {', '.join(chosen)} in {time.perf_counter() - start:.0f} s (no report)")
        return
    print(f"wrote {places.report} in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
