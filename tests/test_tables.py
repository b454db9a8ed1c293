"""The study's tables (report/tables.py) against numbers worked out here from the runs' own
eval.csv: names of arms, the late-success share, and the table's rows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

from corridor_rl.learn.config import ControllerConfig, TabularConfig
from corridor_rl.report import analysis as an
from corridor_rl.report import tables as tb
from corridor_rl.run.config import ScheduleConfig, TeacherConfig, TrainConfig
from corridor_rl.sim.config import EnvConfig


def fake_group(config: TrainConfig, evals: list[pd.DataFrame]) -> an.Group:
    runs = [an.Run(None, config, {}, {"optimal_steps": 71}, e) for e in evals]
    return an.Group("test", runs)


def test_arm_names_say_what_the_arm_is():
    cases = {
        "HEDGER 30/50": TrainConfig(),
        "HEDGER 10/70, teacher scripted": TrainConfig(
            schedule=ScheduleConfig(10, 70), teacher=TeacherConfig(name="scripted")
        ),
        "tabular Q (8×3×12 bins)": TrainConfig(agent=TabularConfig()),
        "scripted controller": TrainConfig(agent=ControllerConfig(controller="scripted")),
    }
    none = pd.DataFrame()
    for name, config in cases.items():
        assert tb.arm_name(fake_group(config, [none])) == name
    pillar = TrainConfig(env=EnvConfig(obstacles=[[150.0, 400.0, 50.0]]))
    assert tb.task_name(fake_group(pillar, [none])) == "pillar"


def test_late_success_is_the_share_of_late_episodes_that_reach_the_goal():
    a = pd.DataFrame({"round": [35, 40, 45, 45, 50], "success": [0, 0, 1, 0, 1]})
    b = pd.DataFrame({"round": [45, 50], "success": [1, 1]})
    group = fake_group(TrainConfig(), [a, b])
    assert tb.late_success(group) == pytest.approx(4 / 5)  # rounds 45, 45, 50, 45, 50
    assert tb.late_success(group, after=44) == pytest.approx(4 / 5)
    assert tb.late_success(group, after=45) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("tables") / "sweep"
    run_cli("train", "-m", "+experiment=smoke", "seed=0,1,2", f"hydra.sweep.dir={out}")
    runs, _ = an.load_runs(out)
    groups, _ = an.group_runs(runs)
    return groups


def test_the_results_table_rows_hold_each_seeds_final_steps(sweep):
    text, summary = tb.results_table(sweep, ["smoke"])
    (group,) = sweep
    finals = np.array([run.summary["final_steps"] for run in group.runs])
    ratios = finals / group.optimal_steps
    row = summary.iloc[0]
    assert row["final_steps"] == pytest.approx(finals.mean())
    assert row["median_ratio"] == pytest.approx(np.median(ratios))
    assert row["worst_ratio"] == pytest.approx(ratios.max())
    line = text.splitlines()[2]
    assert line.startswith(f"| smoke | 3 | {finals.mean():.1f} [")
    assert f"| {np.median(ratios):.2f} | {ratios.max():.2f} |" in line


def test_env_steps_to_a_ratio_is_the_training_points_at_the_first_round_within(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    pd.DataFrame({"round": [1, 2, 3, 4, 5], "training_points": [100, 250, 300, 420, 500]}).to_csv(
        run / "train.csv", index=False
    )
    # Evaluations at rounds 0, 2, 4 with mean steps 200, 100 and 80 against an optimum of 71.
    evals = pd.DataFrame({"round": [0, 0, 2, 2, 4, 4], "steps": [200, 200, 90, 110, 80, 80]})
    runs = [an.Run(run, TrainConfig(), {}, {"optimal_steps": 71}, evals)]
    group = an.Group("test", runs)
    assert tb.env_steps_to(group, 1.5) == (250.0, 1)  # 100/71 = 1.41 at round 2
    assert tb.env_steps_to(group, 1.2) == (420.0, 1)  # 80/71 = 1.13 at round 4
    assert tb.env_steps_to(group, 1.1)[1] == 0
