"""Obstacle tasks end to end: the console script refuses bad discs in one line, runs on the
presets without a path ever entering an obstacle, and the plots show them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import assert_refused, run_cli, train_refusals
from hydra import compose, initialize_config_dir

from corridor_rl.cli.plot import make_plots
from corridor_rl.report import analysis as an
from corridor_rl.run.app import find_conf_dir
from corridor_rl.run.config import build, register_configs
from corridor_rl.run.experiment import run_experiment

PRESETS = {
    "pillar": [[150.0, 400.0, 50.0]],
    "slalom": [[60.0, 300.0, 100.0], [240.0, 550.0, 100.0]],
}

# id -> (overrides, what the one line must hold)
CASES = {
    "small": (["env.obstacles=[[150,400,5]]"], "env.obstacles[0]=[150, 400, 5]: radius must be"),
    "outside": (["env.obstacles=[[400,400,50]]"], "env.obstacles[0]=[400, 400, 50]: the centre"),
    "on start": (["env=pillar", "env.start_y=345"], "env.obstacles[0]=[150.0, 400.0, 50.0]: overl"),
    "reward area": (["env.obstacles=[[150,720,50]]"], "env.obstacles[0]=[150, 720, 50]: reaches"),
    "closed": (["env.obstacles=[[150,400,131]]"], "env.obstacles=[[150, 400, 131]]: closes"),
    "not a triple": (["env.obstacles=[[150,400]]"], "env.obstacles[0]=[150, 400]: must be"),
    "not a list": (["env.obstacles=5"], "env.obstacles=5: wrong type: must be a list"),
    "in a sweep": (["-m", "seed=0,1", "env.obstacles=[[150,720,50]]"], "env.obstacles[0]="),
}


@pytest.fixture(scope="module")
def refusals(tmp_path_factory) -> dict:
    cases = {name: [*overrides, "+experiment=smoke"] for name, (overrides, _) in CASES.items()}
    return train_refusals(tmp_path_factory.mktemp("obstacle_errors"), cases)


@pytest.mark.parametrize("name", list(CASES))
def test_bad_obstacles_end_in_one_line_and_exit_2(refusals, name):
    proc, where = refusals[name]
    assert_refused(proc, where, "corridor-rl: ", [CASES[name][1]])


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """Both presets, two seeds each, as a user would run them."""
    out = tmp_path_factory.mktemp("obstacle_sweep") / "sweep"
    run_cli(
        "train",
        "-m",
        "env=pillar,slalom",
        "seed=0,1",
        "+experiment=smoke",
        "env.max_steps=400",
        "hydra/launcher=basic",
        f"hydra.sweep.dir={out}",
    )
    return out


def test_no_recorded_path_ever_overlaps_an_obstacle(sweep):
    runs = sorted(sweep.glob("*/paths.csv"))
    assert len(runs) == 4
    seen = set()
    for csv in runs:
        config = an.read_config(csv.parent / ".hydra" / "config.yaml")[0]
        obstacles = config.env.obstacles
        seen.add(json.dumps(obstacles))
        paths = pd.read_csv(csv)
        x, y = paths["x"].to_numpy(), paths["y"].to_numpy()
        r = config.env.robot_radius
        for cx, cy, radius in obstacles:
            assert np.hypot(x - cx, y - cy).min() >= r + radius
        assert x.min() >= r and x.max() <= config.env.width - r and y.min() >= r
        assert len(paths) > 100  # the check saw real paths
    assert seen == {json.dumps(v) for v in PRESETS.values()}


def test_no_training_state_of_the_compiled_loop_lies_in_an_obstacle(sweep):
    """HEDGER's training episodes run compiled (kernels.train_episode); every stored state
    (d, w) is a pose they visited, mapped back to (x, y) = (w·W, (1 − d)·L)."""
    for npz in sorted(sweep.glob("*/hedger.npz")):
        config = an.read_config(npz.parent / ".hydra" / "config.yaml")[0]
        env = config.env
        points = np.load(npz)["points"]
        x, y = points[:, 1] * env.width, (1.0 - points[:, 0]) * env.length
        assert len(points) > 500  # both phases trained
        for cx, cy, radius in env.obstacles:
            assert np.hypot(x - cx, y - cy).min() >= env.robot_radius + radius - 1e-9
        # and the robot did get near them: it drove round, not just past far away
        near = min(np.hypot(x - cx, y - cy).min() - radius for cx, cy, radius in env.obstacles)
        assert near < 2 * env.robot_radius


def test_summaries_report_the_shortest_path_optimum(sweep):
    for summary in sweep.glob("*/summary.json"):
        assert json.loads(summary.read_text())["optimal_steps"] == 72  # 715.0 and 714.1 px


def test_plots_of_obstacle_runs(sweep, tmp_path):
    written, table = make_plots(sweep, tmp_path / "plots", "png")
    assert {p.name for p in written} >= {"paths.png", "q_map.png", "steps_to_goal.png"}
    assert "| env=pillar |" in table and "| 72 |" in table  # named by its override
    runs, _ = an.load_runs(sweep)
    for run in runs:
        qmap = an.q_map(run, nx=30, ny=80)
        xs = (qmap.x_edges[:-1] + qmap.x_edges[1:]) / 2
        ys = (qmap.y_edges[:-1] + qmap.y_edges[1:]) / 2
        gx, gy = np.meshgrid(xs, ys)
        inside = np.zeros(gx.shape, dtype=bool)
        for cx, cy, radius in run.config.env.obstacles:
            inside |= np.hypot(gx - cx, gy - cy) < radius + run.config.env.robot_radius
        assert inside.any()
        np.testing.assert_array_equal(qmap.unreachable, inside)
        assert np.all(np.isnan(qmap.value[inside])) and not qmap.fell_back[inside].any()


def compose_config(*overrides: str):
    register_configs()
    with initialize_config_dir(str(find_conf_dir()), version_base="1.3"):
        return build(compose("config", overrides=list(overrides)))


@pytest.mark.parametrize("preset", list(PRESETS))
def test_presets_compose(preset):
    cfg = compose_config(f"env={preset}")
    assert cfg.env.obstacles == PRESETS[preset]
    assert cfg.env.width == 300 and cfg.env.start_y == 40  # the rest from env/default


def test_same_seed_same_bytes_with_obstacles(tmp_path):
    cfg = compose_config("env=slalom", "+experiment=smoke", "seed=3")
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        run_experiment(cfg, tmp_path / name, progress=False)
    for csv in ("eval.csv", "paths.csv"):
        assert (tmp_path / "a" / csv).read_bytes() == (tmp_path / "b" / csv).read_bytes()
    assert math.isfinite(pd.read_csv(tmp_path / "a" / "eval.csv")["steps"].mean())


def test_the_obstacle_study_presets_compose():
    schedules = {}
    for preset in ("obstacles", "obstacles_scratch"):
        sweep = yaml.safe_load((find_conf_dir() / "sweep" / f"{preset}.yaml").read_text())
        params = sweep["hydra"]["sweeper"]["params"]
        assert params["env"] == "pillar,slalom" and params["seed"] == "range(20,40)"
        for experiment in params["+experiment"].split(","):
            cfg = compose_config("env=slalom", f"+experiment={experiment}")
            schedules[preset, experiment] = (cfg.schedule.phase1_rounds, cfg.schedule.phase2_rounds)
            assert cfg.env.obstacles == PRESETS["slalom"]
            assert cfg.agent.alpha == (0.5 if experiment.startswith("tuned") else 0.2)
    assert schedules == {  # the quick sweep two-phase only, the slow one from scratch only
        ("obstacles", "report"): (30, 50),
        ("obstacles", "tuned_obstacles"): (30, 50),
        ("obstacles_scratch", "no_supplied"): (0, 80),
        ("obstacles_scratch", "tuned_obstacles_scratch"): (0, 80),
    }
