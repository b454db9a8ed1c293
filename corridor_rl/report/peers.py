"""The numbers of the study's peers section (docs/study.md §10), from the runs' own files.

A peer run is one long budget, stopped at the first evaluation from round 80 on within 1.5× the
optimum or once training has used its environment steps; its first 80 rounds are its 80-round
row. Rounds hide what a failed episode costs (each runs to the cut-off), so every arm is also
measured in environment steps (train.csv's `steps`), and in wall and CPU seconds (train.csv's
`wall_s` and `cpu_s`, cumulative; runs written before `cpu_s` existed show "–").
"""

from __future__ import annotations

import dataclasses
import io
import math
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from corridor_rl.common.schema import final_steps
from corridor_rl.report import analysis as an
from corridor_rl.report import figures as pl
from corridor_rl.report import tables as tb
from corridor_rl.run.files import complete_text

RL_ZOO_TARGET_UPDATE = 5_000  # RL Zoo's DQN target_update_interval for MountainCar-v0
REPORT_ROUNDS = 80  # the report's budget: a peer's first 80 rounds are its 80-round row
NEAR, CLOSE = 1.5, 1.2  # × the optimum: the long budget's goal, and the closer mark


def peer_name(group: an.Group) -> str:
    """A reader's name for a peers-section arm."""
    c = group.config
    kind = {
        "dqn": "Stable-Baselines3 DQN",
        "sac": "Stable-Baselines3 SAC (real u)",
        "td3": "Stable-Baselines3 TD3 (real u)",
    }.get(c.agent.name)
    if kind is None:
        return tb.arm_name(group) if c.env.actions == "discrete" else "HEDGER, real u"
    return kind if c.schedule.phase1_rounds else f"{kind}, no teacher"


def truncated(group: an.Group, rounds: int) -> an.Group:
    """The group as it stood after `rounds` rounds (eval.csv rows up to that round): what a run
    of that many rounds would have written, since nothing before it depends on the budget."""
    runs = [dataclasses.replace(r, eval=r.eval[r.eval["round"] <= rounds]) for r in group.runs]
    return an.Group(group.label, runs)


def by_round(run_dir: Path) -> pd.DataFrame:
    """Training's cumulative environment steps, wall and CPU seconds up to each round (round 0:
    none used yet); cpu_s is NaN for runs written before it was recorded."""
    train = pd.read_csv(io.StringIO(complete_text(run_dir / "train.csv")))
    table = pd.DataFrame(
        {
            "steps": train["steps"].cumsum().to_numpy(),
            "wall_s": train["wall_s"].to_numpy(dtype=float),
            "cpu_s": train["cpu_s"].to_numpy(dtype=float) if "cpu_s" in train else math.nan,
        },
        index=train["round"].to_numpy(),
    )
    return pd.concat([pd.DataFrame({"steps": [0], "wall_s": [0.0], "cpu_s": [0.0]}), table])


def first_within(run: an.Run, ratio: float) -> int | None:
    """The first evaluation round whose mean steps is within `ratio` × the optimum."""
    per_eval = run.eval.groupby("round")["steps"].mean()
    hits = per_eval.index[per_eval.to_numpy() <= ratio * run.optimal_steps]
    return int(hits[0]) if len(hits) else None


def seed_facts(run: an.Run) -> dict:
    """One seed's numbers for the peers' tables."""
    used = by_round(run.path)["steps"]
    upto = run.eval[run.eval["round"] <= REPORT_ROUNDS]
    first = first_within(run, NEAR)
    last = int(run.eval["round"].max())
    return {
        "final80": final_steps(upto["round"], upto["steps"]),
        "steps80": int(used[min(REPORT_ROUNDS, last)]),
        "first": first,
        "steps_first": int(used[first]) if first is not None else None,
        "last": last,
        "steps_last": int(used[last]),
        "final_end": final_steps(run.eval["round"], run.eval["steps"]),
    }


def reaches_80(group: an.Group, facts: list[dict]) -> list[dict]:
    """The seeds that reached round 80 (or the group's whole budget, if shorter)."""
    total = group.config.schedule.total
    return [f for f in facts if f["last"] >= REPORT_ROUNDS or f["last"] == total]


def final80(group: an.Group) -> np.ndarray:
    """Each seed's final steps at round 80, over the seeds that got there."""
    return np.array([f["final80"] for f in reaches_80(group, [seed_facts(r) for r in group.runs])])


def listed(values: list) -> str:
    """Each seed's value (None: never), or for many seeds the median [min, max] of those that
    have one and how many do not."""
    if len(values) <= 5:
        return ", ".join("never" if v is None else f"{v:,}" for v in values)
    have = [v for v in values if v is not None]
    if not have:
        return "never"
    never = f"; never: {len(values) - len(have)}" if len(have) < len(values) else ""
    return f"median {np.median(have):,.0f} [{min(have):,}, {max(have):,}]{never}"


def short_row(name: str, facts: list[dict], opt: float) -> str:
    """A row of the 80-round table, over the seeds that reached round 80."""
    if not facts:
        return f"| {name} | 0 | – | – | – | – |"
    final = np.array([f["final80"] for f in facts])
    low, high = an.bootstrap_ci(final)
    s80 = np.array([f["steps80"] for f in facts])
    return (
        f"| {name} | {len(facts)} | {final.mean():.1f} [{tb.bound(float(low))}, "
        f"{tb.bound(float(high))}] | {np.median(final) / opt:.2f} | {an.iqm(final) / opt:.2f} "
        f"| {np.median(s80):,.0f} [{s80.min():,}, {s80.max():,}] |"
    )


def budget_tables(arms: list[tuple[str, an.Group]]) -> tuple[str, str]:
    """The 80-round table and the long-budget table."""
    short = [
        "| arm | seeds | final steps at round 80, mean [95% CI] | median × optimum "
        "| IQM × optimum | environment steps by round 80, median [min, max] |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    long = [
        "| arm | seeds | seeds within 1.5× | first round within 1.5× "
        "| environment steps to it | rounds run "
        "| environment steps run, median | final steps at the end × optimum, median |",
        "|---|---:|---:|---|---|---|---:|---:|",
    ]
    for name, group in arms:
        facts = [seed_facts(r) for r in group.runs]
        opt = group.optimal_steps
        full = reaches_80(group, facts)
        cut = len(facts) - len(full)  # the step cap ended these seeds before round 80
        short.append(
            short_row(
                f"{name} ({cut} seed(s) stopped by the cap before 80)" if cut else name, full, opt
            )
        )
        reached = sum(f["first"] is not None for f in facts)
        ran = np.median([f["steps_last"] for f in facts])
        end = np.median([f["final_end"] for f in facts]) / opt
        long.append(
            f"| {name} | {len(facts)} | {reached} | {listed([f['first'] for f in facts])} "
            f"| {listed([f['steps_first'] for f in facts])} | {listed([f['last'] for f in facts])} "
            f"| {ran:,.0f} | {end:.2f} |"
        )
    return "\n".join(short), "\n".join(long)


def seconds(value: float) -> str:
    """Seconds to three figures or whole seconds, whichever is shorter to read."""
    return f"{value:,.0f}" if value >= 100 else f"{value:.3g}"


def median_range(values: list[float]) -> str:
    """'median [min, max]' of the values that are numbers; '–' when none is."""
    have = [v for v in values if v is not None and math.isfinite(v)]
    if not have:
        return "–"
    return f"{seconds(np.median(have))} [{seconds(min(have))}, {seconds(max(have))}]"


def reach_cell(runs: list[an.Run], ratio: float) -> str:
    """Median environment steps, wall and CPU seconds until an evaluation first averaged within
    `ratio` × the optimum, over the seeds that got there, and how many did."""
    hits = []
    for run in runs:
        first = first_within(run, ratio)
        if first is not None:
            hits.append(by_round(run.path).loc[first])
    if not hits:
        return f"never (0 of {len(runs)}) | – | –"
    steps = np.median([h["steps"] for h in hits])
    wall = seconds(np.median([h["wall_s"] for h in hits]))
    cpu = [h["cpu_s"] for h in hits]
    cpu_text = seconds(np.median(cpu)) if all(math.isfinite(c) for c in cpu) else "–"
    return f"{steps:,.0f} ({len(hits)} of {len(runs)}) | {wall} | {cpu_text}"


def reach_table(arms: list[tuple[str, an.Group]]) -> str:
    """One row per arm: environment steps, wall and CPU seconds to within 1.5× and 1.2×."""
    lines = [
        "| arm | seeds | environment steps to within 1.5×, median (seeds there) | wall s to it "
        "| CPU s to it | environment steps to within 1.2×, median (seeds there) | wall s to it "
        "| CPU s to it |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, group in arms:
        cells = " | ".join(reach_cell(group.runs, r) for r in (NEAR, CLOSE))
        lines.append(f"| {name} | {len(group.runs)} | {cells} |")
    return "\n".join(lines)


def cost_table(arms: list[tuple[str, an.Group, str | None]]) -> str:
    """What a seed costs: CPU and wall seconds a seed (summary.json's cpu_s, wall_s) and in all,
    CPU milliseconds an environment step, and the sweep's own time (`sweep_time`, or '–')."""
    lines = [
        "| arm | seeds | CPU s a seed, median [min, max] | CPU s in all "
        "| wall s a seed, median [min, max] | CPU ms a training step, evaluations included "
        "| the sweep's wall time |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, group, sweep_time in arms:
        cpu = [r.summary.get("cpu_s") for r in group.runs]
        wall = [r.summary["wall_s"] for r in group.runs]
        known = all(c is not None for c in cpu)
        steps = sum(int(by_round(r.path)["steps"].iloc[-1]) for r in group.runs)
        per_step = f"{1000 * sum(cpu) / steps:.2g}" if steps and known else "–"
        lines.append(
            f"| {name} | {len(group.runs)} | {median_range(cpu)} "
            f"| {seconds(sum(cpu)) if known else '–'} | {median_range(wall)} | {per_step} "
            f"| {sweep_time or '–'} |"
        )
    return "\n".join(lines)


def duration(seconds_: float) -> str:
    """Seconds under two minutes, minutes under two hours, else hours."""
    if seconds_ < 120:
        return f"{seconds_:.0f} s"
    return f"{seconds_ / 60:.0f} min" if seconds_ < 7200 else f"{seconds_ / 3600:.1f} h"


def span_seconds(group: an.Group) -> float:
    """Seconds from the first run's start (its summary.json's time less its wall_s) to the last
    run's end (its summary.json's time): the sweep's wall time as its files tell it, gaps
    included when it was resumed."""
    ends = [(r.path / "summary.json").stat().st_mtime for r in group.runs]
    starts = [end - r.summary["wall_s"] for end, r in zip(ends, group.runs, strict=True)]
    return max(ends) - min(starts)


def compare_at_end(a: list[dict], b: list[dict], name_a: str, name_b: str) -> tb.Comparison:
    """Probability of improvement on each seed's final steps when its run ended (seed_facts
    of two groups): on the same environment-step budget, which a run with no teacher spends
    in fewer rounds (every failed round runs to the cut-off), so that most of them never
    reach round 80."""
    ends = [np.array([f["final_end"] for f in facts]) for facts in (a, b)]
    return tb.compare_steps(*ends, name_a, name_b, "final steps when its budget ended")


def curve_on_grid(run: an.Run, grid: np.ndarray) -> np.ndarray:
    """A seed's mean steps to goal at each environment-step count of the grid: its latest
    evaluation by then; NaN before its first and after the environment steps it used."""
    per_eval = run.eval.groupby("round")["steps"].mean().drop(index=0, errors="ignore")
    used = by_round(run.path)["steps"]
    at_eval = used.reindex(per_eval.index).to_numpy()
    at = np.searchsorted(at_eval, grid, side="right") - 1
    values = np.where(at >= 0, per_eval.to_numpy()[np.clip(at, 0, None)], np.nan)
    return np.where(grid <= used.iloc[-1], values, np.nan)


def env_steps_figure(arms: list[tuple[str, an.Group]], path: Path, points: int = 200) -> Path:
    """Steps to goal against the environment steps training used: each arm's median over the
    seeds still running and a band from their 25th to 75th percentile, on a log grid of
    environment steps, drawn where at least half the arm's seeds are (no seed's last
    evaluation carried past its own end)."""
    ax = pl.new_figure(7.5, 4.6).add_subplot()
    most = max(int(by_round(r.path)["steps"].iloc[-1]) for _, g in arms for r in g.runs)
    grid = np.geomspace(100, most, points)
    for i, (name, group) in enumerate(arms):
        curves = np.array([curve_on_grid(r, grid) for r in group.runs])
        shown = (~np.isnan(curves)).sum(axis=0) >= len(group.runs) / 2
        low, mid, high = np.nanpercentile(curves[:, shown], [25, 50, 75], axis=0)
        seeds = len(group.runs)
        ax.fill_between(grid[shown], low, high, color=f"C{i % 10}", alpha=0.2, linewidth=0)
        ax.plot(grid[shown], mid, color=f"C{i % 10}", linewidth=1.8,
                label=f"{name} ({seeds} seed{'' if seeds == 1 else 's'})")  # fmt: skip
    opt = arms[0][1].optimal_steps
    ax.axhline(opt, color="black", linestyle="--", linewidth=1, label=f"optimum ({opt:g} steps)")
    ax.axhline(NEAR * opt, color="0.5", linestyle=":", linewidth=1, label="1.5× the optimum")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ticks = [opt, 100, 200, 500, 1000, 2000]
    ax.set_yticks(ticks, labels=[f"{t:g}" for t in ticks])
    ax.tick_params(axis="y", which="minor", labelleft=False)
    ax.set_xlabel("environment steps used by training (both phases)")
    ax.set_ylabel("steps to goal (5 evaluation episodes' mean)")
    ax.set_title("Median and middle half over seeds, against the environment steps used")
    pl.legend_below(ax)  # inside, it would cover the best arms' curves near the optimum
    return pl.save(ax.figure, path)


def incomplete_runs(sweep_dir: Path) -> list[dict]:
    """The sweep's runs without summary.json (still running, or stopped): how far each got."""
    rows = []
    for train_csv in sorted(sweep_dir.glob("*/train.csv")):
        run_dir = train_csv.parent
        if (run_dir / "summary.json").exists():
            continue
        train = pd.read_csv(io.StringIO(complete_text(train_csv)))
        if train.empty:
            continue
        evals = pd.read_csv(io.StringIO(complete_text(run_dir / "eval.csv")))
        per_eval = evals.groupby("round")["steps"].mean()
        cpu = float(train["cpu_s"].iloc[-1]) if "cpu_s" in train else math.nan
        rows.append(
            {
                "seed": int(OmegaConf.load(run_dir / ".hydra" / "config.yaml").seed),
                "round": int(train["round"].max()),
                "env_steps": int(train["steps"].sum()),
                "minutes": float(train["wall_s"].iloc[-1]) / 60,
                "cpu_minutes": cpu / 60,
                "evals": ", ".join(f"{r}: {v:.0f}" for r, v in per_eval.items()),
            }
        )
    return rows


def section(
    hedger: dict[str, an.Group],
    peers: dict[str, an.Group],
    figures: Path,
    sweep_times: dict[str, str],
    hedger_teacher: tb.Comparison | None,
    hedger_sweeps: dict[str, str],
) -> dict:
    """docs/study.md §10 (the peers' settings from their runs' configs, or before any run has
    completed, the defaults). `hedger`: HEDGER's arms by name (the first two are 80-round
    references, the rest join the environment-steps table and figure); `peers`: the peer
    sweeps' groups by sweep name (the sweeps with completed runs); `sweep_times`: each sweep's
    wall time in words, where one was measured; `hedger_sweeps`: each HEDGER arm's sweep."""
    from corridor_rl.learn.config import DQNConfig, SACConfig

    ref = list(hedger.items())[:2]
    named = [(peer_name(g), g, s) for s, g in peers.items()]
    short, long = budget_tables(ref + [(n, g) for n, g, _ in named])
    if named:
        tb.curves_figure(
            [g for _, g in ref] + [truncated(g, REPORT_ROUNDS) for _, g, _ in named],
            [n for n, _ in ref] + [n for n, _, _ in named],
            figures / "peers_curves.png",
            "Figure 4 with the peers: the first 80 rounds",
        )
    every = list(hedger.items()) + [(n, g) for n, g, _ in named]
    env_steps_figure(every, figures / "peers_env_steps.png")
    teacher = []
    for kind in ("sac", "dqn"):
        taught, scratch = peers.get(f"peers_{kind}"), peers.get(f"peers_{kind}_scratch")
        if taught and scratch:
            facts = [seed_facts(r) for r in scratch.runs]
            taught_facts = [seed_facts(r) for r in taught.runs]
            c = compare_at_end(taught_facts, facts, f"{peer_name(taught)}, taught", "no teacher")
            teacher.append(
                {
                    "name": peer_name(taught),
                    "compare": c,
                    "taught": len(taught.runs),
                    "scratch": len(scratch.runs),
                    "budget": scratch.config.schedule.max_env_steps,
                    "scratch_rounds": [f["last"] for f in facts],
                    "scratch_within": sum(f["first"] is not None for f in facts),
                }
            )

    def sweep_time(group: an.Group, sweep: str | None) -> str:
        if sweep_times.get(sweep):
            return sweep_times[sweep]
        return f"{duration(span_seconds(group))}, first start to last end"

    costs = [(n, g, sweep_time(g, hedger_sweeps.get(n))) for n, g in hedger.items()]
    costs += [(n, g, sweep_time(g, s)) for n, g, s in named]
    dqn_80 = (
        [f["steps80"] for f in (seed_facts(r) for r in peers["peers_dqn"].runs)]
        if "peers_dqn" in peers
        else []
    )
    return {
        "short": short,
        "long": long,
        "reach": reach_table(every),
        "costs": cost_table(costs),
        "teacher": teacher,
        "hedger_teacher": hedger_teacher,
        "peers": [
            {
                "name": n,
                "sweep": s,
                "seeds": len(g.runs),
                "cpu": median_range([r.summary.get("cpu_s") for r in g.runs]),
                "wall": median_range([r.summary["wall_s"] / 60 for r in g.runs]),
            }
            for n, g, s in named
        ],
        "dqn_updates_80": float(np.median(dqn_80)) / RL_ZOO_TARGET_UPDATE if dqn_80 else None,
        "cutoff": next(iter(hedger.values())).config.env.max_steps,
        "dqn": peers["peers_dqn"].config.agent if "peers_dqn" in peers else DQNConfig(),
        "sac": peers["peers_sac"].config.agent if "peers_sac" in peers else SACConfig(),
    }


def hedger_arms(
    by: dict[str, list[an.Group]], sweeps: list[str]
) -> list[tuple[str, str, an.Group]]:
    """HEDGER's arms of the peers section, from the reference sweeps: (name, sweep, group)."""
    names = {
        "tuned": "HEDGER, tuned",
        "best": "HEDGER over afterstates (best)",
        "best_continuous": "HEDGER over afterstates, real u (best continuous)",
    }
    return [(names.get(s) or tb.arm_name(g), s, g) for s in sweeps for g in by.get(s, [])]


def hedger_teacher(phases: list[an.Group], report: an.Group) -> tb.Comparison | None:
    """Study §2's teacher question for HEDGER: the report's phase split against no teacher."""
    split = {g.config.schedule.phase1_rounds: g for g in phases}
    own = report.config.schedule.phase1_rounds
    if own not in split or 0 not in split:
        return None
    return tb.compare(split[own], split[0], tb.arm_name(split[own]), tb.arm_name(split[0]))
