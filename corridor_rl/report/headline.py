"""README's headline table (and docs/study.md's): each arm's final steps as ratios to the
optimum, the peers at their 80-round row, with the seed counts."""

from __future__ import annotations

import numpy as np

from corridor_rl.report import analysis as an
from corridor_rl.report import peers as pr
from corridor_rl.report import tables as tb


def headline_row(name: str, final: np.ndarray, optimum: float) -> dict:
    """A row of README's headline table: the final steps as ratios to the optimum."""
    low, high = an.bootstrap_ci(final)
    return {
        "name": name,
        "median": float(np.median(final)) / optimum,
        "mean": float(final.mean()) / optimum,
        "low": float(low) / optimum,
        "high": float(high) / optimum,
        "iqm": float(an.iqm(final)) / optimum,
    }


def rows(by: dict[str, list[an.Group]], peer_sweeps: list[str]) -> tuple[list[dict], str]:
    """README's headline rows for the arms whose sweeps have completed runs, the peers at
    their 80-round row with their seed counts (where most seeds reach round 80); and the
    header's words for the seeds."""
    first = lambda name: by[name][0] if by.get(name) else None  # noqa: E731
    arms = [("HEDGER, the report's settings", first("report"))]
    if by.get("tuned"):
        seeds = tb.seed_range(first("tuned"))
        arms.append((f"HEDGER, tuned (`+experiment=tuned`, unseen seeds {seeds})", first("tuned")))
    for g in by.get("best", []):
        arms.append(
            (f"HEDGER over afterstates (`+experiment=best`, unseen seeds {tb.seed_range(g)})", g)
        )
    for g in by.get("best_continuous", []):
        name = "HEDGER over afterstates, real u (`+experiment=best_continuous`, unseen seeds"
        arms.append((f"{name} {tb.seed_range(g)})", g))
    arms += [(f"{tb.arm_name(g)} alone (`agent=controller`)", g) for g in by.get("controllers", [])]
    if by.get("tabular"):
        grid = min(by["tabular"], key=lambda g: float(np.median(an.group_final_steps(g))))
        arms.append((f"{tb.arm_name(grid)} (`agent=tabular`), the best grid", grid))
    arms = [(n, g) for n, g in arms if g is not None]
    rows = [headline_row(n, an.group_final_steps(g), g.optimal_steps) for n, g in arms]
    counts = {len(g.runs) for _, g in arms}
    seeds = f"{counts.pop()} seeds each" if len(counts) == 1 else "seeds: see each section"
    for g in (by[n][0] for n in peer_sweeps if by.get(n)):
        final = pr.final80(g)
        # A row only where most seeds reach round 80: the budget ends a failing seed's run
        # sooner, so a few seeds that got there would stand for the ones that learned.
        if 2 * len(final) > len(g.runs):
            teacher = "" if g.config.schedule.phase1_rounds else " `schedule.phase1_rounds=0`,"
            of = "" if len(final) == len(g.runs) else f" of {len(g.runs)}"
            name = (
                f"{pr.peer_name(g)}, 80 rounds (`agent={g.config.agent.name}`,{teacher} "
                f"{len(final)}{of} seeds{' reaching round 80' if of else ''})"
            )
            rows.append(headline_row(name, final, g.optimal_steps))
    return rows, seeds
