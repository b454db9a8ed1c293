"""`make study`: does the report's conclusion hold, and how close to the optimum can HEDGER get?

Runs every sweep of the study (conf/sweep/*.yaml, 20 seeds each, on every core through Hydra's
joblib launcher), draws each with `corridor-rl plot`, and writes docs/study.md: one section per
claim, with its tables (mean and IQM with 95% bootstrap intervals, probability of improvement),
its figures and the commands behind them. Runs already complete with the same config are kept
(resume=true), so a second `make study` only redraws; `--fresh` starts from nothing.

    .venv/bin/python scripts/study.py [--fresh] [--only NAME ...]
    .venv/bin/python scripts/study.py --only peers  # `make study-peers`: the peers' section
    .venv/bin/python scripts/study.py --runs R --docs D --set +experiment=smoke ...  # a check
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import NullFormatter, ScalarFormatter
from omegaconf import OmegaConf
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))


from corridor_rl.common.schema import final_steps
from corridor_rl.learn.config import DQNConfig, SACConfig
from corridor_rl.report import analysis as an
from corridor_rl.report import figures as pl
from corridor_rl.report import ladder as ld
from corridor_rl.report import tables as tb
from corridor_rl.run.files import complete_text

ROOT = Path(__file__).resolve().parent.parent
TUNE_COMMAND = "corridor-rl tune tune=default"  # the search behind conf/experiment/tuned.yaml
RUNS = ROOT / "outputs" / "study"
DOCS = ROOT / "docs"
FIGURES = DOCS / "study"
REPORT = DOCS / "study.md"
CLI = [sys.executable, "-m", "corridor_rl.cli.main"]


@dataclass
class Sweep:
    """One `corridor-rl train +sweep=NAME` of the study, and how to name its groups."""

    name: str
    what: str

    @property
    def runs(self) -> Path:
        return RUNS / self.name

    @property
    def command(self) -> str:
        return f"corridor-rl train +sweep={self.name} hydra.sweep.dir=outputs/study/{self.name}"

    @property
    def plot_command(self) -> str:
        return f"corridor-rl plot outputs/study/{self.name} --out docs/study/{self.name}"


SWEEPS = [
    Sweep("report", "the report's settings"),
    Sweep("ablation", "safe approximation on and off"),
    Sweep("phases", "phase splits"),
    Sweep("controllers", "fixed controllers"),
    Sweep("tabular", "tabular Q-learning"),
    Sweep("tuned", "the tuned preset on unseen seeds"),
    Sweep("teachers", "phase one's teachers"),
    Sweep("obstacles", "the obstacle tasks"),
    Sweep("continuous_study", "continuous actions against discrete"),
    Sweep("best", "the best learner on unseen seeds"),
    Sweep("direction", "the direction-input learner on unseen seeds"),
    Sweep("best_obstacles", "the best learner on the obstacle tasks"),
    Sweep("best_scripted", "the best learner taught by the scripted controller"),
]
SWEEP = {s.name: s for s in SWEEPS}


# -- running --------------------------------------------------------------------------------
def configure(runs: Path, docs: Path) -> None:
    """Where the runs and the report go (the defaults, or a scratch place for a quick check)."""
    global RUNS, DOCS, FIGURES, REPORT
    RUNS, DOCS = runs.resolve(), docs.resolve()
    FIGURES, REPORT = DOCS / "study", DOCS / "study.md"


def run_sweep(sweep: Sweep, extra: list[str]) -> float:
    """Run the sweep (skipping completed jobs) and plot it; returns the wall time in seconds."""
    start = time.perf_counter()
    sweep.runs.mkdir(parents=True, exist_ok=True)
    log = sweep.runs.parent / f"{sweep.name}.log"
    commands = [
        [*CLI, "train", f"+sweep={sweep.name}", f"hydra.sweep.dir={sweep.runs}",
         "hydra/launcher=joblib", "progress=false", "resume=true", *extra],
        [*CLI, "plot", str(sweep.runs), "--out", str(FIGURES / sweep.name)],
    ]  # fmt: skip
    with open(log, "w") as out:
        for command in commands:
            done = subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
            if done.returncode != 0:
                out.flush()
                tail = log.read_text().strip().splitlines()[-1:]
                raise SystemExit(
                    f"study: {' '.join(command[2:4])} failed ({done.returncode}): "
                    f"{tail[0] if tail else ''} (whole log: {log})"
                )
    return time.perf_counter() - start


def groups_of(sweep: Sweep) -> list[an.Group]:
    """The sweep's groups of completed runs; none when it has not run yet."""
    try:
        runs, _ = an.load_runs(sweep.runs)
    except an.PlotError:
        return []
    groups, _ = an.group_runs(runs)
    return groups


def guarded(by: dict, title: str, needs: tuple[str, ...], make) -> str:
    """A section, or, when a sweep it needs has no completed run yet, a line that says so."""
    missing = [name for name in needs if not by[name]]
    if missing:
        where = ", ".join(f"outputs/study/{name}" for name in missing)
        return (f"## {title}\n\nNot in this report: no completed runs in {where} when it was "
                f"written (`make study` runs them; they resume where they stopped).\n")  # fmt: skip
    return make()


# -- sections ---------------------------------------------------------------------------------
def section_ablation(groups) -> str:
    names = [tb.ablation_name(g) for g in groups]
    table, summary = tb.results_table(groups, names)
    by = dict(zip(names, groups, strict=True))
    on = by["hull on, bounds on"]
    lines = [
        tb.improvement_line(on, by[n], "hull on, bounds on", n) for n in names if by[n] is not on
    ]
    late = {n: tb.late_success(g) for n, g in by.items()}
    return f"""## 1. Safe approximation works

`{SWEEP["ablation"].command}` then `{SWEEP["ablation"].plot_command}`: the independent variable hull
(`agent.ivh`) and the Q bounds (`agent.q_bounds`) on and off, the report's settings otherwise,
except that episodes are cut off after 500 steps instead of 2,000 (a learner without the hull
rarely reaches the goal, and its long episodes would cost minutes a run).

{table}

{bullets(lines)}

Share of evaluation episodes after round 40 that reach the goal: {
        ", ".join(f"{n} {v:.0%}" for n, v in late.items())
    }.

![Figure 4, ablation](study/ablation/steps_to_goal.png)

The hull is what makes the approximation safe: without it the learner follows its own
extrapolated Q-values as soon as it drives, and from round 40 on it rarely reaches the goal at
all. With the hull on, the Q bounds make no measurable difference: the probability of
improvement between the two hull-on arms is the last line above.
"""


def section_phases(groups) -> str:
    names = [tb.arm_name(g) for g in groups]
    table, summary = tb.results_table(groups, names)
    by = dict(zip(names, groups, strict=True))
    scratch = by["HEDGER 0/80"]
    lines = [
        tb.improvement_line(by[n], scratch, n, "HEDGER 0/80") for n in names if n != "HEDGER 0/80"
    ]
    tb.curves_figure(groups, names, FIGURES / "phases_curves.png", "Phase splits, 80 rounds in all")
    return f"""## 2. Two-phase learning

`{SWEEP["phases"].command}` then `{SWEEP["phases"].plot_command}`:
0, 10, 30 (the report's) or 50 of the 80 rounds under the supplied controller, the rest under
learned control; episodes are cut off after 500 steps instead of 2,000 (a learner from scratch
wanders for most of them).

{table}

{bullets(lines)}

![Phase splits](study/phases_curves.png)

Watching the supplied controller is what gets the learner to the goal at all within 80 rounds:
from scratch (0/80) the seeds are still cut off at the step limit late in training. Ten rounds
of supplied control are not enough for every seed; 30 (the report's) and 50 end alike: {
        tb.improvement_line(by["HEDGER 30/50"], by["HEDGER 50/30"], "30/50", "50/30")
    }.
"""


def section_baselines(report, tuned, controllers, tabular) -> str:
    groups = [report, tuned, *controllers, *tabular]
    names = [
        "HEDGER, report settings (seeds 0-19)",
        "HEDGER, tuned (seeds 20-39)",
        *[tb.arm_name(g) for g in controllers],
        *[tb.arm_name(g) for g in tabular],
    ]
    table, summary = tb.results_table(groups, names)
    supplied = next(g for g in controllers if g.config.agent.controller == "supplied")
    lines = [
        tb.improvement_line(report, supplied, "HEDGER report", "supplied controller"),
        tb.improvement_line(tuned, supplied, "HEDGER tuned", "supplied controller"),
        tb.improvement_line(tuned, report, "HEDGER tuned", "HEDGER report"),
        *[tb.improvement_line(report, t, "HEDGER report", tb.arm_name(t)) for t in tabular],
    ]
    tb.curves_figure(
        [report, tuned, *tabular, supplied],
        [
            "HEDGER report",
            "HEDGER tuned",
            *[tb.arm_name(t) for t in tabular],
            "supplied controller",
        ],
        FIGURES / "baselines_curves.png",
        "Learners and the supplied controller, same evaluation",
    )
    teacher_score = float(an.group_final_steps(supplied).mean())
    beats = int((an.group_final_steps(tuned) < teacher_score).sum())
    beats_report = int((an.group_final_steps(report) < teacher_score).sum())
    return f"""## 3. Close to optimal, and better than its teacher?

`{SWEEP["controllers"].command}`, `{SWEEP["tabular"].command}` and
`{SWEEP["tuned"].command}` (each then plotted as above), and `{SWEEP["report"].command}`
for the report-settings row. Fixed controllers run
through exactly the learner's evaluation (the same start headings, noise draws and bump
avoidance; `agent=controller`), so a teacher is a row of the same table. The optimum is 71 steps;
a controller that heads for the target needs about 77 under the evaluation noise of 5%.

{table}

{bullets(lines)}

The supplied controller's own score is {teacher_score:.1f} steps: {beats_report} of
{len(report.runs)} report-settings seeds and {beats} of {len(tuned.runs)} tuned seeds end better.
So the report's learner does end a little better than the random controller that taught it, but
nowhere near the optimum, and a plain table over a coarse grid of the same observation, taught
the same way, does as well (the tabular lines above); a finer table never learns in 80 rounds.

![Learners against the supplied controller](study/baselines_curves.png)
"""


HEADLINE_START, HEADLINE_END = "<!-- study:headline -->", "<!-- /study:headline -->"


def headline(report, tuned, controllers, tabular, best) -> str:
    """README's headline table: each arm's final steps as a ratio to the optimum (the arms
    whose sweeps have completed runs)."""
    arms = [
        ("HEDGER, the report's settings", report),
        ("HEDGER, tuned (`+experiment=tuned`, unseen seeds 20-39)", tuned),
        *[("HEDGER over afterstates (`+experiment=best`, unseen seeds 20-39)", g) for g in best],
        *[(f"{tb.arm_name(g)} alone (`agent=controller`)", g) for g in controllers],
    ]
    if tabular:
        best_tabular = min(tabular, key=lambda g: float(np.median(an.group_final_steps(g))))
        arms.append((f"{tb.arm_name(best_tabular)} (`agent=tabular`), the best grid", best_tabular))
    lines = [
        "| arm (20 seeds each) | median × optimum | mean × optimum [95% CI] | IQM × optimum |",
        "|---|---:|---:|---:|",
    ]
    for name, g in arms:
        final, opt = an.group_final_steps(g), g.optimal_steps
        low, high = an.bootstrap_ci(final)
        lines.append(
            f"| {name} | {np.median(final) / opt:.2f} | {final.mean() / opt:.2f} "
            f"[{float(low) / opt:.2f}, {float(high) / opt:.2f}] | {an.iqm(final) / opt:.2f} |"
        )
    return "\n".join(lines)


def update_readme(table: str) -> None:
    """Put the headline table between its markers in README.md, if they are there."""
    readme = ROOT / "README.md"
    text = readme.read_text()
    if HEADLINE_START not in text or REPORT != ROOT / "docs" / "study.md":
        return
    before, rest = text.split(HEADLINE_START, 1)
    after = rest.split(HEADLINE_END, 1)[1]
    readme.write_text(f"{before}{HEADLINE_START}\n{table}\n{HEADLINE_END}{after}")


def section_teachers(groups, controllers) -> str:
    from corridor_rl.learn.demos import load_path

    by = {g.config.teacher.name: g for g in groups}
    names = {
        "supplied": "supplied (random forward)",
        "scripted": "scripted (heads for the target)",
        "demos": "demonstrations (the scripted controller with noise 0.2, not a person)",
    }
    order = [t for t in names if t in by]
    table, summary = tb.results_table([by[t] for t in order], [names[t] for t in order])
    own = {c.config.agent.controller: float(an.group_final_steps(c).mean()) for c in controllers}
    demo_file = by["demos"].config.teacher.path if "demos" in by else None
    if demo_file:
        episodes = load_path(ROOT / demo_file).episodes
        own["demos"] = float(np.mean([e.steps for e in episodes]))
    optimum = groups[0].optimal_steps
    rows = ["| teacher | the teacher's own steps (× optimum) | its learner (× optimum, median) "
            "| learner seeds better than the teacher |", "|---|---:|---:|---:|"]  # fmt: skip
    for t in order:
        final = an.group_final_steps(by[t])
        mine = own.get(t, math.nan)
        rows.append(
            f"| {names[t]} | {mine:.1f} ({mine / optimum:.2f}) | "
            f"{np.median(final) / optimum:.2f} | {int((final < mine).sum())} of {len(final)} |"
        )
    lines = [tb.improvement_line(by[a], by[b], a, b) for a in order for b in order if a < b]
    phase_one = {t: float(an.steps_table(by[t])[30].mean()) for t in order}
    title = "Phase one's teacher, the report's settings"
    tb.curves_figure([by[t] for t in order], [names[t] for t in order],
                  FIGURES / "teachers_curves.png", title)  # fmt: skip
    return f"""## 6. Teachers: does a better teacher make a better learner?

`{
        SWEEP["teachers"].command
    }` (then plotted as above): the report's settings with phase one driven by
the supplied controller, by the scripted controller that heads for the target
(docs/design.md §6.2), or by replaying recorded demonstrations (`teacher=demos`, `{
        demo_file
    }`: made by
`corridor-rl demos record --teacher scripted --noise 0.2 --episodes 30 --seed 0`, so a noisy
scripted controller, not a person). The teachers' own steps: the supplied and scripted rows come
from the controllers sweep (evaluated with the learner's 5% noise), the demonstrations' from
the file (no evaluation noise).

{table}

{chr(10).join(rows)}

{bullets(lines)}

Steps to goal of the greedy policy at round 30, the end of phase one: {
        ", ".join(f"{t} {v:.0f}" for t, v in phase_one.items())
    }.

![Teachers](study/teachers_curves.png)

A near-perfect teacher does not make a near-perfect learner. The scripted controller drives one
narrow line, so after phase one HEDGER refuses almost everywhere off it and its greedy policy
is lost as soon as noise pushes it aside; in phase two it recovers to about where the other
learners end. The noisy demonstrations show the route with variety around it and give the best
learner of the three; none of the learners comes close to the scripted controller itself.
"""


def section_obstacles(groups) -> str:
    names = [
        f"{tb.task_name(g)}, "
        + ("tuned (α 0.5)" if g.config.agent.alpha == 0.5 else "report settings")
        for g in groups
    ]
    table, summary = tb.results_table(groups, names)
    by = dict(zip(names, groups, strict=True))
    lines = [
        tb.improvement_line(
            by[f"{t}, tuned (α 0.5)"], by[f"{t}, report settings"], f"{t} tuned", f"{t} report"
        )  # fmt: skip
        for t in ("pillar", "slalom")
        if f"{t}, tuned (α 0.5)" in by and f"{t}, report settings" in by
    ]
    late = dict(zip(names, summary["seeds_goal_late"], strict=True))
    return f"""## 7. Harder tasks: obstacles

`{SWEEP["obstacles"].command}` (then plotted as above): `env=pillar` (one disc of radius 50 on
the straight line) and `env=slalom` (two buttresses of radius 100 from opposite walls), the
report's settings and `+experiment=tuned_obstacles` (α = 0.5, searched on seeds 0-19 by the
former scripts/obstacles_search.py, whose space `corridor-rl tune tune=obstacles` now searches),
two-phase, on seeds 20-39. Ratios are to each task's exact shortest collision-free path (72
steps on both). Learning from scratch on these tasks (`+sweep=obstacles_scratch`) is left out
of `make study`: a run takes minutes, and on seeds 20-22 only 1 of 12 such runs learned
(docs/obstacles.md).

{table}

{bullets(lines)}

![Figure 5 on the pillar](study/obstacles/paths.png)

On the pillar the learner ends about as far from the optimum as in the empty corridor (section
3); the slalom is harder at the report's settings, where {late["slalom, report settings"]} of 20
seeds reach the goal in every evaluation of the second half, against
{late["slalom, tuned (α 0.5)"]} with α = 0.5. Neither task gets near the 1.3× target: the
mechanism of section 5 (values that have not converged, a choice limited to what the data
covers) does not depend on the obstacles.
"""


def section_continuous(groups) -> str:
    names = [
        "continuous, tuned (α 1.0)" if g.config.env.actions == "continuous" else
        "discrete, report settings"
        for g in groups
    ]  # fmt: skip
    table, summary = tb.results_table(groups, names)
    by = dict(zip(names, groups, strict=True))
    line = tb.improvement_line(
        by["continuous, tuned (α 1.0)"], by["discrete, report settings"], "continuous tuned",
        "discrete report",
    )  # fmt: skip
    tb.curves_figure(groups, names, FIGURES / "continuous_curves.png",
                  "Continuous actions (Brent's method) against discrete")  # fmt: skip
    return f"""## 8. Continuous actions

`{SWEEP["continuous_study"].command}` (then plotted as above): the report's settings with the
12 discrete actions against `+experiment=tuned_continuous` (real actions u in [-1, 1], the
greedy action by the lattice and Brent's bounded method, α = 1.0), seeds 20-39. The report's
settings with continuous actions (`+sweep=continuous`) are not in `make study`: at α = 0.2 most
seeds get stuck turning on the spot (the best prediction where Q is near 0 falls at an end of
the action range, an about-turn) and run for minutes.

{table}

- {line}

![Continuous against discrete](study/continuous_curves.png)
"""


def section_tuned(tuned, trials: pd.DataFrame | None, runs: int | None) -> str:
    summary = an.summarize([tuned]).iloc[0]
    preset = (ROOT / "conf" / "experiment" / "tuned.yaml").read_text()
    search = ""
    if trials is not None:
        states = trials["state"].value_counts()
        pruner = trials[trials["stopped_by"] == "pruner"]["seeds"].value_counts().sort_index()
        stopped = ", ".join(f"{n} after {k} seeds" for k, n in pruner.items())
        timed_out = int((trials["stopped_by"] == "time limit").sum())
        search = (
            f"The search (`{TUNE_COMMAND}`, conf/tune/default.yaml; every trial in "
            f"[tuning/trials.csv](study/tuning/trials.csv), every run in "
            f"[tuning/runs.csv](study/tuning/runs.csv)) ran {len(trials)} Optuna trials on "
            "seeds 0-19 only: trial 0 the report's settings, trial 1 the best of the earlier "
            "random search (scripts/tune.py, its runs in "
            "[tuning/scripts_tune_trials.csv](study/tuning/scripts_tune_trials.csv)), the rest "
            "drawn by the seeded TPE sampler; "
            f"{runs} experiments in all. Each trial runs 4 seeds, then 10, then 20; successive "
            f"halving stopped {int(pruner.sum())} trials early ({stopped}), the time limit "
            f"{timed_out}, and {states.get('COMPLETE', 0)} ran all 20. The score is the median "
            "final ratio plus 0.1 per seed that misses the goal after round 40. The other "
            "presets' searches are `corridor-rl tune tune=obstacles` (tuned_obstacles) and "
            "`corridor-rl tune tune=continuous` (tuned_continuous)."
        )
    return f"""## 4. The tuned preset

{search}

`conf/experiment/tuned.yaml`:

```yaml
{preset.strip()}
```

On seeds 20-39, which the search never saw (`{SWEEP["tuned"].command}`): median final steps
{summary["median_ratio"]:.2f}× the optimum (target ≤ 1.20×), worst seed
{summary["worst_ratio"]:.2f}×, {summary["seeds_goal_late"]} of {summary["seeds"]} seeds reach the
goal in every evaluation after round 40 (target ≥ 19).
"""


LADDER_ARMS = ("report", "tuned")  # the sweeps whose every seed climbs the ladder
LADDER_FQI_SEEDS = 5  # Rung 2 (fitted Q iteration, the slow rung) on the lowest 5 seeds of each


def run_ladder(sweep: Sweep) -> float:
    """`corridor-rl ladder` over a sweep's runs (each run's ladder.csv is made once)."""
    start = time.perf_counter()
    log = RUNS / f"ladder-{sweep.name}.log"
    command = [*CLI, "ladder", str(sweep.runs), "--fqi-seeds", str(LADDER_FQI_SEEDS)]
    with open(log, "w") as out:
        done = subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
    if done.returncode != 0:
        tail = log.read_text().strip().splitlines()[-1:]
        raise SystemExit(f"study: ladder of {sweep.name} failed: {tail[0] if tail else ''} ({log})")
    return time.perf_counter() - start


def ladder_summary(group: an.Group) -> pd.DataFrame:
    frames = {r.path: pd.read_csv(r.path / ld.LADDER_FILE) for r in group.runs}
    return ld.summarize_ladder([group], frames)


def section_ladder(arms: dict[str, an.Group]) -> str:
    """The value ladder over the arms' seeds: where the steps between the planner and the
    learner are lost."""
    missing = [n for n, g in arms.items() if not all((r.path / ld.LADDER_FILE).is_file()
                                                      for r in g.runs)]  # fmt: skip
    if missing:
        return ("## 5. Where the steps are lost: the value ladder\n\nNot in this report: the "
                f"ladder of {', '.join(missing)} has not been climbed yet (`make study` runs "
                "`corridor-rl ladder` on those sweeps).\n")  # fmt: skip
    blocks, lost = [], []
    for name, group in arms.items():
        summary = ladder_summary(group)
        summary["group"] = name
        blocks.append(summary)
        by = summary.set_index("rung")["median_ratio"]
        total = by[3] - by[0]
        lost.append(
            f"{name}: of the {total:.2f}× the learner loses against the planner (Rung 0, "
            f"{by[0]:.2f}×), keeping its points but giving them exact values (Rung 1, "
            f"{by[1]:.2f}×) recovers {(by[3] - by[1]) / total:.0%}; the approximator on this "
            f"data costs the other {(by[1] - by[0]) / total:.0%}"
        )
    table = ld.markdown_ladder(pd.concat(blocks))
    report = ladder_summary(arms["the report's settings"]).set_index("rung")
    fqi = report.loc[2]
    return f"""## 5. Where the steps are lost: the value ladder

`corridor-rl ladder outputs/study/report --fqi-seeds {LADDER_FQI_SEEDS}` (and the same for the
tuned sweep) holds each seed's training set fixed and changes one thing at a time
(docs/design.md §7): Rung 0 is the planner on Q*_ideal (r + γ·G·γ^(m−1), m the fractional
steps of the exact shortest path after the move), Rung 1 keeps the stored points and gives them
the values Q*_ideal, Rung 2 is fitted Q iteration over the stored transitions (until no value
moves by 1e-3, at most 100 sweeps; on the {LADDER_FQI_SEEDS} lowest seeds only, it is the slow
rung), Rung 3 is what Algorithm 2 learned. Every rung is evaluated as the learner is, from each
run's own evaluation streams, on 30 episodes; "agreement" is the share of greedy choices along
those paths that are one of Rung 0's best actions; "value / Q*_ideal" is the median ratio at
the stored points.

{table}

{bullets(lost)}

What the ladder shows: the approximator is not what holds the learner back. With exact values on
its own points HEDGER's greedy policy needs {report.loc[1, "median_ratio"]:.2f}× the optimum,
close to the planner's {report.loc[0, "median_ratio"]:.2f}× (the lattice and the 5% noise), and
it picks one of the planner's actions {report.loc[1, "agreement"]:.0%} of the time; the learned
values, {report.loc[3, "value_ratio"]:.2g} of Q*_ideal in the median at the report's settings,
agree {report.loc[3, "agreement"]:.0%} of the time. The obvious cure fails: fitted Q iteration
on the same transitions converged on {fqi["converged"]} of {fqi["seeds"]} seeds, with values
{fqi["value_ratio"]:.3g}× Q*_ideal and a policy at {fqi["median_ratio"]:.2f}×: LWR is a linear
smoother whose hat rows can sum to more than 1 in absolute value, so repeated backups through
it are not a contraction, and the max over its predictions picks the ones that overshoot.
"""


LAB = ROOT / "scripts" / "lab" / "results.jsonl"  # the learning-rule lab's sweeps
LAB_COMMAND = ".venv/bin/python scripts/lab/lab_run.py SEEDS key=value ..."
SEARCH = DOCS / "study" / "best_search" / "summary.csv"  # the afterstate grid, seeds 0-19
SEARCH_COMMAND = (
    "corridor-rl train -m agent.values=afterstate agent.alpha=0.5,0.7,0.9 "
    "agent.bandwidth=0.04,0.05,0.06 'seed=range(0,10)' hydra.sweep.dir=outputs/best_search "
    "(then the chosen α 0.9, h 0.04 on seeds 10-19), plotted with `corridor-rl plot "
    "outputs/best_search --out docs/study/best_search`"
)
LAB_OPTIONS = {  # the lab's flags, in words
    "mode": {1: "direction input"},
    "ep_replay": {1: "reverse episode replay"},
    "ep_alg2": {True: "(Algorithm 2 form)"},
    "cap_target": {True: "targets ≤ G"},
    "lower": {True: "values ≥ observed return"},
    "double": {True: "double estimator"},
    "tval": {True: "steps-to-go values"},
}


def lab_rows() -> str:
    """The lab's sweeps as a table (scripts/lab/results.jsonl, one line per sweep)."""
    if not LAB.is_file():
        return "(scripts/lab/results.jsonl is not there)"
    lines = ["| options (tuned settings unless noted) | seeds | median × optimum | range "
             "| failed late evaluations |", "|---|---|---:|---:|---:|"]  # fmt: skip
    for line in LAB.read_text().splitlines():
        row = json.loads(line)
        opts = row["opts"]
        words = [LAB_OPTIONS[k][v] for k, v in opts.items() if k in LAB_OPTIONS and
                 v in LAB_OPTIONS[k]]  # fmt: skip
        extra = [f"{k} {v}" for k, v in opts.items() if k in ("bandwidth", "gamma", "env")]
        tuned = "report settings" if "alpha" not in opts else ""
        name = ", ".join([*words, *extra, tuned] if [*words, *extra, tuned] != [] else [])
        lines.append(
            f"| {name.strip(', ') or 'none'} | {row['seeds']} | {row['median']:.2f} "
            f"| {row['lo']:.2f}-{row['hi']:.2f} | {row['late_fail']} |"
        )
    return "\n".join(lines)


def task_or_teacher(group: an.Group) -> str:
    if group.config.env.obstacles:
        return tb.task_name(group)
    return f"teacher {group.config.teacher.name}"


def section_learner(best, direction, tuned, tasks, continuous) -> str:
    """Section 9: the learner the ladder calls for, on unseen seeds, and what did not work."""
    arms = [best, direction, tuned, *tasks, *continuous]
    names = [
        "best: afterstates (`+experiment=best`)",
        "direction input (`+experiment=direction`)",
        "tuned (`+experiment=tuned`)",
        *[f"best, {task_or_teacher(g)}" for g in tasks],
        *["best continuous (`+experiment=best_continuous`)" for _ in continuous],
    ]  # fmt: skip
    table, summary = tb.results_table(arms, names)
    row = summary.set_index("arm")
    b = row.loc[names[0]]
    steps = {n: tb.env_steps_to(g, 1.2) for n, g in zip(names[:3], arms[:3], strict=True)}
    steps_line = "; ".join(
        f"{n.split(' (')[0]}: {v:,.0f} (median of the {k} of 20 seeds that get there)"
        if k
        else f"{n.split(' (')[0]}: never"
        for n, (v, k) in steps.items()
    )
    search = "[the grid's table](study/best_search/summary.csv)" if SEARCH.is_file() else ""
    late_b = int(b["seeds_goal_late"])
    d = row.loc[names[1]]
    if d["median_ratio"] > b["median_ratio"]:
        direction_line = (
            f"The direction input, the lab's best on the search seeds (median 1.10× on seeds "
            f"0-19), does not hold up on unseen ones: median {d['median_ratio']:.2f}×, worst seed "
            f"{d['worst_ratio']:.2f}×, {int(d['seeds_goal_late'])} of 20 seeds without a failed "
            "late evaluation; its narrow bandwidth fits the seeds it was chosen on."
        )
    else:
        direction_line = (
            f"The direction input has the lower median ({d['median_ratio']:.2f}×) but the "
            f"heavier tail (worst seed {d['worst_ratio']:.2f}×)."
        )
    better = int(sum(1 for g in [best] for f in an.group_final_steps(g) / g.optimal_steps
                     if f < 1.68))  # fmt: skip
    return f"""## 9. A learner near the optimum

The ladder (section 5) puts the loss in how the learned values rank the actions, not in what
the approximator can represent. Two changes of what HEDGER learns attack that, both options of
the same algorithm, off by default (docs/design.md §6.4-6.5): **afterstates**
(`agent.values=afterstate`: V over the position after the move, chosen by one-step lookahead
through the robot's own motion, so the twelve candidates of one choice share their neighbours)
and the **direction of motion** as the action input (`agent.action_input=direction`: Q over
(d, w, θ′), so every (θ, a) that moves alike shares its data). The best preset was searched on
seeds 0-19 only (`{SEARCH_COMMAND}`; {search}); the rows below are seeds 20-39, which no search
saw: `{SWEEP["best"].command}`, `{SWEEP["direction"].command}`,
`{SWEEP["best_obstacles"].command}`, `{SWEEP["best_scripted"].command}`.

{table}

Against the targets (seeds 20-39): the best learner's median is {b["median_ratio"]:.2f}× the
optimum (target ≤ 1.20×), its worst seed {b["worst_ratio"]:.2f}×; {better} of {int(b["seeds"])}
seeds do better than the supplied controller alone (1.68×) and {late_b} of {int(b["seeds"])}
reach the goal in every evaluation after round 40 (target 20). {direction_line} Training
steps until an evaluation first averages within 1.2× the optimum: {steps_line}.

Continuous actions: neither option takes real actions (the lookahead and the direction input
are over the lattice of turns), so `+experiment=best_continuous` is the tuned continuous preset
(target ≤ 1.15×: missed; section 8).

What did not work: the learning-rule lab (`{LAB_COMMAND}`, scripts/lab/: HEDGER re-implemented
with each option as a flag, through the package's seed streams and evaluation; with the report's
settings it reproduces the package's learner bit for bit on seeds 0 and 2) tried replay of
each episode's transitions in reverse after its round, optimality-tightening bounds (targets
capped at the goal reward, values raised to the return the episode achieved), van Hasselt's
double estimator, steps-to-go values and γ = 0.9, on top of the tuned settings:

{lab_rows()}

Replay and bounds raise the values' level but not how they rank the actions (the max over LWR
predictions still picks the ones that overshoot, and LWR is not a non-expansion: one seed's
replay diverged); the double estimator halves the data behind each estimate, which costs more
than removing the max's bias gains; steps-to-go values are poisoned by the fallback value
where HEDGER refuses. Changing the inputs is what worked: what the learner has to rank must be
predicted from shared data.
"""


def bullets(lines: list[str]) -> str:
    return "\n".join(f"- {line}" for line in lines)


# -- the peers (docs/design.md §8): Stable-Baselines3's DQN and SAC, `make study-peers` ----------
PEER_SWEEPS = [
    Sweep("peers_dqn", "Stable-Baselines3's DQN"),
    Sweep("peers_sac", "Stable-Baselines3's SAC, continuous actions"),
]
PEER_SWEEP = {s.name: s for s in PEER_SWEEPS}
PEERS_START, PEERS_END = "<!-- study:peers -->", "<!-- /study:peers -->"
REPORT_ROUNDS = 80  # the report's budget: the peers' first 80 rounds are their 80-round row
NEAR = 1.5  # the long budget's goal, × the optimum


def peer_name(group: an.Group) -> str:
    kind = group.config.agent.name
    if kind == "dqn":
        return "Stable-Baselines3 DQN"
    if kind == "sac":
        return "Stable-Baselines3 SAC (real u)"
    return tb.arm_name(group) if group.config.env.actions == "discrete" else "HEDGER, real u"


def truncated(group: an.Group, rounds: int) -> an.Group:
    """The group as it stood after `rounds` rounds (eval.csv rows up to that round): what a run
    of that many rounds would have written, since nothing before it depends on the budget."""
    runs = [dataclasses.replace(r, eval=r.eval[r.eval["round"] <= rounds]) for r in group.runs]
    return an.Group(group.label, runs)


def env_steps_by_round(run: an.Run) -> pd.Series:
    """Training's environment steps used up to each round (round 0: none), from train.csv."""
    train = pd.read_csv(run.path / "train.csv")
    steps = train.set_index("round")["steps"].cumsum()
    return pd.concat([pd.Series({0: 0}), steps])


def seed_facts(run: an.Run) -> dict:
    """One seed's numbers for the peers' tables."""
    optimum = run.optimal_steps
    per_eval = run.eval.groupby("round")["steps"].mean()
    used = env_steps_by_round(run)
    upto = run.eval[run.eval["round"] <= REPORT_ROUNDS]
    within = per_eval.index[per_eval.to_numpy() <= NEAR * optimum]
    first = int(within[0]) if len(within) else None
    last = int(per_eval.index.max())
    return {
        "final80": final_steps(upto["round"], upto["steps"]),
        "steps80": int(used[min(REPORT_ROUNDS, last)]),
        "first": first,
        "steps_first": int(used[first]) if first is not None else None,
        "last": last,
        "steps_last": int(used[last]),
        "final_end": final_steps(run.eval["round"], run.eval["steps"]),
    }


def group_rounds(group: an.Group) -> int:
    return group.config.schedule.total


def wall_minutes(group: an.Group) -> str:
    walls = [r.summary["wall_s"] / 60 for r in group.runs]
    return f"{np.median(walls):.0f} min a seed (median; {min(walls):.0f}-{max(walls):.0f})"


def short_row(name: str, facts: list[dict], opt: float) -> str:
    """A row of the 80-round table, over the seeds that reached round 80."""
    if not facts:
        return f"| {name} | 0 | – | – | – | – |"
    final = np.array([f["final80"] for f in facts])
    low, high = an.bootstrap_ci(final)
    s80 = np.array([f["steps80"] for f in facts])
    return (
        f"| {name} | {len(facts)} | {final.mean():.1f} [{tb.fmt(float(low))}, "
        f"{tb.fmt(float(high))}] | {np.median(final) / opt:.2f} | {an.iqm(final) / opt:.2f} "
        f"| {np.median(s80):,.0f} [{s80.min():,}, {s80.max():,}] |"
    )


def listed(values: list) -> str:
    """Each seed's value (None: never), or for many seeds the median [min, max] of those that
    have one and how many do not."""
    if len(values) <= 5:
        return ", ".join("never" if v is None else f"{v:,}" for v in values)
    have = [v for v in values if v is not None]
    never = f"; never: {len(values) - len(have)}" if len(have) < len(values) else ""
    if not have:
        return "never"
    return f"median {np.median(have):,.0f} [{min(have):,}, {max(have):,}]{never}"


def ms_per_transition(sweep: Sweep) -> str:
    """Wall time per training transition (evaluations included) over the sweep's runs so far."""
    wall = steps = 0.0
    for train_csv in sweep.runs.glob("*/train.csv"):
        train = pd.read_csv(io.StringIO(complete_text(train_csv)))
        if not train.empty:
            wall, steps = wall + float(train["wall_s"].iloc[-1]), steps + train["steps"].sum()
    return f"{1000 * wall / steps:.0f} ms" if steps else "–"


def peer_rows(arms: list[tuple[str, an.Group]]) -> tuple[str, str]:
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
        full = [f for f in facts if f["last"] >= REPORT_ROUNDS or f["last"] == group_rounds(group)]
        if len(full) < len(facts):  # the step cap ended a seed before round 80
            name_80 = f"{name} ({len(facts) - len(full)} seed(s) stopped by the cap before 80)"
        else:
            name_80 = name
        short.append(short_row(name_80, full, opt))
        firsts = listed([f["first"] for f in facts])
        to_first = listed([f["steps_first"] for f in facts])
        lasts = listed([f["last"] for f in facts])
        reached = sum(f["first"] is not None for f in facts)
        ran = np.median([f["steps_last"] for f in facts])
        end = np.median([f["final_end"] for f in facts]) / opt
        long.append(
            f"| {name} | {len(facts)} | {reached} | {firsts} | {to_first} | {lasts} "
            f"| {ran:,.0f} | {end:.2f} |"
        )
    return "\n".join(short), "\n".join(long)


def env_steps_figure(arms: list[tuple[str, an.Group]], path: Path) -> Path:
    """Steps to goal against the environment steps training used: a thin line per seed, and
    the mean over seeds (at each evaluation round that every seed reached) as a thick one."""
    ax = pl.new_figure(7.5, 4.6).add_subplot()
    for i, (name, group) in enumerate(arms):
        color = f"C{i % 10}"
        xs, ys = [], []
        for run in group.runs:
            per_eval = run.eval.groupby("round")["steps"].mean().drop(index=0)  # none used yet
            used = env_steps_by_round(run).reindex(per_eval.index)
            ax.plot(used, per_eval, color=color, alpha=0.25, linewidth=0.8)
            xs.append(used)
            ys.append(per_eval)
        x, y = pd.concat(xs, axis=1).dropna(), pd.concat(ys, axis=1).dropna()
        common = x.index.intersection(y.index)
        seeds = len(group.runs)
        ax.plot(
            x.loc[common].mean(axis=1),
            y.loc[common].mean(axis=1),
            color=color,
            linewidth=2,
            marker="o",
            markersize=3,
            label=f"{name} ({seeds} seed{'' if seeds == 1 else 's'})",
        )
    opt = arms[0][1].optimal_steps
    ax.axhline(opt, color="black", linestyle="--", linewidth=1, label=f"optimum ({opt:g} steps)")
    ax.axhline(NEAR * opt, color="0.5", linestyle=":", linewidth=1, label="1.5× the optimum")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_yticks([opt, 100, 200, 500, 1000, 2000])
    ax.set_xlabel("environment steps used by training (both phases)")
    ax.set_ylabel("steps to goal (mean of 5 evaluation episodes)")
    ax.set_title("Steps to goal against the environment steps each learner used")
    ax.legend(fontsize=8)
    return pl.save(ax.figure, path)


def incomplete_runs(sweep: Sweep) -> list[dict]:
    """The sweep's runs without summary.json (still running, or stopped): how far each got."""
    rows = []
    for train_csv in sorted(sweep.runs.glob("*/train.csv")):
        run_dir = train_csv.parent
        if (run_dir / "summary.json").exists():
            continue
        config = OmegaConf.load(run_dir / ".hydra" / "config.yaml")
        train = pd.read_csv(io.StringIO(complete_text(train_csv)))
        evals = pd.read_csv(io.StringIO(complete_text(run_dir / "eval.csv")))
        if train.empty:
            continue
        per_eval = evals.groupby("round")["steps"].mean()
        rows.append(
            {
                "seed": int(config.seed),
                "round": int(train["round"].max()),
                "env_steps": int(train["steps"].sum()),
                "minutes": float(train["wall_s"].iloc[-1]) / 60,
                "evals": ", ".join(f"{r}: {v:.0f}" for r, v in per_eval.items()),
            }
        )
    return rows


def sweep_setting(name: str, key: str):
    """A schedule setting of a peers sweep, from its file (conf/sweep/NAME.yaml)."""
    return OmegaConf.load(ROOT / "conf" / "sweep" / f"{name}.yaml").schedule[key]


def section_peers(report, tuned, dqn, sac, walls: dict[str, float]) -> str:
    """docs/study.md §10. `dqn`, `sac`: their groups of completed runs, or None when none has
    completed; runs that have not completed are listed with how far they got."""
    learners = [(tb.arm_name(report), report), ("HEDGER, tuned", tuned)]
    peers = [(peer_name(g), g) for g in (dqn, sac) if g is not None]
    short, long = peer_rows(learners + peers)
    tb.curves_figure(
        [report, tuned, *(truncated(g, REPORT_ROUNDS) for _, g in peers)],
        [name for name, _ in learners + peers],
        FIGURES / "peers_curves.png",
        "Figure 4 with the peers: the first 80 rounds",
    )
    best = groups_of(SWEEP["best"])  # the best learner's curve beside them, when it has run
    best_arm = [("HEDGER over afterstates (best)", best[0])] if best else []
    env_steps_figure(learners + best_arm + peers, FIGURES / "peers_env_steps.png")
    d, s = DQNConfig(), SACConfig()
    timing = ", ".join(f"{name} {walls[name] / 60:.0f} min" for name in PEER_SWEEP if name in walls)
    counts = ", ".join(
        f"{kind} {0 if g is None else len(g.runs)} (" + (wall_minutes(g) if g else "–") + ")"
        for kind, g in (("DQN", dqn), ("SAC", sac))
    )
    partial = [
        f"| {kind} | {r['seed']} | {r['round']} | {r['env_steps']:,} | {r['minutes']:.0f} "
        f"| {r['evals']} |"
        for kind, name in (("DQN", "peers_dqn"), ("SAC", "peers_sac"))
        for r in incomplete_runs(PEER_SWEEP[name])
    ]
    partial_text = (
        "\n".join(
            [
                "Runs not completed when this page was written (no summary.json; they are in no "
                "table or figure above), with how far they had got:",
                "",
                "| peer | seed | last round | environment steps | minutes "
                "| mean steps of each evaluation (round: steps) |",
                "|---|---:|---:|---:|---:|---|",
                *partial,
            ]
        )
        if partial
        else "Every run of both sweeps completed."
    )
    return f"""{PEERS_START}
## 10. Peers: Stable-Baselines3's DQN and SAC through the same experiment

`make study-peers` (`{PEER_SWEEP["peers_dqn"].command}`, and the same for `peers_sac`): what a
user would pick instead of HEDGER, run through this project's experiment (docs/design.md §8):
the same seed streams, the supplied teacher for 30 rounds (every transition into the peer's
replay buffer, the peer training as it watches), then the peer driving; the same evaluations
(greedy Q for DQN, SAC's deterministic action; 5% noise; the project's bump avoidance). Each
peer run is one long budget: up to 1,000 rounds, stopped at the first evaluation from round 80
on within 1.5× the optimum, or at the first evaluation once training has taken
{sweep_setting("peers_dqn", "max_env_steps"):,} (DQN) or
{sweep_setting("peers_sac", "max_env_steps"):,} (SAC) environment steps. Its first 80 rounds
are its 80-round row: nothing in them depends on the budget. HEDGER's rows are the report's
sweep (seeds 0-19) and the tuned preset (seeds 20-39), 80 rounds each.

Settings (corridor_rl/learn/config.py): DQN: RL Zoo's tuned MountainCar-v0 (learning rate
{d.learning_rate:g}, buffer {d.buffer_size:,}, learning starts {d.learning_starts:,}, batch
{d.batch_size}, train every {d.train_freq} transitions with {d.gradient_steps} gradient steps,
networks {"×".join(map(str, d.net_arch))}), except γ = {d.gamma:g} (the project's; RL Zoo
0.98), the target network every {d.target_update_interval} transitions (RL Zoo 5,000, which an
80-round run would reach about twice), and ε = 0.1 in phase two, the project's (SB3's ε decays
from 1, a random start that phase one's teacher stands in for). SAC: SB3's defaults, unchanged
(learning rate {s.learning_rate:g}, batch {s.batch_size}, one gradient step per transition,
networks {"×".join(map(str, s.net_arch))}, entropy coefficient {s.ent_coef}), exploring with
its own stochastic policy. torch runs on one thread, seeded from the run's seed.

Seeds completed: {counts}; not 20. Every SAC transition costs a gradient step (batch 256),
DQN's half of one (batch 128), and a failed round is 2,000 transitions; on this shared machine
(2 cores, load 8-14 from other jobs) a training transition cost, evaluations included, DQN
{ms_per_transition(PEER_SWEEP["peers_dqn"])} and SAC {ms_per_transition(PEER_SWEEP["peers_sac"])}
on average. Wall time of the sweeps: {timing or "not timed from nothing"}.

### The report's budget: 80 rounds

{short}

### The long budget: up to 1,000 rounds, or the first evaluation within 1.5× the optimum

HEDGER's rows here are its 80 rounds (it was not run longer); "never" means not within 80.

{long}

{partial_text}

![Figure 4 with the peers](study/peers_curves.png)

Rounds hide what a peer's failed episodes cost: each one runs to the 2,000-step cut-off. The
same runs against the environment steps training used:

![Steps to goal against environment steps](study/peers_env_steps.png)
{PEERS_END}
"""


def peer_headline_rows(dqn, sac) -> list[str]:
    rows = []
    for group in (dqn, sac):
        if group is None:
            continue
        facts = [seed_facts(r) for r in group.runs]
        final = np.array([f["final80"] for f in facts if f["last"] >= REPORT_ROUNDS])
        if len(final) == 0:
            continue
        opt = group.optimal_steps
        low, high = an.bootstrap_ci(final)
        rows.append(
            f"| {peer_name(group)}, 80 rounds (`agent={group.config.agent.name}`, "
            f"{len(final)} seed{'' if len(final) == 1 else 's'}) | {np.median(final) / opt:.2f} "
            f"| {final.mean() / opt:.2f} [{tb.fmt(float(low) / opt, 2)}, "
            f"{tb.fmt(float(high) / opt, 2)}] "
            f"| {an.iqm(final) / opt:.2f} |"
        )
    return rows


def peer_groups() -> tuple[an.Group | None, an.Group | None] | None:
    """The DQN and SAC groups of completed runs (None for a sweep without any); None when
    neither sweep has started."""
    if not any(s.runs.is_dir() for s in PEER_SWEEPS):
        return None
    return tuple(
        groups_of(s)[0] if any(s.runs.rglob("summary.json")) else None for s in PEER_SWEEPS
    )


def write_peers(walls: dict[str, float]) -> None:
    """`--only peers`: the peers' section of docs/study.md (replaced between its markers, or
    added at the end) and their rows in README's headline table."""
    peers = peer_groups()
    if peers is None:
        raise SystemExit(f"study: no peer runs under {RUNS}")
    report, tuned = groups_of(SWEEP["report"])[0], groups_of(SWEEP["tuned"])[0]
    section = section_peers(report, tuned, *peers, walls)
    text = REPORT.read_text() if REPORT.is_file() else ""
    if PEERS_START in text:
        before, rest = text.split(PEERS_START, 1)
        text = before + section.strip() + rest.split(PEERS_END, 1)[1]
    else:
        text = text.rstrip() + "\n\n" + section
    REPORT.write_text(text)
    readme = ROOT / "README.md"
    lines = readme.read_text().splitlines()
    if HEADLINE_END in lines and REPORT == ROOT / "docs" / "study.md":
        lines = [x for x in lines if not x.startswith("| Stable-Baselines3")]
        end = lines.index(HEADLINE_END)
        lines[end:end] = peer_headline_rows(*peers)
        readme.write_text("\n".join(lines) + "\n")


# -- the report -------------------------------------------------------------------------------
def write_report(walls: dict[str, float]) -> None:
    by = {s.name: groups_of(s) for s in SWEEPS}
    ablation, phases = by["ablation"], by["phases"]
    report = by["report"][0]
    tuned = by["tuned"][0]
    trials_path = ROOT / "outputs" / "tune" / "default" / "trials.csv"  # `corridor-rl tune`
    trials, runs = None, None
    kept = FIGURES / "tuning" / "trials.csv"  # the search's own files, as the last study kept them
    if not trials_path.is_file() and kept.is_file():
        trials = pd.read_csv(kept)
        runs = len(pd.read_csv(kept.with_name("runs.csv")))
    if trials_path.is_file():
        trials = pd.read_csv(trials_path)
        (FIGURES / "tuning").mkdir(parents=True, exist_ok=True)
        for name in ("trials.csv", "runs.csv", "best.yaml", "optimization_history.png"):
            if trials_path.with_name(name).is_file():
                shutil.copy(trials_path.with_name(name), FIGURES / "tuning" / name)
        if trials_path.with_name("runs.csv").is_file():
            runs = len(pd.read_csv(trials_path.with_name("runs.csv")))
    guard = guarded
    sections = [
        guard(by, "1. Safe approximation works", ("ablation",), lambda: section_ablation(ablation)),
        guard(by, "2. Two-phase learning", ("phases",), lambda: section_phases(phases)),
        guard(by, "3. Close to optimal, and better than its teacher?", ("controllers", "tabular"),
          lambda: section_baselines(report, tuned, by["controllers"], by["tabular"])),
        section_tuned(tuned, trials, runs),
        section_ladder({"the report's settings": report, "tuned": tuned}),
        guard(by, "6. Teachers: does a better teacher make a better learner?",
          ("teachers", "controllers"), lambda: section_teachers(by["teachers"], by["controllers"])),
        guard(by, "7. Harder tasks: obstacles", ("obstacles",),
          lambda: section_obstacles(by["obstacles"])),
        guard(by, "8. Continuous actions", ("continuous_study",),
          lambda: section_continuous(by["continuous_study"])),
        guard(by, "9. A learner near the optimum", ("best", "direction"), lambda: section_learner(
            best=by["best"][0],
            direction=by["direction"][0],
            tuned=tuned,
            tasks=by["best_obstacles"] + by["best_scripted"],
            continuous=[g for g in by["continuous_study"] if g.config.env.actions == "continuous"],
        )),
    ]  # fmt: skip
    runs = sum(len(g.runs) for groups in by.values() for g in groups)
    study = {name: walls[name] for name in SWEEP if name in walls}  # `make study`'s own sweeps
    timing = ", ".join(f"{name} {seconds / 60:.1f} min" for name, seconds in study.items())
    timing += (
        f"; {sum(study.values()) / 60:.1f} min in all, each sweep timed when it ran from nothing"
    )
    untimed = [name for name in SWEEP if name not in walls and by[name]]
    if untimed:  # run with the same command before this `make study`, which kept them
        timing += f" ({', '.join(untimed)}: run before it with the same commands, not timed)"
    ladders = [f"{name[7:]} {walls[name]:.0f} s" for name in walls if name.startswith("ladder ")]
    if ladders:
        timing += f"; the ladders {', '.join(ladders)} (reusing ladder.csv files already made)"
    header = f"""# The study: does the report's conclusion hold?

Generated by `make study` (`scripts/study.py`) from {runs} runs; every table below is computed
from the runs' own files by `corridor_rl/report/analysis.py`, the code behind `corridor-rl plot`.
Final steps to goal are each seed's mean over its last three evaluations (5 episodes each, 5%
action noise); intervals are 95% percentile bootstraps over seeds (10,000 resamples, seeded);
IQM is the 25%-trimmed mean; P(A < B) is the probability that a seed of A needs fewer final
steps than a seed of B, ties counted half (rliable's probability of improvement), with a
bootstrap interval. The optimum is the straight-line 71 steps.

Wall time of this `make study` on this machine: {timing}.
"""
    table = headline(report, tuned, by["controllers"], by["tabular"], by["best"])
    peers = peer_groups()  # `make study-peers` ran: its section and rows stay in the report
    if peers is not None:
        sections.append(section_peers(report, tuned, *peers, walls))
        table += "\n" + "\n".join(peer_headline_rows(*peers))
    REPORT.write_text(header + "\n## Headline\n\n" + table + "\n\n" + "\n".join(sections))
    update_readme(table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fresh", action="store_true", help="delete outputs/study first")
    parser.add_argument("--only", nargs="*", help="run only these sweeps (no report)")
    parser.add_argument(
        "--report-only", action="store_true", help="write docs/study.md from the runs there are"
    )
    parser.add_argument("--runs", type=Path, default=RUNS, help="where the runs go")
    parser.add_argument("--docs", type=Path, default=DOCS, help="where study.md goes")
    parser.add_argument(
        "--set", nargs="*", default=[], metavar="OVERRIDE", help="added to every sweep"
    )
    args = parser.parse_args()
    configure(args.runs, args.docs)
    if args.fresh and RUNS.exists():
        shutil.rmtree(RUNS)
    FIGURES.mkdir(parents=True, exist_ok=True)
    walls_path = RUNS / "walls.json"
    walls = json.loads(walls_path.read_text()) if walls_path.is_file() else {}
    peers_only = args.only == ["peers"]  # `make study-peers`: HEDGER's two reference sweeps too
    if peers_only:
        chosen = [SWEEP["report"], SWEEP["tuned"], *PEER_SWEEPS]
    else:
        everything = SWEEPS + PEER_SWEEPS
        chosen = [s for s in SWEEPS if not args.only] + [
            s for s in everything if args.only and s.name in args.only
        ]
    if args.report_only:
        chosen = []
    start = time.perf_counter()
    for sweep in tqdm(chosen, desc="study", unit="sweep"):
        fresh = not any(sweep.runs.rglob("summary.json"))
        seconds = run_sweep(sweep, args.set)
        if fresh:  # a sweep's time from nothing; a resumed one only redraws
            walls[sweep.name] = seconds
            walls_path.write_text(json.dumps(walls, indent=2))
    for name in LADDER_ARMS:
        if not args.report_only and not peers_only and (not args.only or name in args.only):
            walls[f"ladder {name}"] = run_ladder(SWEEP[name])
            walls_path.write_text(json.dumps(walls, indent=2))
    if peers_only:
        write_peers(walls)
    elif not args.only:
        names = {s.name for s in SWEEPS} | {f"ladder {n}" for n in LADDER_ARMS}
        write_report({k: v for k, v in walls.items() if k in names or k.startswith("peers")})
    print(f"wrote {REPORT} in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
