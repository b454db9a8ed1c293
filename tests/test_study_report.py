"""The study's numbers (report/peers.py, report/sections.py, tables.Comparison) against values
worked out here by hand from small runs written in the test, and the template's sentences
chosen by those numbers (scripts/study.md.j2)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import sys
import zlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from corridor_rl.report import analysis as an
from corridor_rl.report import peers as pr
from corridor_rl.report import sections as sc
from corridor_rl.report import tables as tb
from corridor_rl.run.config import TrainConfig

ROOT = Path(__file__).resolve().parent.parent


def fake_run(
    tmp_path: Path,
    name: str,
    steps: list[int],
    evals: dict[int, float],
    cpu: list[float] | None = None,
    seed: int = 0,
) -> an.Run:
    """A run of len(steps) rounds: training steps per round, cumulative wall 1 s a round (and
    cpu_s when given), one evaluation episode of the given mean steps at each listed round."""
    path = tmp_path / name
    path.mkdir()
    rounds = list(range(1, len(steps) + 1))
    train = {"round": rounds, "steps": steps, "wall_s": [float(r) for r in rounds]}
    if cpu is not None:
        train["cpu_s"] = cpu
    pd.DataFrame(train).to_csv(path / "train.csv", index=False)
    ev = pd.DataFrame({"round": list(evals), "steps": list(evals.values())})
    config = TrainConfig(seed=seed)
    summary = {"optimal_steps": 100, "wall_s": float(len(steps))}
    if cpu is not None:
        summary["cpu_s"] = cpu[-1]
    return an.Run(path, config, {}, summary, ev)


def test_a_comparison_is_better_worse_or_alike_by_where_its_interval_lies():
    low, high = np.arange(10.0), np.arange(100.0, 110.0)
    better = tb.compare_steps(low, high, "A", "B")
    assert (better.p, better.low, better.high, better.verdict) == (1.0, 1.0, 1.0, "better")
    assert tb.compare_steps(high, low, "A", "B").verdict == "worse"
    same = tb.compare_steps(low, low, "A", "B")
    assert same.p == 0.5 and same.verdict == "alike"
    assert same.line.startswith("P(A needs fewer final steps than B) = 0.50 [")
    one = tb.compare_steps([1.0], [2.0], "A", "B")  # no interval from one seed: never a verdict
    assert math.isnan(one.low) and one.verdict == "alike"
    assert one.line.endswith("= 1.00 [–, –]")  # no interval is not "never"


def group(seeds) -> an.Group:
    return an.Group("g", [an.Run(None, TrainConfig(seed=s), {}, {}, None) for s in seeds])


def test_seed_ranges_read_as_a_reader_writes_them():
    assert tb.seed_range(group(range(20, 40))) == "20-39"
    assert tb.seed_range(group([3])) == "3"
    assert tb.seed_range(group([0, 2, 5])) == "0, 2, 5"


def test_by_round_is_cumulative_from_round_zero_and_without_cpu_s_is_nan(tmp_path):
    run = fake_run(tmp_path, "a", [100, 250, 50], {0: 500}, cpu=[0.5, 1.5, 2.0])
    table = pr.by_round(run.path)
    assert table["steps"].tolist() == [0, 100, 350, 400]
    assert table["cpu_s"].tolist() == [0.0, 0.5, 1.5, 2.0]
    old = fake_run(tmp_path, "b", [100, 250], {0: 500})
    assert math.isnan(pr.by_round(old.path).loc[2, "cpu_s"])


def test_seed_facts_and_the_first_evaluation_within_a_ratio(tmp_path):
    # Optimum 100: round 2 averages 160 (not within 1.5×), round 4 140 (within 1.5×), round 6 110.
    run = fake_run(tmp_path, "a", [10] * 6, {0: 2000, 2: 160, 4: 140, 6: 110})
    assert pr.first_within(run, 1.5) == 4
    assert pr.first_within(run, 1.2) == 6
    assert pr.first_within(run, 1.05) is None
    facts = pr.seed_facts(run)
    assert facts["first"] == 4 and facts["steps_first"] == 40
    assert facts["last"] == 6 and facts["steps_last"] == 60 and facts["steps80"] == 60
    assert facts["final80"] == pytest.approx((160 + 140 + 110) / 3)  # the last three


def test_reach_cell_takes_medians_over_the_seeds_that_get_there(tmp_path):
    # Seed a: within 1.5× at round 2 (200 steps, wall 2 s, CPU 0.4 s); seed b at round 4
    # (400 steps, wall 4 s, CPU 0.8 s); seed c never.
    a = fake_run(tmp_path, "a", [100] * 4, {2: 120, 4: 120}, cpu=[0.2, 0.4, 0.6, 0.8])
    b = fake_run(tmp_path, "b", [100] * 4, {2: 300, 4: 140}, cpu=[0.2, 0.4, 0.6, 0.8])
    c = fake_run(tmp_path, "c", [100] * 4, {2: 300, 4: 300}, cpu=[0.2, 0.4, 0.6, 0.8])
    assert pr.reach_cell([a, b, c], 1.5) == "300 (2 of 3) | 3 | 0.6"
    assert pr.reach_cell([a, b, c], 1.1) == "never (0 of 3) | – | –"
    old = fake_run(tmp_path, "d", [100] * 4, {2: 120})
    assert pr.reach_cell([old], 1.5) == "200 (1 of 1) | 2 | –"  # no cpu_s: no CPU time


def test_a_curve_on_the_grid_holds_the_latest_evaluation_until_the_run_ends(tmp_path):
    run = fake_run(tmp_path, "a", [100] * 4, {0: 2000, 2: 300, 4: 120})
    # Round 2's evaluation after 200 steps, round 4's after 400 (the last it used): round 0's
    # is dropped, and nothing is carried past the run's end.
    grid = np.array([100, 199, 200, 399, 400, 1000])
    np.testing.assert_array_equal(
        pr.curve_on_grid(run, grid), [np.nan, np.nan, 300, 300, 120, np.nan]
    )


def test_listed_values_and_median_ranges():
    assert pr.listed([3, None, 1200]) == "3, never, 1,200"
    assert pr.listed([1, 2, 3, 4, None, None]) == "median 2 [1, 4]; never: 2"
    assert pr.listed([None] * 6) == "never"
    assert pr.median_range([1.0, 2.0, 4.0, None]) == "2 [1, 4]"
    assert pr.median_range([1500.0, 900.0]) == "1,200 [900, 1,500]"
    assert pr.median_range([None]) == "–"


def test_the_lab_names_its_rows_and_finds_what_did_not_beat_the_tuned_settings(tmp_path):
    tuned = {"mode": 0, "alpha": 0.9, "bandwidth": 0.05}
    rows = [
        {"opts": {"mode": 0}, "seeds": "0-9", "median": 1.6, "lo": 1.3, "hi": 3.8, "late_fail": 0},
        {"opts": tuned, "seeds": "0-9", "median": 1.3, "lo": 1.1, "hi": 1.4, "late_fail": 0},
        {
            "opts": {**tuned, "double": True},
            "seeds": "0-9",
            "median": 1.4,
            "lo": 1.3,
            "hi": 2.0,
            "late_fail": 0,
        },
        {
            "opts": {**tuned, "ep_replay": 1},
            "seeds": "0-9",
            "median": 1.2,
            "lo": 1.1,
            "hi": 9.0,
            "late_fail": 3,
        },
        {
            "opts": {**tuned, "mode": 1, "bandwidth": 0.03},
            "seeds": "0-9",
            "median": 1.1,
            "lo": 1.0,
            "hi": 1.5,
            "late_fail": 0,
            "ratios": [1.0, 1.1, 1.2],
        },
        {
            "opts": {**tuned, "mode": 1, "bandwidth": 0.03},
            "seeds": "10-19",
            "median": 1.3,
            "lo": 1.2,
            "hi": 1.8,
            "late_fail": 0,
            "ratios": [1.3, 1.4],
        },
    ]
    path = tmp_path / "results.jsonl"
    path.write_text("\n".join(json.dumps(r) for r in rows))
    options = {
        "mode": {1: "direction input"},
        "double": {True: "double estimator"},
        "ep_replay": {1: "reverse episode replay"},
    }
    lab = sc.lab(path, options, 0.03)
    assert [r["name"] for r in lab["rows"]][:3] == [
        "report settings",
        "bandwidth 0.05",
        "double estimator, bandwidth 0.05",
    ]
    assert lab["base"] == 1.3
    assert lab["failed"] == ["double estimator, bandwidth 0.05"]
    assert lab["beat"] == ["reverse episode replay, bandwidth 0.05"]
    # The direction preset's bandwidth on seeds 0-19: the median of all five seeds' ratios.
    assert lab["direction"] == {"median": 1.2, "seeds": "0-19"}
    assert sc.lab(tmp_path / "none.jsonl", options, 0.03) is None


def load_study():
    if str(ROOT / "scripts") not in sys.path:  # as when run: its modules beside it
        sys.path.insert(0, str(ROOT / "scripts"))
    spec = importlib.util.spec_from_file_location("study_script", ROOT / "scripts" / "study.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def study():
    return load_study()


def test_every_sweep_and_section_the_study_lists_exists(study):
    for name in [*study.STUDY["sweeps"], *study.STUDY["peers"]]:
        assert (ROOT / "conf" / "sweep" / f"{name}.yaml").is_file(), name
    for section in study.STUDY["sections"]:
        assert callable(getattr(study.WORDS, section["macro"])), section["macro"]
        assert set(section["needs"]) <= set(study.STUDY["sweeps"]), section
    assert study.job_count("peers_sac_scratch") == 5
    assert study.job_count("ablation") == 80  # hull × bounds × 20 seeds


def test_the_template_prints_no_project_targets():
    text = (ROOT / "scripts" / "study.md.j2").read_text()
    assert "target ≤" not in text and "target ≥" not in text and "target)" not in text


def comparison(verdict: str) -> tb.Comparison:
    p = {"better": (0.9, 0.8, 1.0), "alike": (0.5, 0.3, 0.7), "worse": (0.1, 0.0, 0.2)}[verdict]
    return tb.Comparison(*p, line=f"P(...) = {p[0]:.2f}")


@pytest.mark.parametrize(
    "verdict, words",
    [
        ("alike", "the Q bounds make no measurable difference"),
        ("better", "the Q bounds help"),
        ("worse", "the Q bounds hurt"),
    ],
)
def test_the_ablations_sentence_on_the_bounds_is_chosen_by_its_comparison(study, verdict, words):
    numbers = {
        "table": "",
        "lines": [],
        "late": {"hull off": 0.0, "hull on": 0.9},
        "cutoff": 500,
        "default_cutoff": 2000,
        "after": 40,
        "hull": [comparison("better")],
        "hull_off_late": 0.0,
        "bounds": comparison(verdict),
    }
    c = {
        "title": "1. Safe approximation works",
        "cmd": {"ablation": "x"},
        "plot": {"ablation": "y"},
    }
    text = study.WORDS.ablation(numbers, c)
    assert words in text
    assert "The hull is what makes the approximation safe" in text
    numbers["hull"] = [comparison("alike")]
    assert "does not make the learner measurably better" in study.WORDS.ablation(numbers, c)


def test_the_cost_table_sums_each_seeds_cpu_seconds(tmp_path):
    # Two seeds: 2.0 and 4.0 CPU seconds over 400 training steps each; wall 4 s each.
    a = fake_run(tmp_path, "a", [100] * 4, {4: 120}, cpu=[0.5, 1.0, 1.5, 2.0])
    b = fake_run(tmp_path, "b", [100] * 4, {4: 120}, cpu=[1.0, 2.0, 3.0, 4.0], seed=1)
    row = pr.cost_table([("arm", an.Group("g", [a, b]), "9 min")]).splitlines()[2]
    # median 3 [2, 4]; 6 in all; wall 4 [4, 4]; 1000 × 6 / 800 = 7.5 ms a step
    assert row == "| arm | 2 | 3 [2, 4] | 6 | 4 [4, 4] | 7.5 | 9 min |"
    old = fake_run(tmp_path, "c", [100] * 4, {4: 120})
    assert pr.cost_table([("old", an.Group("g", [old]), None)]).splitlines()[2] == (
        "| old | 1 | – | – | 4 [4, 4] | – | – |"
    )


def test_durations_read_in_the_unit_that_fits():
    assert [pr.duration(s) for s in (41, 600, 9000)] == ["41 s", "10 min", "2.5 h"]


def synthetic_group(tmp_path: Path, label: str, config: TrainConfig, level: float) -> an.Group:
    """Four seeds of 80 rounds whose evaluations fall from the cut-off towards `level` steps
    (seeded noise), with train.csv beside them: enough for every table of the study."""
    rng = np.random.default_rng(zlib.crc32(label.encode()))
    runs = []
    for seed in range(4):
        path = tmp_path / label / str(seed)
        path.mkdir(parents=True)
        rounds = np.arange(1, 81)
        steps = rng.integers(80, 160, len(rounds))
        pd.DataFrame({"round": rounds, "steps": steps, "training_points": steps.cumsum(),
                      "wall_s": rounds * 0.1, "cpu_s": rounds * 0.05}).to_csv(
            path / "train.csv", index=False)  # fmt: skip
        evals = [(r, e, min(2000.0, level * (1 + 10 / (1 + r)) + rng.normal(0, 3)))
                 for r in range(0, 81, 5) for e in range(5)]  # fmt: skip
        ev = pd.DataFrame(evals, columns=["round", "episode", "steps"])
        ev["success"] = (ev["steps"] < 2000).astype(int)
        summary = {"optimal_steps": 71, "wall_s": 8.0, "cpu_s": 4.0}
        (path / "summary.json").write_text(json.dumps(summary))
        runs.append(an.Run(path, dataclasses.replace(config, seed=seed), {}, summary, ev))
    return an.Group(label, runs)


def test_every_section_of_the_template_renders_from_groups_of_runs(study, tmp_path, monkeypatch):
    from corridor_rl.learn.config import ControllerConfig, TabularConfig
    from corridor_rl.run.config import ScheduleConfig, TeacherConfig
    from corridor_rl.sim.config import EnvConfig

    base = TrainConfig()
    agent = lambda **kw: dataclasses.replace(base, agent=dataclasses.replace(base.agent, **kw))  # noqa: E731
    g = lambda label, config, level: synthetic_group(tmp_path, label, config, level)  # noqa: E731
    pillar, slalom = [[150.0, 400.0, 50.0]], [[0.0, 300.0, 100.0], [300.0, 500.0, 100.0]]
    by = {name: [] for name in [*study.STUDY["sweeps"], *study.STUDY["peers"]]}
    by["report"] = [g("report", base, 110)]
    by["tuned"] = [g("tuned", agent(alpha=0.929), 100)]
    by["ablation"] = [g(f"abl{i}{b}", agent(ivh=i, q_bounds=b), 110 if i else 1999)
                      for i in (False, True) for b in (False, True)]  # fmt: skip
    by["phases"] = [g(f"ph{p}", dataclasses.replace(base, schedule=ScheduleConfig(p, 80 - p)),
                      1999 if p == 0 else 110) for p in (0, 10, 30, 50)]  # fmt: skip
    by["controllers"] = [g(k, dataclasses.replace(base, agent=ControllerConfig(controller=k)), s)
                         for k, s in (("scripted", 77), ("supplied", 120))]  # fmt: skip
    by["tabular"] = [g(f"tab{b}", dataclasses.replace(base, agent=TabularConfig(bins_d=b)), s)
                     for b, s in ((4, 100), (8, 110), (16, 1999))]  # fmt: skip
    demos = TeacherConfig(name="demos", path="demos/scripted-noise0.2.npz")
    teachers = ((TeacherConfig(), 110), (TeacherConfig(name="scripted"), 105), (demos, 98))
    by["teachers"] = [g(f"by-{t.name}", dataclasses.replace(base, teacher=t), s)
                      for t, s in teachers]  # fmt: skip
    by["obstacles"] = [
        g(f"obs{len(o)}{a}", dataclasses.replace(base, env=EnvConfig(obstacles=o),
                                                 agent=dataclasses.replace(base.agent, alpha=a)), s)
        for o in (pillar, slalom) for a, s in ((0.2, 115), (0.5, 108))
    ]  # fmt: skip
    real = dataclasses.replace(agent(alpha=1.0), env=EnvConfig(actions="continuous"))
    by["continuous_study"] = [by["report"][0], g("cont", real, 93)]
    by["best"] = [g("best", agent(values="afterstate"), 84)]
    by["direction"] = [g("dir", agent(action_input="direction", bandwidth=0.03), 96)]
    by["best_obstacles"] = [g("bo", dataclasses.replace(base, env=EnvConfig(obstacles=pillar)), 90)]
    by["best_scripted"] = [
        g("bs", dataclasses.replace(base, teacher=TeacherConfig("scripted")), 88)
    ]
    by["best_continuous"] = [g("bc", dataclasses.replace(real, agent=real.agent), 80)]
    alone = ScheduleConfig(0, 80)
    by["best_scratch"] = [
        g("b0", dataclasses.replace(base, schedule=alone), 150),
        g("b0p", dataclasses.replace(base, schedule=alone, env=EnvConfig(obstacles=pillar)), 400),
    ]
    places = study.Places(tmp_path / "runs", tmp_path / "docs")
    places.figures.mkdir(parents=True)
    # Every sweep complete: as many runs as the groups hold (the real sweeps have 20 seeds).
    monkeypatch.setattr(study, "job_count", lambda name: sum(len(x.runs) for x in by[name]))
    c = study.common(places)
    c["lab"] = None
    for entry in study.STUDY["sections"]:
        text = study.write_section(entry, by, places, c)
        assert text.startswith(f"## {entry['title']}\n"), text[:200]
        assert "Not in this report" not in text or entry["macro"] == "ladder", text[:300]
    # The findings follow the numbers: the scripted teacher's learner (105 steps) is far from
    # its teacher (77), the tabular grids' coarsest (100) beats the report's learner (110).
    teachers = study.write_section(study.STUDY["sections"][5], by, places, c)
    assert "A near-perfect teacher does not make a near-perfect learner." in teachers
    baselines = study.write_section(study.STUDY["sections"][2], by, places, c)
    assert "taught\nthe same way, does better (the tabular lines above)" in baselines
    # The peers' section, with SAC taught and untaught: a row each, and the teacher question.
    from corridor_rl.learn.config import SACConfig

    sac = dataclasses.replace(base, agent=SACConfig(), env=EnvConfig(actions="continuous"))
    by["peers_sac"] = [g("sac", sac, 82)]
    scratch = dataclasses.replace(sac, schedule=ScheduleConfig(0, 1000))
    by["peers_sac_scratch"] = [g("sac0", scratch, 500)]
    text = study.peer_section(by, places, c, {})
    for row in (
        "| Stable-Baselines3 SAC (real u) | 4 |",
        "| HEDGER 30/50 | 4 |",
        "| Stable-Baselines3 SAC (real u), no teacher | 4 |",
        "| HEDGER over afterstates (best) | 4 |",
        "| HEDGER over afterstates, real u (best continuous) | 4 |",
    ):
        assert row in text, row
    assert "the teacher helps Stable-Baselines3 SAC (real u)" in text
    assert (places.figures / "peers_env_steps.png").is_file()


def test_the_teacher_question_compares_each_seed_where_its_budget_ended(tmp_path):
    """With no teacher every failed round runs to the cut-off, so the same environment-step
    budget ends those runs long before round 80: the comparison takes each seed's final steps
    when its run ended (at round 80 there would be nothing to compare)."""
    taught = an.Group("t", [fake_run(tmp_path, f"t{s}", [100] * 85,
                                     {0: 2000, 40: 300, 80: 110, 85: 105 + s}, seed=s)
                            for s in range(3)])  # fmt: skip
    scratch = an.Group("s", [fake_run(tmp_path, f"s{s}", [2000] * 20,
                                      {0: 2000, 10: 2000, 20: 2000}, seed=s)
                             for s in range(3)])  # fmt: skip
    assert len(pr.final80(scratch)) == 0
    facts = [[pr.seed_facts(r) for r in g.runs] for g in (taught, scratch)]
    c = pr.compare_at_end(*facts, "taught", "no teacher")
    assert c.p == 1.0
    assert c.line.startswith("P(taught needs fewer final steps when its budget ended than no")


def test_a_study_without_the_peers_runs_keeps_their_rows_and_section(study, tmp_path):
    """`make study` does not run the peers (`make study-peers`, hours): regenerating the page
    keeps its peers rows and section where the rows before them are unchanged, and drops them
    (for `make study-peers` to write) where they moved."""
    places = study.Places(tmp_path / "runs", tmp_path / "docs")
    places.docs.mkdir()
    table = "| arm | x |\n|---|---|\n| HEDGER | 1.5 |"
    section = f"{study.PEERS_START}\n## 10. Peers\n\nwords\n{study.PEERS_END}\n"
    places.report.write_text(
        f"# t\n\n## Headline\n\n{table}\n| SAC | 1.3 |\n\n## 1. x\n\n{section}"
    )
    assert study.kept_peers(places, table) == (["| SAC | 1.3 |"], section)
    assert study.kept_peers(places, table.replace("1.5", "1.6")) == ([], "")
