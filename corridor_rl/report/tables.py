"""The study's tables and names: what `scripts/study.py` prints about groups of runs.

A reader's name for a group (`arm_name`: what it is, not which keys differ), the study's results
table (mean and IQM with 95% intervals, median and worst ratio to the optimum, how many seeds
reach the goal late), one line of probability of improvement, and the share of late evaluation
episodes that reach the goal. The numbers come from `report.analysis`; this module only words
and arranges them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from corridor_rl.report import analysis as an
from corridor_rl.report import figures as pl


def arm_name(group: an.Group) -> str:
    """A reader's name for a group: what it is, not which keys differ."""
    c = group.config
    kind = c.agent.name
    if kind == "controller":
        return {"supplied": "supplied controller", "scripted": "scripted controller"}[
            c.agent.controller
        ]
    if kind == "tabular":
        a = c.agent
        return f"tabular Q ({a.bins_d}×{a.bins_w}×{a.bins_theta} bins)"
    s = c.schedule
    teacher = "" if c.teacher.name == "supplied" else f", teacher {c.teacher.name}"
    return f"HEDGER {s.phase1_rounds}/{s.phase2_rounds}{teacher}"


def ablation_name(group: an.Group) -> str:
    a = group.config.agent
    return f"hull {'on' if a.ivh else 'off'}, bounds {'on' if a.q_bounds else 'off'}"


def fmt(value: float, digits: int = 1) -> str:
    return "never" if not math.isfinite(value) else f"{value:.{digits}f}"


def bound(value: float, digits: int = 1) -> str:
    """An interval's end; "–" where there is none (fewer than two seeds)."""
    return "–" if not math.isfinite(value) else f"{value:.{digits}f}"


def results_table(groups: list[an.Group], names: list[str]) -> tuple[str, pd.DataFrame]:
    """The study's table: one row per group, steps as raw numbers and ratios to the optimum."""
    summary = an.summarize(groups)
    summary.insert(0, "arm", names)
    lines = [
        "| arm | seeds | final steps, mean [95% CI] | IQM [95% CI] | median × optimum "
        "| worst seed × optimum | first round ≤ 1.5× optimum (median) "
        "| seeds reaching the goal in every evaluation of the second half |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in summary.to_dict("records"):
        lines.append(
            f"| {row['arm']} | {row['seeds']} | {row['final_steps']:.1f} "
            f"[{bound(row['final_steps_low'])}, {bound(row['final_steps_high'])}] "
            f"| {row['final_steps_iqm']:.1f} [{bound(row['final_steps_iqm_low'])}, "
            f"{bound(row['final_steps_iqm_high'])}] | {row['median_ratio']:.2f} "
            f"| {row['worst_ratio']:.2f} | {fmt(row['round_within_1.5x'], 0)} "
            f"({row['seeds_within_1.5x']} seeds) | {row['seeds_goal_late']} of {row['seeds']} |"
        )
    return "\n".join(lines), summary


@dataclass(frozen=True)
class Comparison:
    """P(a seed of A needs fewer steps than a seed of B) with its 95% interval, and the verdict
    the study's sentences are chosen by: "better" when the interval lies above 1/2, "worse"
    when it lies below, "alike" when it holds 1/2 (no measurable difference)."""

    p: float
    low: float
    high: float
    line: str

    @property
    def verdict(self) -> str:
        if self.low > 0.5:
            return "better"
        return "worse" if self.high < 0.5 else "alike"


def compare_steps(x, y, name_a: str, name_b: str, what: str = "final steps") -> Comparison:
    p = an.probability_of_improvement(x, y)
    low, high = an.improvement_ci(x, y)
    interval = f"[{bound(low, 2)}, {bound(high, 2)}]"
    line = f"P({name_a} needs fewer {what} than {name_b}) = {p:.2f} {interval}"
    return Comparison(float(p), float(low), float(high), line)


def compare(a: an.Group, b: an.Group, name_a: str, name_b: str) -> Comparison:
    """Probability of improvement of group A over group B on each seed's final steps."""
    return compare_steps(an.group_final_steps(a), an.group_final_steps(b), name_a, name_b)


def improvement_line(a: an.Group, b: an.Group, name_a: str, name_b: str) -> str:
    return compare(a, b, name_a, name_b).line


def seed_range(group: an.Group) -> str:
    """The group's seeds as "20-39" when consecutive, else listed."""
    seeds = sorted(group.seeds)
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"{seeds[0]}"
    return ", ".join(map(str, seeds))


def curves_figure(groups: list[an.Group], names: list[str], path: Path, title: str) -> Path:
    curves = {name: an.learning_curve(g) for g, name in zip(groups, names, strict=True)}
    ax = pl.plot_steps_to_goal(
        curves,
        optimal_steps=groups[0].optimal_steps,
        phase_switch=sorted(
            {g.config.schedule.phase1_rounds for g in groups if g.config.schedule.phase1_rounds}
        ),
        cutoff=groups[0].config.env.max_steps,
        episodes=groups[0].config.eval.episodes,
        legend="below",  # the study's arms spread from the optimum to the cut-off
    )
    ax.set_title(title)
    return pl.save(ax.figure, path)


def task_name(group: an.Group) -> str:
    return {0: "no obstacles", 1: "pillar", 2: "slalom"}.get(
        len(group.config.env.obstacles), f"{len(group.config.env.obstacles)} discs"
    )


LATE_AFTER = 40  # "late" in training: the evaluations after this round (the middle of 80)


def late_success(group: an.Group, after: int = LATE_AFTER) -> float:
    episodes = pd.concat([r.eval[r.eval["round"] > after] for r in group.runs])
    return float(episodes["success"].mean())


def env_steps_to(group: an.Group, ratio: float) -> tuple[float, int]:
    """(median, seeds): the training steps each seed took until an evaluation first averaged
    within `ratio` × the optimum (its training_points at that round, 0 at round 0), the median
    over the seeds that got there, and how many did."""
    steps = []
    for run in group.runs:
        by_round = run.eval.groupby("round")["steps"].mean() / run.optimal_steps
        within = by_round[by_round <= ratio]
        if within.empty:
            continue
        first = int(within.index[0])
        train = pd.read_csv(run.path / "train.csv")
        steps.append(0 if first == 0 else int(train.loc[train["round"] == first,
                                                         "training_points"].iloc[0]))  # fmt: skip
    return (float(np.median(steps)) if steps else math.nan), len(steps)
