"""The numbers behind each section of the study (docs/study.md), for its template.

Each function takes a section's groups of runs and returns what the section's prose needs: its
tables (from `report.tables`), the numbers its sentences quote, and the comparisons
(`tables.Comparison`) whose verdicts choose those sentences, so that a regenerated study whose
numbers moved says what the new numbers say. Words belong to the template
(scripts/study.md.j2); nothing here is a result.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from corridor_rl.report import analysis as an
from corridor_rl.report import ladder as ld
from corridor_rl.report import tables as tb
from corridor_rl.sim.config import EnvConfig


def first_of(by: dict[str, list[an.Group]]):
    """sweep name -> its first group, or None when it has none."""
    return lambda name: by[name][0] if by.get(name) else None  # noqa: E731


def table_cells(group: an.Group) -> int:
    a = group.config.agent
    return a.bins_d * a.bins_w * a.bins_theta


def is_continuous(group: an.Group) -> bool:
    return group.config.env.actions == "continuous"


def facts(group: an.Group) -> dict:
    """A group's row of `analysis.summarize`, as a dict."""
    return an.summarize([group]).iloc[0].to_dict()


def ablation(groups: list[an.Group]) -> dict:
    names = [tb.ablation_name(g) for g in groups]
    table, _ = tb.results_table(groups, names)
    by = dict(zip(names, groups, strict=True))
    on = next(g for g in groups if g.config.agent.ivh and g.config.agent.q_bounds)
    on_name = tb.ablation_name(on)
    others = {n: tb.compare(on, g, on_name, n) for n, g in by.items() if g is not on}
    late = {n: tb.late_success(g) for n, g in by.items()}
    hull_off = [n for n, g in by.items() if not g.config.agent.ivh]
    bounds_off = next(
        n for n, g in by.items() if g.config.agent.ivh and not g.config.agent.q_bounds
    )
    return {
        "table": table,
        "lines": [c.line for c in others.values()],
        "late": late,
        "hull": [others[n] for n in hull_off],  # the hull-on arm against each hull-off arm
        "hull_off_late": max(late[n] for n in hull_off),
        "bounds": others[bounds_off],
    }


def phases(groups: list[an.Group], report: an.Group | None) -> dict:
    names = [tb.arm_name(g) for g in groups]
    table, _ = tb.results_table(groups, names)
    by = dict(zip(names, groups, strict=True))
    first = {n: g.config.schedule.phase1_rounds for n, g in by.items()}
    scratch = next(n for n in names if first[n] == 0)
    taught = [n for n in names if first[n]]
    fewest, most = min(taught, key=first.get), max(taught, key=first.get)
    split = report.config.schedule if report else None
    own = next((n for n in taught if split and by[n].config.schedule == split), most)
    return {
        "table": table,
        "lines": [tb.improvement_line(by[n], by[scratch], n, scratch) for n in taught],
        "scratch": {"name": scratch, **facts(by[scratch]), "late": tb.late_success(by[scratch])},
        "taught": [tb.compare(by[n], by[scratch], n, scratch) for n in taught],
        "fewest": {"rounds": first[fewest], **facts(by[fewest])},
        "own": first[own],
        "most": first[most],
        "own_most": tb.compare(
            by[own], by[most], own.removeprefix("HEDGER "), most.removeprefix("HEDGER ")
        ),
    }


def baselines(report, tuned, controllers, tabular) -> dict:
    groups = [report, tuned, *controllers, *tabular]
    names = [
        f"HEDGER, report settings (seeds {tb.seed_range(report)})",
        f"HEDGER, tuned (seeds {tb.seed_range(tuned)})",
        *[tb.arm_name(g) for g in controllers],
        *[tb.arm_name(g) for g in tabular],
    ]
    table, summary = tb.results_table(groups, names)
    supplied = next(g for g in controllers if g.config.agent.controller == "supplied")
    scripted = next(g for g in controllers if g.config.agent.controller == "scripted")
    coarse, finest = min(tabular, key=table_cells), max(tabular, key=table_cells)
    teacher = float(an.group_final_steps(supplied).mean())
    return {
        "table": table,
        "lines": [
            tb.improvement_line(report, supplied, "HEDGER report", "supplied controller"),
            tb.improvement_line(tuned, supplied, "HEDGER tuned", "supplied controller"),
            tb.improvement_line(tuned, report, "HEDGER tuned", "HEDGER report"),
            *[tb.improvement_line(report, t, "HEDGER report", tb.arm_name(t)) for t in tabular],
        ],
        "optimum": report.optimal_steps,
        "scripted_steps": float(an.group_final_steps(scripted).mean()),
        "teacher_steps": teacher,
        "beats_report": int((an.group_final_steps(report) < teacher).sum()),
        "beats_tuned": int((an.group_final_steps(tuned) < teacher).sum()),
        "report_seeds": len(report.runs),
        "tuned_seeds": len(tuned.runs),
        "report_median": float(summary["median_ratio"].iloc[0]),
        "over_supplied": tb.compare(report, supplied, "report", "supplied"),
        "over_scripted": tb.compare(report, scripted, "report", "scripted"),
        "over_coarse": tb.compare(report, coarse, "report", "coarse"),
        "coarse": tb.arm_name(coarse),
        "finest": {"name": tb.arm_name(finest), **facts(finest)},
    }


def tuned(group: an.Group, trials: pd.DataFrame | None, runs: int | None, preset: str) -> dict:
    search = None
    if trials is not None:
        pruner = trials[trials["stopped_by"] == "pruner"]["seeds"].value_counts().sort_index()
        search = {
            "trials": len(trials),
            "runs": runs,
            "pruned": int(pruner.sum()),
            "stopped": ", ".join(f"{n} after {k} seeds" for k, n in pruner.items()),
            "timed_out": int((trials["stopped_by"] == "time limit").sum()),
            "complete": int(trials["state"].value_counts().get("COMPLETE", 0)),
        }
    return {
        "search": search,
        "preset": preset.strip(),
        "seed_range": tb.seed_range(group),
        **facts(group),
    }


def ladder_summary(group: an.Group) -> pd.DataFrame:
    frames = {r.path: pd.read_csv(r.path / ld.LADDER_FILE) for r in group.runs}
    return ld.summarize_ladder([group], frames)


def ladder(arms: dict[str, an.Group]) -> dict:
    """The ladder over each arm's seeds; `missing`: the arms whose ladder is not climbed yet."""
    missing = [
        n for n, g in arms.items() if not all((r.path / ld.LADDER_FILE).is_file() for r in g.runs)
    ]
    if missing:
        return {"missing": missing}
    blocks, lost = [], []
    for name, group in arms.items():
        summary = ladder_summary(group)
        summary["group"] = name
        blocks.append(summary)
        by = summary.set_index("rung")["median_ratio"]
        total = by[3] - by[0]
        lost.append(
            {
                "name": name,
                "total": total,
                "planner": by[0],
                "exact": by[1],
                "recovered": (by[3] - by[1]) / total,
                "approximator": (by[1] - by[0]) / total,
            }
        )
    first = next(iter(arms))
    rungs = blocks[0].set_index("rung")
    return {
        "missing": [],
        "table": ld.markdown_ladder(pd.concat(blocks)),
        "lost": lost,
        "rung": {int(k): v for k, v in rungs.to_dict("index").items()},
        "recovered": lost[0]["recovered"],
        "first": first,
    }


def teachers(
    groups: list[an.Group],
    controllers: list[an.Group],
    names: dict[str, str],
    root: Path,
    figure: Path,
) -> dict:
    from corridor_rl.learn.demos import load_path

    by = {g.config.teacher.name: g for g in groups}
    order = [t for t in names if t in by]
    table, summary = tb.results_table([by[t] for t in order], [names[t] for t in order])
    own = {c.config.agent.controller: float(an.group_final_steps(c).mean()) for c in controllers}
    demo_file = by["demos"].config.teacher.path if "demos" in by else None
    if demo_file:
        own["demos"] = float(np.mean([e.steps for e in load_path(root / demo_file).episodes]))
    optimum = groups[0].optimal_steps
    rows = []
    for t in order:
        final = an.group_final_steps(by[t])
        mine = own.get(t, float("nan"))
        rows.append(
            {
                "name": names[t],
                "own": mine,
                "own_ratio": mine / optimum,
                "median": float(np.median(final)) / optimum,
                "better": int((final < mine).sum()),
                "seeds": len(final),
            }
        )
    end = by["supplied"].config.schedule.phase1_rounds
    tb.curves_figure(
        [by[t] for t in order],
        [names[t] for t in order],
        figure,
        "Phase one's teacher, the report's settings",
    )
    medians = dict(zip(order, summary["median_ratio"], strict=True))
    return {
        "table": table,
        "rows": rows,
        "lines": [tb.improvement_line(by[a], by[b], a, b) for a in order for b in order if a < b],
        "end": end,
        "phase_one": {t: float(an.steps_table(by[t])[end].mean()) for t in order},
        "demo_file": demo_file,
        "scripted": {
            "own": own["scripted"] / optimum,
            "median": medians["scripted"],
            "better": rows[order.index("scripted")]["better"],
        },
        "scripted_supplied": tb.compare(by["scripted"], by["supplied"], "scripted", "supplied"),
        "best": min(medians, key=medians.get),
        "best_learner": min(medians.values()),
    }


def obstacles(groups: list[an.Group], report: an.Group | None, tuned: an.Group | None) -> dict:
    base = report.config.agent.alpha if report else 0.2

    def label(g: an.Group) -> str:
        alpha = g.config.agent.alpha
        return "report settings" if alpha == base else f"tuned (α {alpha:g})"

    names = [f"{tb.task_name(g)}, {label(g)}" for g in groups]
    table, summary = tb.results_table(groups, names)
    tasks = {}
    for g in groups:
        tasks.setdefault(tb.task_name(g), {})[label(g)] = g
    lines = [
        tb.improvement_line(arms[t], arms["report settings"], f"{task} tuned", f"{task} report")
        for task, arms in tasks.items()
        if "report settings" in arms
        for t in arms
        if t != "report settings"
    ]
    rows = {n: r for n, r in zip(names, summary.to_dict("records"), strict=True)}
    pillar = tasks.get("pillar", {}).get("report settings")
    return {
        "table": table,
        "lines": lines,
        "rows": rows,
        "tuned_alpha": next(
            (g.config.agent.alpha for g in groups if label(g) != "report settings"), None
        ),
        "tuned_label": next(
            (t for arms in tasks.values() for t in arms if t != "report settings"), None
        ),
        "optimal": sorted({int(g.optimal_steps) for g in groups}),
        "seeds": tb.seed_range(groups[0]),
        "pillar": tb.compare(pillar, report, "pillar", "corridor") if pillar and report else None,
        "report_median": facts(report)["median_ratio"] if report else None,
        "tuned_median": facts(tuned)["median_ratio"] if tuned else None,
        "closest": min(summary["median_ratio"]),
    }


def continuous(groups: list[an.Group], figure: Path) -> dict:
    names = [
        f"continuous, tuned (α {g.config.agent.alpha:.1f})"
        if is_continuous(g)
        else "discrete, report settings"
        for g in groups
    ]
    table, _ = tb.results_table(groups, names)
    by = dict(zip(names, groups, strict=True))
    cont = next(n for n in names if is_continuous(by[n]))
    disc = next(n for n in names if not is_continuous(by[n]))
    tb.curves_figure(groups, names, figure, "Continuous actions (Brent's method) against discrete")
    return {
        "table": table,
        "seeds": tb.seed_range(groups[0]),
        "alpha": by[cont].config.agent.alpha,
        "compare": tb.compare(by[cont], by[disc], "continuous tuned", "discrete report"),
    }


def lab(path: Path, options: dict, direction_bandwidth: float) -> dict | None:
    """The learning-rule lab's sweeps (one JSON line each), worded by `options`; the tuned
    baseline's median, the options that did not beat it, and the direction input at the
    direction preset's bandwidth over every search seed the lab ran it on."""
    if not path.is_file():
        return None
    rows, chosen = [], []
    for line in path.read_text().splitlines():
        row = json.loads(line)
        opts = row["opts"]
        words = [options[k][v] for k, v in opts.items() if k in options and v in options[k]]
        extra = [f"{k} {v}" for k, v in opts.items() if k in ("bandwidth", "gamma", "env")]
        tuned = "report settings" if "alpha" not in opts else ""
        name = ", ".join([*words, *extra, tuned]).strip(", ") or "none"
        rows.append(
            {
                **row,
                "name": name,
                "flags": [k for k in opts if k in options and opts[k]],
                "tuned": "alpha" in opts,
                "env": opts.get("env"),
            }
        )
        if (
            opts.get("mode") == 1
            and opts.get("bandwidth") == direction_bandwidth
            and "env" not in opts
            and int(row["seeds"].split("-")[-1]) < 20
        ):
            chosen.append(row)
    base = next(
        r
        for r in rows
        if r["tuned"] and not r["flags"] and not r["env"] and "gamma" not in r["opts"]
    )
    tried = [
        r
        for r in rows
        if r["tuned"] and not r["env"] and r is not base and r["opts"].get("mode") != 1
    ]
    ratios = [x for r in chosen for x in r.get("ratios", [])]
    seeds = sorted({s for r in chosen for s in r["seeds"].split("-")}, key=int)
    return {
        "rows": rows,
        "base": base["median"],
        "failed": [r["name"] for r in tried if r["median"] >= base["median"]],
        "beat": [r["name"] for r in tried if r["median"] < base["median"]],
        "direction": {"median": float(np.median(ratios)), "seeds": f"{seeds[0]}-{seeds[-1]}"}
        if ratios
        else None,
    }


def learner(
    best, direction, tuned, tasks, continuous, scratch, real_q, supplied, names, figure
) -> dict:
    """Section 9: the best learner and its variants on unseen seeds; `scratch` are the best
    learner's runs without a teacher, each compared with the taught runs of its task."""
    arms = [best, direction, tuned, *tasks, *continuous, *scratch]
    table, summary = tb.results_table(arms, names)
    row = summary.set_index("arm")
    steps = []
    reached = [(names[i], arms[i]) for i in range(3)]
    if continuous:
        reached.append((names[3 + len(tasks)], continuous[0]))
    for name, group in reached:
        median, seeds = tb.env_steps_to(group, 1.2)
        steps.append(
            {"name": name.split(" (")[0], "steps": median, "seeds": seeds, "of": len(group.runs)}
        )
    supplied_ratio = facts(supplied)["median_ratio"]
    ratios = an.group_final_steps(best) / best.optimal_steps
    taught = {tb.task_name(g): g for g in [best, *tasks] if g.config.teacher.name == "supplied"}
    without = []
    for group, name in zip(scratch, names[len(names) - len(scratch) :], strict=True):
        task = tb.task_name(group)
        with_teacher = taught.get(task)
        without.append(
            {
                **row.loc[name].to_dict(),
                "task": task,
                "cutoff": group.config.env.max_steps,
                "compare": None
                if with_teacher is None
                else tb.compare(with_teacher, group, "taught", "from scratch"),
            }
        )
    if scratch:
        pairs = [(g, taught.get(tb.task_name(g))) for g in scratch]
        shown = [x for pair in pairs for x in pair if x is not None]
        alone = {id(g) for g in scratch}
        labels = [
            f"{tb.task_name(g)}, {'no teacher' if id(g) in alone else 'taught'}" for g in shown
        ]
        tb.curves_figure(shown, labels, figure, "The best learner with and without the teacher")
    return {
        "table": table,
        "best": row.loc[names[0]].to_dict(),
        "direction": row.loc[names[1]].to_dict(),
        "continuous": row.loc[names[3 + len(tasks)]].to_dict() if continuous else None,
        "scratch": without,
        "real_q": facts(real_q[0]) if real_q else None,
        "steps": steps,
        "supplied": supplied_ratio,
        "better": int((ratios < supplied_ratio).sum()),
        "over_tuned": tb.compare(best, tuned, "best", "tuned"),
        "seeds": tb.seed_range(best),
    }


def numbers(
    name: str, by: dict[str, list[an.Group]], root: Path, figures: Path, names: dict, trials: tuple
) -> dict:
    """The numbers of the section whose template macro is `name` (scripts/study.yaml), from
    the groups of every sweep by name; draws the section's own figures into `figures`."""
    first = first_of(by)
    report, tuned_ = first("report"), first("tuned")
    cutoffs = {"default_cutoff": EnvConfig().max_steps, "after": tb.LATE_AFTER}
    supplied = next(
        (g for g in by.get("controllers", []) if g.config.agent.controller == "supplied"), None
    )
    if name == "ablation":
        return {
            **ablation(by["ablation"]),
            **cutoffs,
            "cutoff": by["ablation"][0].config.env.max_steps,
        }
    if name == "phases":
        tb.curves_figure(
            by["phases"],
            [tb.arm_name(g) for g in by["phases"]],
            figures / "phases_curves.png",
            "Phase splits, 80 rounds in all",
        )
        return {
            **phases(by["phases"], report),
            **cutoffs,
            "cutoff": by["phases"][0].config.env.max_steps,
        }
    if name == "baselines":
        tb.curves_figure(
            [report, tuned_, *by["tabular"], supplied],
            [
                "HEDGER report",
                "HEDGER tuned",
                *map(tb.arm_name, by["tabular"]),
                "supplied controller",
            ],
            figures / "baselines_curves.png",
            "Learners and the supplied controller, same evaluation",
        )
        return baselines(report, tuned_, by["controllers"], by["tabular"])
    if name == "tuned":
        return tuned(tuned_, *trials, (root / "conf" / "experiment" / "tuned.yaml").read_text())
    if name == "ladder":
        return ladder({label: first(n) for n, label in names["ladders"].items() if by.get(n)})
    if name == "teachers":
        return teachers(
            by["teachers"],
            by["controllers"],
            names["teachers"],
            root,
            figures / "teachers_curves.png",
        )
    if name == "obstacles":
        return obstacles(by["obstacles"], report, tuned_)
    if name == "continuous":
        return continuous(by["continuous_study"], figures / "continuous_curves.png")
    if name != "learner":
        raise KeyError(f"no section {name!r}")
    tasks = by["best_obstacles"] + by["best_scripted"]
    real = by.get("best_continuous", [])
    scratch = by.get("best_scratch", [])

    def task(g):
        if g.config.env.obstacles:
            return tb.task_name(g)
        return f"teacher {g.config.teacher.name}"

    labels = [
        "best: afterstates (`+experiment=best`)",
        "direction input (`+experiment=direction`)",
        "tuned (`+experiment=tuned`)",
        *[f"best, {task(g)}" for g in tasks],
        *["best continuous: afterstates, real u (`+experiment=best_continuous`)" for _ in real],
        *[f"best, {tb.task_name(g)}, no teacher (`best_scratch`)" for g in scratch],
    ]
    return learner(
        first("best"),
        first("direction"),
        tuned_,
        tasks,
        real,
        scratch,
        [g for g in by.get("continuous_study", []) if g.config.env.actions == "continuous"],
        supplied,
        labels,
        figures / "best_scratch_curves.png",
    )
