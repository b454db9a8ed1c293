"""The two-phase experiment and the `corridor-rl train` runner (issue 4)."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numba
import pandas as pd
import pytest
from helpers import run_cli
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tqdm import tqdm

from corridor_rl.run.app import find_conf_dir, task_config
from corridor_rl.run.config import EvalConfig, ScheduleConfig, TrainConfig
from corridor_rl.run.experiment import (
    COMPILING,
    EVAL_COLUMNS,
    PATH_COLUMNS,
    TRAIN_COLUMNS,
    compile_notice,
    run_experiment,
)
from corridor_rl.sim.config import EnvConfig

REPO = Path(__file__).resolve().parents[1]
SMOKE = {"phase1_rounds": 4, "phase2_rounds": 4, "max_steps": 300, "every": 2, "episodes": 2}


def tiny_config(seed: int = 0, every: int = 2, index: str = "grid") -> TrainConfig:
    cfg = TrainConfig(
        env=EnvConfig(max_steps=300),
        schedule=ScheduleConfig(phase1_rounds=4, phase2_rounds=4),
        eval=EvalConfig(every=every, episodes=2),
        seed=seed,
        progress=False,
    )
    cfg.agent.index = index
    return cfg


def test_smoke_run_writes_every_output(smoke_run: Path):
    rounds = SMOKE["phase1_rounds"] + SMOKE["phase2_rounds"]
    eval_rounds = [0, *range(SMOKE["every"], rounds + 1, SMOKE["every"])]

    evals = pd.read_csv(smoke_run / "eval.csv")
    assert tuple(evals.columns) == EVAL_COLUMNS
    assert len(evals) == len(eval_rounds) * SMOKE["episodes"]  # one row per episode per eval
    assert sorted(set(evals["round"])) == eval_rounds
    assert set(evals["phase"]) == {1, 2}
    assert evals["steps"].between(1, SMOKE["max_steps"]).all()
    assert ((evals["success"] == 1) == (evals["return"] == 10.0)).all()

    train = pd.read_csv(smoke_run / "train.csv")
    assert tuple(train.columns) == TRAIN_COLUMNS
    assert list(train["round"]) == list(range(1, rounds + 1))  # one row per round
    # env_steps: the training transitions before each evaluation, train.csv's steps summed by hand
    before = {0: 0}
    for round_, steps in zip(train["round"], train["steps"], strict=True):
        before[round_] = before[round_ - 1] + steps
    assert list(evals["env_steps"]) == [before[r] for r in evals["round"]]
    assert list(train["phase"]) == [1] * 4 + [2] * 4
    # Every step adds one training point.
    assert list(train["training_points"]) == list(train["steps"].cumsum())
    assert train["wall_s"].is_monotonic_increasing
    assert train["cpu_s"].is_monotonic_increasing
    # The reasons add up to the fallbacks; 13 predictions per training step (Algorithm 2's 12
    # for q' and 1 for q_t), of which a terminal step makes only the one for q_t.
    reasons = [f"fallback_{r}" for r in ("too_few", "singular", "outside_hull", "out_of_bounds")]
    assert (train[reasons].sum(axis=1) == train["fallbacks"]).all()
    assert (train["predictions"] == 13 * train["steps"] - 12 * train["success"]).all()
    summary_reasons = json.loads((smoke_run / "summary.json").read_text())["fallbacks"]
    assert [int(train[f"fallback_{r}"].sum()) for r in summary_reasons] == list(
        summary_reasons.values()
    )

    paths = pd.read_csv(smoke_run / "paths.csv")
    assert tuple(paths.columns) == PATH_COLUMNS
    assert sorted(set(paths["round"])) == [0, rounds]  # the first and the last evaluation
    for (round_, episode), poses in paths.groupby(["round", "episode"]):
        match = (evals["round"] == round_) & (evals["episode"] == episode)
        steps = evals.loc[match, "steps"].item()
        assert len(poses) == steps + 1  # the start pose and one per step
    assert paths.iloc[0][["x", "y"]].tolist() == [150.0, 40.0]

    summary = json.loads((smoke_run / "summary.json").read_text())
    assert summary["rounds"] == rounds
    assert summary["optimal_steps"] == 71
    assert summary["training_points"] == train["training_points"].iloc[-1]
    # Final steps to goal: every episode of the last three evaluations (rounds 4, 6 and 8).
    last3 = evals[evals["round"].isin([4, 6, 8])]["steps"]
    assert len(last3) == 3 * SMOKE["episodes"]
    assert summary["final_steps"] == pytest.approx(last3.mean(), rel=1e-15)
    assert set(summary["fallbacks"]) == {"too_few", "singular", "outside_hull", "out_of_bounds"}
    assert summary["wall_s"] > 0
    assert 0 < summary["cpu_s"]
    assert (smoke_run / ".hydra" / "config.yaml").exists()
    assert (smoke_run / "hedger.npz").exists()


def read_eval_bytes(sweep_dir: Path, name: str = "eval.csv") -> dict[int, bytes]:
    out = {}
    for job in sorted(p for p in sweep_dir.iterdir() if p.name.isdigit()):
        seed = OmegaConf.load(job / ".hydra" / "config.yaml").seed
        out[seed] = (job / name).read_bytes()
    return out


def test_sweep_is_identical_across_launchers_and_repeats(tmp_path: Path):
    runs = {}
    for name, launcher in (("basic", "basic"), ("joblib", "joblib"), ("again", "basic")):
        sweep_dir = tmp_path / name
        run_cli("train", "-m", "+experiment=smoke", "seed=0,1,2", f"hydra/launcher={launcher}",
                f"hydra.sweep.dir={sweep_dir}")  # fmt: skip
        runs[name] = (read_eval_bytes(sweep_dir), read_eval_bytes(sweep_dir, "paths.csv"))
    assert sorted(runs["basic"][0]) == [0, 1, 2]
    assert runs["basic"] == runs["joblib"] == runs["again"]
    assert len(set(runs["basic"][1].values())) == 3  # different seeds, different paths


def test_plus_sweep_shorthand_runs_the_default_sweep(tmp_path: Path):
    sweep_dir = tmp_path / "sweep"
    proc = run_cli("train", "+sweep", "+experiment=smoke", "eval.episodes=1",
                   "schedule.phase1_rounds=1", "schedule.phase2_rounds=1", "env.max_steps=50",
                   f"hydra.sweep.dir={sweep_dir}")  # fmt: skip
    jobs = sorted(int(p.name) for p in sweep_dir.iterdir() if p.is_dir())
    assert jobs == list(range(10))
    seeds = sorted(OmegaConf.load(sweep_dir / str(j) / ".hydra/config.yaml").seed for j in jobs)
    assert seeds == list(range(10))
    assert all((sweep_dir / str(j) / "summary.json").exists() for j in jobs)
    assert "Joblib" in proc.stdout + proc.stderr  # every core, by default


def test_submitit_local_launcher_runs_a_sweep(tmp_path: Path):
    sweep_dir = tmp_path / "submitit"
    run_cli("train", "-m", "+experiment=smoke", "seed=0,1", "hydra/launcher=submitit_local",
            "schedule.phase2_rounds=1", f"hydra.sweep.dir={sweep_dir}")  # fmt: skip
    basic = tmp_path / "basic"
    run_cli("train", "-m", "+experiment=smoke", "seed=0,1", "schedule.phase2_rounds=1",
            f"hydra.sweep.dir={basic}")  # fmt: skip
    assert read_eval_bytes(sweep_dir) == read_eval_bytes(basic)


def test_evaluating_more_often_does_not_change_learning(tmp_path: Path):
    logs = []
    for every in (1, 5):
        out = tmp_path / f"every{every}"
        out.mkdir()
        run_experiment(tiny_config(seed=3, every=every), out)
        logs.append(pd.read_csv(out / "train.csv").drop(columns=["wall_s", "cpu_s"]))
    pd.testing.assert_frame_equal(logs[0], logs[1])


def test_grid_and_brute_force_give_the_same_eval_csv(tmp_path: Path):
    outputs = []
    for index in ("grid", "brute"):
        out = tmp_path / index
        out.mkdir()
        run_experiment(tiny_config(seed=1, index=index), out)
        outputs.append((out / "eval.csv").read_bytes())
    assert outputs[0] == outputs[1]


PRESETS = {
    # overrides: (phase1_rounds, phase2_rounds, max_steps, sweep params or None)
    (): (30, 50, 2000, None),
    ("+experiment=report",): (30, 50, 2000, None),
    ("+experiment=smoke",): (4, 4, 300, None),
    ("+experiment=no_supplied",): (0, 80, 2000, None),
    ("+experiment=tuned",): (20, 60, 2000, None),
    ("+sweep=default",): (30, 50, 2000, {"seed": "range(0,10)"}),
    ("+experiment=smoke", "+sweep=default"): (4, 4, 300, {"seed": "range(0,10)"}),
    ("+sweep=ablation",): (
        30, 50, 500, {"agent.ivh": "true,false", "agent.q_bounds": "true,false",
                       "seed": "range(0,20)"},
    ),
    ("+sweep=report",): (30, 50, 2000, {"seed": "range(0,20)"}),
    ("+sweep=phases",): (
        30, 50, 500, {"schedule": "{phase1_rounds:0,phase2_rounds:80},"
                       "{phase1_rounds:10,phase2_rounds:70},{phase1_rounds:30,phase2_rounds:50},"
                       "{phase1_rounds:50,phase2_rounds:30}", "seed": "range(0,20)"},
    ),
    ("+sweep=controllers",): (
        30, 50, 2000, {"agent": "controller", "agent.controller": "supplied,scripted",
                       "seed": "range(0,20)"},
    ),
    # The sweep applies +experiment=tuned per job; composed as one run it is the default.
    ("+sweep=tuned",): (30, 50, 2000, {"+experiment": "tuned", "seed": "range(20,40)"}),
    ("+sweep=tabular",): (
        30, 50, 2000, {"agent": "tabular", "agent.bins_d": "4,8,16", "seed": "range(0,20)"},
    ),
    ("+sweep=supplied",): (
        30, 50, 2000, {"+experiment": "report,no_supplied", "seed": "range(0,10)"},
    ),
    ("+sweep=teachers",): (
        30, 50, 2000, {"teacher": "supplied,scripted,demos", "seed": "range(0,20)"},
    ),
    ("+sweep=continuous_study",): (
        30, 50, 2000, {"+experiment": "report,tuned_continuous", "seed": "range(20,40)"},
    ),
    ("+experiment=continuous",): (30, 50, 2000, None),
    ("+experiment=tuned_continuous",): (30, 50, 2000, None),
    ("+sweep=continuous",): (
        30, 50, 2000, {"+experiment": "report,continuous,tuned_continuous",
                       "seed": "range(20,40)"},
    ),
    ("+experiment=tuned_obstacles",): (30, 50, 2000, None),
    ("+experiment=tuned_obstacles_scratch",): (0, 80, 2000, None),
    ("+sweep=obstacles",): (
        30, 50, 2000, {"env": "pillar,slalom", "seed": "range(20,40)",
                       "+experiment": "report,tuned_obstacles"},
    ),
    ("+sweep=obstacles_scratch",): (
        30, 50, 2000, {"env": "pillar,slalom", "seed": "range(20,40)",
                       "+experiment": "no_supplied,tuned_obstacles_scratch"},
    ),
    ("+experiment=best",): (30, 50, 2000, None),
    ("+experiment=best_continuous",): (40, 40, 2000, None),
    ("+experiment=direction",): (20, 60, 2000, None),
    ("+sweep=best",): (30, 50, 2000, {"+experiment": "best", "seed": "range(20,40)"}),
    ("+sweep=best_continuous",): (
        30, 50, 2000, {"+experiment": "best_continuous", "seed": "range(20,40)"},
    ),
    ("+sweep=direction",): (30, 50, 2000, {"+experiment": "direction", "seed": "range(20,40)"}),
    ("+sweep=best_obstacles",): (
        30, 50, 2000, {"+experiment": "best", "env": "pillar,slalom", "seed": "range(20,40)"},
    ),
    ("+sweep=best_scripted",): (
        30, 50, 2000, {"+experiment": "best", "teacher": "scripted", "seed": "range(20,40)"},
    ),
    ("+sweep=best_scratch",): (
        0, 80, 500, {"+experiment": "best", "env": "default,pillar", "seed": "range(20,25)"},
    ),
    # the peers' long budgets (docs/design.md §8): composed without the extra
    ("+sweep=peers_dqn",): (30, 970, 2000, {"seed": "range(0,10)"}),
    ("+sweep=peers_sac",): (30, 970, 2000, {"seed": "range(0,10)"}),
    ("+sweep=peers_dqn_scratch",): (0, 1000, 2000, {"seed": "range(0,5)"}),
    ("+sweep=peers_sac_scratch",): (0, 1000, 2000, {"seed": "range(0,5)"}),
    ("+sweep=peers_td3",): (30, 970, 2000, {"seed": "range(0,10)"}),
}  # fmt: skip


def test_the_best_presets_select_the_learners_they_name():
    with initialize_config_dir(config_dir=str(find_conf_dir()), version_base="1.3"):
        best = OmegaConf.to_object(compose(config_name="config", overrides=["+experiment=best"]))
        cont = OmegaConf.to_object(
            compose(config_name="config", overrides=["+experiment=best_continuous"])
        )
    assert (best.agent.values, best.agent.alpha, best.agent.bandwidth) == (
        "afterstate",
        0.78,
        [0.028, 0.117],
    )
    assert (cont.agent.values, cont.env.actions, cont.agent.bandwidth) == (
        "afterstate",
        "continuous",
        [0.047, 0.184],
    )


@pytest.mark.parametrize("overrides", list(PRESETS), ids=lambda o: " ".join(o) or "default")
def test_presets_compose(overrides):
    phase1, phase2, max_steps, params = PRESETS[overrides]
    with initialize_config_dir(config_dir=str(find_conf_dir()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides), return_hydra_config=True)
    config = OmegaConf.to_object(task_config(cfg))  # the job's config, as the task receives it
    assert isinstance(config, TrainConfig)
    assert (config.schedule.phase1_rounds, config.schedule.phase2_rounds) == (phase1, phase2)
    assert config.env.max_steps == max_steps
    if params is None:
        assert cfg.hydra.mode is None or cfg.hydra.mode.name == "RUN"
    else:
        assert cfg.hydra.mode.name == "MULTIRUN"
        assert OmegaConf.to_container(cfg.hydra.sweeper.params) == params


def test_every_preset_file_is_tested():
    conf = find_conf_dir()
    files = {f"+{p.parent.name}={p.stem}" for group in ("experiment", "sweep")
             for p in (conf / group).glob("*.yaml")}  # fmt: skip
    assert files == {o for overrides in PRESETS for o in overrides}


def test_supplied_sweep_runs_both_schedules(tmp_path: Path):
    sweep_dir = tmp_path / "supplied"
    run_cli("train", "+sweep=supplied", "hydra.sweeper.params.seed=0", "env.max_steps=100",
            "eval.episodes=1", "eval.every=40", "hydra/launcher=basic",
            f"hydra.sweep.dir={sweep_dir}")  # fmt: skip
    phases = sorted(
        tuple(pd.read_csv(job / "train.csv")["phase"].value_counts().sort_index())
        for job in sweep_dir.iterdir() if job.name.isdigit()
    )  # fmt: skip
    assert phases == [(30, 50), (80,)]


def test_train_help_lists_config_groups():
    proc = run_cli("train", "--help")
    for group in ("env", "agent", "schedule", "eval", "experiment", "sweep", "teacher"):
        assert group in proc.stdout


@pytest.mark.wheel  # its kernels compile afresh where it is installed: `make test-wheel`
def test_installed_package_finds_its_configs(tmp_path: Path):
    """A wheel built from the tree carries conf/, and runs from another directory."""
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(tmp_path / "wheel"), str(REPO)],
        check=True, capture_output=True,
    )  # fmt: skip
    (wheel,) = (tmp_path / "wheel").glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "corridor_rl/conf/config.yaml" in names
    assert "corridor_rl/conf/experiment/smoke.yaml" in names
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
         str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {"PYTHONPATH": str(site)}
    where = subprocess.run(
        [sys.executable, "-c", "import corridor_rl; print(corridor_rl.__file__)"],
        cwd=elsewhere, env={**env, "PATH": ""}, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert where.stdout.strip().startswith(str(site))
    run_cli("train", "+experiment=smoke", "hydra.run.dir=out", cwd=elsewhere, env=env)
    assert (elsewhere / "out" / "summary.json").exists()


def test_the_bar_says_so_while_numba_compiles():
    """The first run of a learner on a machine compiles its kernels for half a minute; the bar
    says so then, and only then (a real compile of a new function, inside and outside)."""
    bar = tqdm(total=3, file=io.StringIO())
    with compile_notice(bar):
        numba.njit(lambda x: x + 1)(1)
    assert bar.postfix == COMPILING
    bar.set_postfix_str("phase=1")
    numba.njit(lambda x: x + 2)(1)  # after the block: the listener is gone
    assert bar.postfix == "phase=1"
    with compile_notice(bar):
        bar.update()  # no compile: nothing said
    assert bar.postfix == "phase=1"
    with compile_notice(None):  # no bar (a sweep's job, a pipe): nothing to tell
        numba.njit(lambda x: x + 3)(1)
