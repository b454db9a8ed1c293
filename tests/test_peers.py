"""The peers (docs/design.md §8): Stable-Baselines3's DQN and SAC through the project's own
experiment. The tests marked `peers` need the extra (`make test-peers`); the others check, in
the plain torch-free suite, that nothing imports torch and that selecting a peer without the
extra is refused with one line naming the install command."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from corridor_rl.learn.agent import Agent
from corridor_rl.learn.teachers import Supplied
from corridor_rl.sim.env import TWO_PI, CorridorEnv

TINY = (
    "+experiment=smoke",
    "schedule.phase1_rounds=3",
    "schedule.phase2_rounds=2",
    "env.max_steps=150",
    "agent.learning_starts=50",
    "agent.batch_size=16",
    "agent.net_arch=[16,16]",
)


def test_the_package_imports_no_torch():
    code = (
        "import sys, corridor_rl.run.app, corridor_rl.learn.registry, corridor_rl.report.figures;"
        "print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


@pytest.mark.parametrize(
    "overrides",
    [
        ["agent=dqn"],
        ["agent=sac", "env.actions=continuous"],
        ["agent=td3", "env.actions=continuous"],
    ],
)
def test_a_peer_without_the_extra_is_one_line_and_exit_2(tmp_path, overrides):
    # The extra hidden from this process: a None in sys.modules makes find_spec say "absent".
    code = (
        "import sys; sys.modules['stable_baselines3'] = sys.modules['torch'] = None;"
        "from corridor_rl.cli.main import main; sys.exit(main(sys.argv[1:]))"
    )
    where = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-c", code, "train", *overrides, "+experiment=smoke",
         f"hydra.run.dir={where}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "peers" in lines[0] and "make peers" in lines[0], lines[0]
    assert not where.exists()


class Recorder(Agent):
    """Learns nothing; keeps every transition it is shown (the loop's own view)."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def learn(self, obs, action, reward, next_obs, terminal, pose=None):
        self.seen.append((np.array(obs), action, reward, np.array(next_obs), terminal))


def test_the_supplied_teacher_gives_a_forward_u_in_a_continuous_env():
    # docs/design.md §6.1: the new heading uniform on (0, π), then bump avoidance (which can
    # only be needed near a wall); u is a float in [-1, 1].
    env = CorridorEnv(actions="continuous", max_steps=60)
    env.reset(seed=0)
    agent, rng = Recorder(), np.random.default_rng(1)
    headings = []
    for _ in range(5):
        ep = agent.train_episode(env, Supplied(), 0.1, rng)
        assert ep.steps >= 1
        headings.append(env.pose[2])
    us = [t[1] for t in agent.seen]
    assert all(isinstance(u, float) and -1.0 <= u <= 1.0 for u in us)
    assert len(set(us)) == len(us)  # real draws, not a lattice
    assert all(0.0 < h % TWO_PI < math.pi for h in headings)  # the last move went forward


# -- with the extra -------------------------------------------------------------------------
peers = pytest.mark.peers


def tiny_config(name: str, seed: int = 0, **schedule):
    from corridor_rl.learn.config import DQNConfig, SACConfig, TD3Config
    from corridor_rl.run.config import EvalConfig, ScheduleConfig, TrainConfig
    from corridor_rl.sim.config import EnvConfig

    agent = {"dqn": DQNConfig, "sac": SACConfig, "td3": TD3Config}[name](
        learning_starts=50, batch_size=16, net_arch=[16, 16]
    )
    return TrainConfig(
        env=EnvConfig(max_steps=150, actions="discrete" if name == "dqn" else "continuous"),
        agent=agent,
        schedule=ScheduleConfig(**{"phase1_rounds": 3, "phase2_rounds": 2, **schedule}),
        eval=EvalConfig(every=2, episodes=2),
        seed=seed,
        progress=False,
    )


@peers
@pytest.mark.parametrize("name", ["dqn", "sac", "td3"])
def test_the_same_seed_gives_the_same_files(tmp_path: Path, name):
    pytest.importorskip("stable_baselines3")
    from corridor_rl.run.experiment import run_experiment

    texts = []
    for i in range(2):
        out = tmp_path / str(i)
        out.mkdir()
        summary = run_experiment(tiny_config(name, seed=4), out)
        assert (out / f"{name}.zip").is_file()  # the model, as SB3 saves it
        texts.append([(out / f).read_bytes() for f in ("eval.csv", "paths.csv")])
        texts[-1].append(b"".join(line.rsplit(b",", 2)[0] for line in (out / "train.csv")
                                  .read_bytes().splitlines()))  # fmt: skip
    assert texts[0] == texts[1]
    assert summary["agent"] == name and summary["training_points"] == summary["env_steps"]


@peers
@pytest.mark.parametrize("name", ["dqn", "sac", "td3"])
def test_the_buffer_holds_exactly_the_teachers_transitions(name):
    pytest.importorskip("stable_baselines3")
    from corridor_rl.learn.registry import make_agent

    cfg = tiny_config(name)
    runs = []
    for agent in (make_agent(cfg.agent, cfg.env, 0), Recorder()):
        env = CorridorEnv.from_config(cfg.env)
        env.reset(seed=11)
        rng = np.random.default_rng(12)
        steps = sum(agent.train_episode(env, Supplied(), 0.1, rng, k).steps for k in range(3))
        runs.append((agent, steps, rng.random()))
    (peer, steps, draw), (recorder, steps_r, draw_r) = runs
    assert steps == steps_r == peer.n == peer.buffer_size == len(recorder.seen)
    assert draw == draw_r  # the peer drew nothing from the policy stream in phase one
    b = peer.model.replay_buffer
    seen = recorder.seen
    np.testing.assert_array_equal(b.observations[:steps, 0], [t[0] for t in seen])
    np.testing.assert_array_equal(b.next_observations[:steps, 0], [t[3] for t in seen])
    np.testing.assert_array_equal(b.actions[:steps, 0, 0], np.float32([t[1] for t in seen]))
    np.testing.assert_array_equal(b.rewards[:steps, 0], [t[2] for t in seen])
    np.testing.assert_array_equal(b.dones[:steps, 0], [t[4] for t in seen])


@peers
def test_train_and_plot_the_peers_with_a_learner(tmp_path: Path):
    pytest.importorskip("stable_baselines3")
    root = tmp_path / "runs"
    run_cli("train", "agent=dqn", *TINY, f"hydra.run.dir={root / 'dqn'}")
    run_cli("train", "agent=sac", "env.actions=continuous", *TINY, f"hydra.run.dir={root / 'sac'}")
    run_cli("train", "agent=td3", "env.actions=continuous", *TINY, f"hydra.run.dir={root / 'td3'}")
    run_cli("train", *TINY[:4], f"hydra.run.dir={root / 'hedger'}")
    for name in ("dqn", "sac", "td3"):
        assert (root / name / f"{name}.zip").is_file()
        assert (root / name / "summary.json").is_file()
    from stable_baselines3 import DQN

    DQN.load(root / "dqn" / "dqn.zip", device="cpu")  # SB3 reads back what it saved
    run_cli("plot", str(root), "--out", str(tmp_path / "plots"))
    summary = (tmp_path / "plots" / "summary.csv").read_text()
    assert all(name in summary for name in ("dqn", "sac", "td3", "hedger")), summary


@peers
def test_a_long_budget_stops_at_the_step_cap(tmp_path: Path):
    pytest.importorskip("stable_baselines3")
    from corridor_rl.run.experiment import run_experiment

    cfg = tiny_config("dqn", phase2_rounds=40, max_env_steps=600)
    summary = run_experiment(cfg, tmp_path)
    assert summary["rounds"] < cfg.schedule.total and summary["rounds"] % 2 == 0
    assert summary["env_steps"] >= 600


@peers
@pytest.mark.parametrize("name", ["dqn", "sac", "td3"])
def test_a_peer_learns_with_no_teacher(tmp_path: Path, name):
    # The teacher question (conf/sweep/peers_*_scratch.yaml): schedule.phase1_rounds=0, every
    # round under the peer's own control from an empty buffer.
    pytest.importorskip("stable_baselines3")
    from corridor_rl.run.experiment import run_experiment

    summary = run_experiment(tiny_config(name, phase1_rounds=0, phase2_rounds=4), tmp_path)
    train = (tmp_path / "train.csv").read_text().splitlines()
    phases = [line.split(",")[1] for line in train[1:]]
    assert phases == ["2"] * 4 and summary["rounds"] == 4
    assert summary["training_points"] == summary["env_steps"] > 0  # its own transitions


@peers
def test_td3_explores_at_random_before_learning_starts_then_follows_its_actor():
    # SB3's _sample_action: uniform u before learning_starts transitions, then the actor
    # (SB3's default action_noise=None: no noise), with the project's bump avoidance after.
    pytest.importorskip("stable_baselines3")
    from corridor_rl.learn.registry import make_agent

    cfg = tiny_config("td3")
    peer = make_agent(cfg.agent, cfg.env, 0)
    env = CorridorEnv.from_config(cfg.env)
    obs, _ = env.reset(seed=3)
    geometry = env.geometry
    far = (150.0, 300.0, math.pi / 2)  # mid-corridor, heading for the goal: no bump to avoid
    from corridor_rl.sim.actions import random_u

    same = np.random.default_rng(5)
    draws = [random_u(same) for _ in range(3)]
    rng = np.random.default_rng(5)
    assert [peer.explore(obs, far, geometry, 0.1, rng) for _ in range(3)] == draws
    assert len(set(draws)) == 3 and all(-1.0 <= u <= 1.0 for u in draws)
    peer.n = cfg.agent.learning_starts
    greedy = peer.greedy(obs, far, geometry, rng)
    assert peer.explore(obs, far, geometry, 0.1, rng) == greedy
