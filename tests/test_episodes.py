"""The episode loops and seed streams (docs/design.md §2 and 4), checked directly.

HEDGER's episodes run compiled (kernels.train_episode / eval_episode); any other agent runs
through the agents' one Python loop (learn/agent.py). Both must make the same moves from the
same draws, so the compiled loops are checked against the Python ones on twin learners, and
both against what the spec says: the evaluation noise rate, and that the learner records the
action taken after bump avoidance.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import reference_loops as ref

from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.learn.teachers import Supplied
from corridor_rl.run import experiment as ex
from corridor_rl.run.config import EvalConfig, ScheduleConfig, TrainConfig
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv, is_blocked, move

N_ACTIONS = 12


def prefers_straight_on() -> Hedger:
    """A Hedger whose greedy action is 11 (straight on) everywhere: a training set with q = 1
    at a = 1 and q = 0 at every other lattice action, fitted by global linear regression."""
    h = Hedger(HedgerConfig(bandwidth=10.0, ivh=False, q_bounds=False), N_ACTIONS)
    rng = np.random.default_rng(0)
    for s in rng.uniform(0, 1, (60, 3)):
        for a in range(N_ACTIONS):
            h.add([*s, (a + 1) / N_ACTIONS], 1.0 if a == N_ACTIONS - 1 else 0.0)
    return h


def turn_taken(before, after) -> int:
    """The action whose turn takes heading `before` to `after`."""
    step = (after - before) % (2 * math.pi) / (2 * math.pi / N_ACTIONS)
    action = round(step) - 1
    assert abs(step - round(step)) < 1e-9
    return action % N_ACTIONS


@pytest.mark.parametrize("loop", [ref.compiled_eval, ref.python_eval])
def test_evaluation_noise_rate(loop):
    # One-step episodes from the start pose, where no move is blocked: the greedy action is 11,
    # and with probability noise a uniform action is taken instead (11 with chance 1/12).
    h = prefers_straight_on()
    env = CorridorEnv(max_steps=1)
    env.reset(seed=1)
    assert all(np.argmax(h.q_values(env.reset()[0])) == 11 for _ in range(20))
    rng = np.random.default_rng(2)
    noise, n = 0.3, 3000
    other = 0
    for _ in range(n):
        ep = loop(env, h, noise, rng, True)
        (x0, y0, h0), (_, _, h1) = ep.poses
        assert not any(is_blocked(x0, y0, h0, a, env.geometry) for a in range(N_ACTIONS))
        other += turn_taken(h0, h1) != 11
    p = noise * 11 / 12
    assert abs(other - n * p) < 5 * math.sqrt(n * p * (1 - p)), other


def python_train(env, agent, supplied, epsilon, rng):
    """The Python loop with the compiled loop's arguments (phase one's teacher: supplied)."""
    return ref.python_train(env, agent, Supplied() if supplied else None, epsilon, rng, 0)


@pytest.mark.parametrize("loop", [ref.compiled_train, python_train])
def test_the_learner_records_the_action_after_bump_avoidance(loop):
    # Start touching the left wall: every supplied (forward) action that turns left is blocked
    # and replaced. The point the learner adds holds the action actually taken, the one whose
    # move reproduces the next pose.
    env = CorridorEnv(start_x=10.0, max_steps=1)
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    replaced = 0
    for _ in range(300):
        h = Hedger(HedgerConfig(), N_ACTIONS)
        state = env.np_random.bit_generator.state  # peek at the heading reset will draw
        heading = env.np_random.uniform(0.0, 2 * math.pi)
        env.np_random.bit_generator.state = state
        loop(env, h, True, 0.0, rng)
        assert h.n == 1
        action = round(h.points[0, 3] * N_ACTIONS) - 1
        assert not is_blocked(10.0, 40.0, heading, action, env.geometry)
        forward = [a for a in range(N_ACTIONS) if math.sin(heading + (a + 1) * math.pi / 6) > 0]
        replaced += any(is_blocked(10.0, 40.0, heading, a, env.geometry) for a in forward)
        x, y, _, bumped = move(10.0, 40.0, heading, action, env.geometry)
        assert not bumped and (x, y) != (10.0, 40.0)
    assert replaced > 100  # blocked choices did come up, and none was recorded


def twin_runs(loop_a, loop_b, phase1: bool, seed: int):
    """The same episodes through two loops on twin learners, from the same seeds."""
    out = []
    for loop in (loop_a, loop_b):
        h = Hedger(HedgerConfig(), N_ACTIONS)
        env = CorridorEnv(max_steps=250)
        env.reset(seed=seed)
        rng = np.random.default_rng(seed + 1)
        episodes = [loop(env, h, True, 0.1, rng) for _ in range(3)]
        if not phase1:
            episodes += [loop(env, h, False, 0.1, rng) for _ in range(3)]
        out.append((episodes, h, rng.random()))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_training_equals_the_python_loop(seed):
    (ea, ha, na), (eb, hb, nb) = twin_runs(ref.compiled_train, python_train, False, seed)
    assert ea == eb
    assert np.array_equal(ha.points, hb.points)
    assert np.array_equal(ha.values, hb.values)
    assert np.array_equal(ha.reason_counts, hb.reason_counts)
    assert (ha.r_min, ha.r_max) == (hb.r_min, hb.r_max)
    assert na == nb  # the same number of draws from the policy's stream


def test_compiled_evaluation_equals_the_python_loop():
    (_, h, _), _ = twin_runs(ref.compiled_train, ref.compiled_train, False, 5)
    runs = []
    for loop in (ref.compiled_eval, ref.python_eval):
        env = CorridorEnv(max_steps=400)
        env.reset(seed=7)
        rng = np.random.default_rng(8)
        runs.append(([loop(env, h, 0.05, rng, True) for _ in range(4)], rng.random()))
    assert runs[0] == runs[1]
    assert any(len(ep.poses) > 2 for ep in runs[0][0])


def tiny(seed=3, **eval_kw) -> TrainConfig:
    return TrainConfig(
        env=EnvConfig(max_steps=300),
        schedule=ScheduleConfig(phase1_rounds=3, phase2_rounds=3),
        eval=EvalConfig(**{"every": 2, "episodes": 2, **eval_kw}),
        seed=seed,
        progress=False,
    )


def test_changing_eval_leaves_train_csv_unchanged(tmp_path: Path):
    logs = []
    for i, kw in enumerate([{}, {"noise": 0.5}, {"episodes": 4, "every": 1}, {"every": 6}]):
        out = tmp_path / str(i)
        out.mkdir()
        ex.run_experiment(tiny(**kw), out)
        logs.append(pd.read_csv(out / "train.csv").drop(columns=["wall_s", "cpu_s"]))
    for log in logs[1:]:
        pd.testing.assert_frame_equal(logs[0], log)


def test_seed_streams_are_independent_and_reproducible():
    a, b, c = ex.Streams.from_seed(0), ex.Streams.from_seed(0), ex.Streams.from_seed(1)
    assert a.train_env_seed == b.train_env_seed != c.train_env_seed
    assert a.eval_env_seed == b.eval_env_seed != a.train_env_seed
    assert a.policy.random() == b.policy.random()
    assert a.evaluation.random() == b.evaluation.random()
    draws = [s.random(1000) for s in (a.policy, a.evaluation, c.policy)]
    for i in range(3):
        for j in range(i + 1, 3):
            assert abs(np.corrcoef(draws[i], draws[j])[0, 1]) < 0.15
