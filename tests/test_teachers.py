"""Phase one's teachers (docs/design.md §6.2): the scripted controller against hand choices,
and demonstrations: record -> file -> replay gives identical poses, and training replays them."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from corridor_rl.learn import demos as dm
from corridor_rl.learn.config import TeacherConfig
from corridor_rl.learn.teachers import Noisy, Replay, Scripted, Supplied, scripted_action
from corridor_rl.run.config import ScheduleConfig, TrainConfig
from corridor_rl.run.experiment import run_experiment
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv, optimal_steps

DEG = math.pi / 180
G = CorridorEnv().geometry


@pytest.mark.parametrize(
    "heading_deg, expected",
    [
        (90, 11),  # facing the target: straight on
        (0, 2),  # facing +x: a 90-degree turn left points at it exactly
        (180, 8),  # facing -x: 270 degrees left (action 8), i.e. 90 right
        (75, 11),  # 105 or 75 are both 15 off: the smaller turn (none) wins
        (45, 0),  # 75 (30 left) or 105 (60 left) both 15 off: 30 left wins
        (270, 5),  # facing away: 180 both ways round is the same action, 6 x 30
    ],
)
def test_scripted_action_at_the_start(heading_deg, expected):
    # From (150, 40) the middle of the far end is straight ahead in +y: bearing 90 degrees.
    assert scripted_action((150.0, 40.0, heading_deg * DEG), G) == expected


def test_scripted_action_off_centre_aims_at_the_middle():
    # From (0+60, 400) the target (150, 800) bears atan2(400, 90) = 77.3 deg: 60 + 30 = 90 is
    # 12.7 off, 60 is 17.3 off, so one turn left.
    assert scripted_action((60.0, 400.0, 60 * DEG), G) == 0


def record(teacher, episodes, env_cfg=None, seed=0):
    env_cfg = env_cfg or EnvConfig()
    env = CorridorEnv.from_config(env_cfg)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    eps = [
        dm.record_episode(env, lambda p: teacher.action(p, env.geometry, rng))
        for _ in range(episodes)
    ]
    return dm.DemoSet(eps, dm.env_record(env_cfg), teacher.name)


def test_scripted_controller_is_near_the_optimum():
    demos = record(Scripted(), 40)
    steps = np.array([d.steps for d in demos.episodes])
    assert all(d.success for d in demos.episodes)
    assert steps.min() >= optimal_steps(G, 40.0)
    assert steps.mean() / 71 < 1.08  # docs/design.md: about 1.03x


def test_noise_makes_the_scripted_controller_worse_but_still_forward():
    clean = np.mean([d.steps for d in record(Scripted(), 20).episodes])
    noisy = record(Noisy(Scripted(), 0.3), 20)
    assert np.mean([d.steps for d in noisy.episodes]) > clean + 5
    assert "noise 0.3" in Noisy(Scripted(), 0.3).name


@pytest.mark.parametrize("teacher", [Scripted(), Supplied(), Noisy(Scripted(), 0.5)])
def test_round_trip_record_file_replay_gives_identical_poses(tmp_path, teacher):
    demos = record(teacher, 5)
    path = dm.save(tmp_path / "d.npz", demos)
    loaded = dm.load(path)
    assert loaded.source == teacher.name and loaded.env == dm.env_record(EnvConfig())
    env = CorridorEnv.from_config(EnvConfig())
    for original, again in zip(demos.episodes, loaded.episodes, strict=True):
        assert np.array_equal(original.actions, again.actions)
        assert original.success == again.success
        poses, success = dm.replay(again, env)
        assert np.array_equal(poses, original.poses)  # bit for bit
        assert success == original.success
    dm.verify(loaded, EnvConfig())  # and the check used before training accepts it


def test_a_folder_of_files_is_one_set_in_name_order(tmp_path):
    a, b = record(Scripted(), 2, seed=1), record(Supplied(), 3, seed=2)
    dm.save(tmp_path / "b.npz", b)
    dm.save(tmp_path / "a.npz", a)
    (tmp_path / "notes.txt").write_text("ignored")
    both = dm.load_path(tmp_path)
    assert [d.steps for d in both.episodes] == [d.steps for d in a.episodes + b.episodes]
    dm.verify(both, EnvConfig())


def tiny_config(teacher: TeacherConfig, phase1=4) -> TrainConfig:
    cfg = TrainConfig()
    cfg.schedule = ScheduleConfig(phase1_rounds=phase1, phase2_rounds=1)
    cfg.eval.episodes = 1
    cfg.eval.every = 5
    cfg.env.max_steps = 300
    cfg.teacher = teacher
    cfg.progress = False
    return cfg


def test_training_replays_demonstrations_round_k_mod_n(tmp_path):
    demos = record(Noisy(Scripted(), 0.3), 3, seed=4)
    # A short episode, ended by the person before the goal: the round ends with it.
    short = demos.episodes[1]
    demos.episodes[1] = dm.Demo(short.actions[:7], short.poses[:8], False)
    path = dm.save(tmp_path / "d.npz", demos)
    cfg = tiny_config(TeacherConfig("demos", str(path)), phase1=4)
    run_experiment(cfg, tmp_path)
    train = pd.read_csv(tmp_path / "train.csv")
    phase1 = train[train["phase"] == 1]
    expected = [demos.episodes[k % 3] for k in range(4)]  # round k+1 replays episode k mod 3
    assert phase1["steps"].tolist() == [d.steps for d in expected]
    assert phase1["success"].tolist() == [int(d.success) for d in expected]
    # The learner learns from every transition: one training point per step.
    assert phase1["training_points"].tolist() == np.cumsum([d.steps for d in expected]).tolist()


def test_replay_teacher_gives_the_recorded_poses_in_training():
    demos = record(Noisy(Scripted(), 0.3), 2, seed=9)
    teacher, env = Replay(demos), CorridorEnv.from_config(EnvConfig())
    env.reset(seed=123)  # another start heading would be drawn; the demonstration's is used
    for k, demo in enumerate(demos.episodes):
        _, info = teacher.start(env, k)
        poses = [info["pose"]]
        while (a := teacher.action(info["pose"], env.geometry, None)) is not None:
            *_, info = env.step(a)
            poses.append(info["pose"])
        assert np.array_equal(np.array(poses), demo.poses)


def test_a_demonstration_longer_than_max_steps_is_cut_off_not_refused(tmp_path):
    demos = record(Noisy(Scripted(), 0.3), 2, seed=2)
    dm.verify(demos, EnvConfig(max_steps=20))  # the same corridor; rounds end at step 20
    cfg = tiny_config(TeacherConfig("demos", str(dm.save(tmp_path / "d.npz", demos))), phase1=2)
    cfg.env.max_steps = 20
    run_experiment(cfg, tmp_path)
    train = pd.read_csv(tmp_path / "train.csv")
    assert train[train["phase"] == 1]["steps"].tolist() == [20, 20]


def test_the_teachers_sweep_runs_every_teacher(tmp_path):
    from pathlib import Path

    from helpers import run_cli

    repo = Path(__file__).resolve().parent.parent  # teacher.path is relative to it
    sweep_dir = tmp_path / "teachers"
    run_cli(
        "train", "+sweep=teachers", "hydra.sweeper.params.seed=0", "env.max_steps=100",
        "schedule.phase1_rounds=3", "schedule.phase2_rounds=1", "eval.episodes=1",
        "eval.every=40", "hydra/launcher=basic", f"hydra.sweep.dir={sweep_dir}", cwd=repo,
    )  # fmt: skip
    demos = dm.load(repo / "demos" / "scripted-noise0.2.npz")
    steps = {}
    for job in sorted(p for p in sweep_dir.iterdir() if p.name.isdigit()):
        name = (job / ".hydra" / "overrides.yaml").read_text()
        train = pd.read_csv(job / "train.csv")
        steps[next(t for t in ("supplied", "scripted", "demos") if f"teacher={t}" in name)] = train[
            train["phase"] == 1
        ]["steps"].tolist()
    assert set(steps) == {"supplied", "scripted", "demos"}
    assert steps["demos"] == [min(d.steps, 100) for d in demos.episodes[:3]]
