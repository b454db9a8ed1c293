"""HEDGER's value models (learn/values.py): each kind built through the registry trains and
evaluates, its compiled episodes equal the Python loop, every public method it cannot answer
refuses in one line naming the kind, and the config check reads the models' declarations."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_cli

from corridor_rl import kernels
from corridor_rl.common.checks import ConfigError
from corridor_rl.learn.agent import Agent
from corridor_rl.learn.config import HedgerConfig, TeacherConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.learn.registry import check_combination, make_agent
from corridor_rl.learn.teachers import Supplied
from corridor_rl.learn.values import (
    VALUE_MODELS,
    AfterstateV,
    DirectionQ,
    RealAfterstateV,
    RealQ,
    TurnQ,
)
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv

IDS = [m.key for m in VALUE_MODELS]


def built(model, **env):
    """The agent of `model` built through the registry, with its environment."""
    env_config = EnvConfig(actions=model.actions, **env)
    config = HedgerConfig(values=model.values, action_input=model.action_input, alpha=0.9)
    return make_agent(config, env_config), CorridorEnv.from_config(env_config)


def one_line(ex: pytest.ExceptionInfo, *words) -> None:
    text = str(ex.value)
    assert "\n" not in text
    for word in words:
        assert word in text, text


def test_the_kind_markers_never_compare_equal():
    markers = kernels.KINDS
    for i, a in enumerate(markers):
        for b in markers[i + 1 :]:
            assert a != b and type(a) is not type(b)
    assert kernels.TURN != 0 and kernels.REAL != 0.0  # as DISCRETE = 0 and CONTINUOUS = 0.0 did
    assert {type(m.marker) for m in VALUE_MODELS} == {type(k) for k in markers}


@pytest.mark.parametrize("model", VALUE_MODELS, ids=IDS)
def test_every_kind_builds_through_the_registry_trains_and_evaluates(model):
    agent, env = built(model, max_steps=150)
    assert type(agent) is Hedger and type(agent.value_model) is model
    env.reset(seed=1)
    rng = np.random.default_rng(2)
    steps = 0
    for k, teacher in enumerate((Supplied(), Supplied(), None)):
        episode = agent.train_episode(env, teacher, 0.1, rng, k)
        assert 1 <= episode.steps <= 150
        steps += episode.steps
    assert agent.n == steps  # one training point per step
    evaluation = agent.eval_episode(env, 0.05, rng, True)
    assert len(evaluation.poses) == evaluation.steps + 1
    value, _ = agent.state_value((150.0, 400.0, np.pi / 2))
    assert np.isfinite(value)


@pytest.mark.parametrize("model", VALUE_MODELS, ids=IDS)
def test_compiled_episodes_equal_the_python_loop(model):
    """Every model's explore, greedy and learn (the Python loop) against its compiled episodes:
    the same training set, counts and evaluation path, bit for bit."""
    twins = []
    for python in (False, True):
        agent, env = built(model, max_steps=200)
        env.reset(seed=4)
        rng = np.random.default_rng(5)
        for k in range(5):
            teacher = Supplied() if k < 3 else None
            run = Agent.train_episode if python else type(agent).train_episode
            run(agent, env, teacher, 0.1, rng, k)
        run = Agent.eval_episode if python else type(agent).eval_episode
        poses = run(agent, env, 0.05, rng, True).poses
        twins.append((agent.points.copy(), agent.values.copy(), agent.reason_counts.copy(), poses))
    (p1, v1, r1, e1), (p2, v2, r2, e2) = twins
    assert np.array_equal(p1, p2) and np.array_equal(v1, v2) and np.array_equal(r1, r2)
    assert e1 == e2


# -- refusals: one line, naming the kind -----------------------------------------------------
OBS = (0.5, 0.5, 0.5)
POSE = (150.0, 400.0, 1.0)
REFUSALS = [
    (TurnQ, "best_action", (OBS,), "env.actions=continuous"),
    (TurnQ, "best_move", (POSE,), "afterstates with real actions"),
    (RealQ, "action_values", (POSE,), "best_action"),
    (AfterstateV, "query_input", (OBS, 0), "no input per action"),
    (AfterstateV, "batch", (OBS,), "q_values"),
    (AfterstateV, "q_values", (OBS,), "action_values(pose)"),
    (AfterstateV, "q_values_with_reasons", (OBS,), "action_values(pose)"),
    (AfterstateV, "update", (OBS, 0, 0.0, OBS, False), "learn("),
    (AfterstateV, "best_action", (OBS,), "env.actions=continuous"),
    (AfterstateV, "greedy_value", (OBS,), "env.actions=continuous"),
    (AfterstateV, "learn", (OBS, 0, 0.0, OBS, False), "pose="),
    (DirectionQ, "batch", (OBS,), "q_values"),
    (DirectionQ, "best_action", (OBS,), "env.actions=continuous"),
    (RealAfterstateV, "action_values", (POSE,), "best_move(pose)"),
    (RealAfterstateV, "q_values", (OBS,), "best_move(pose)"),
    (RealAfterstateV, "update", (OBS, 0.0, 0.0, OBS, False), "learn("),
    (RealAfterstateV, "query_input", (OBS, 0.0), "no input per action"),
    (RealAfterstateV, "learn", (OBS, 0.0, 0.0, OBS, False), "pose="),
]


@pytest.mark.parametrize(
    ("model", "method", "args", "hint"), REFUSALS, ids=[f"{m.key}-{f}" for m, f, *_ in REFUSALS]
)
def test_a_method_the_kind_cannot_answer_refuses_in_one_line(model, method, args, hint):
    agent, _ = built(model)
    with pytest.raises(ValueError) as ex:
        getattr(agent, method)(*args)
    one_line(ex, f"Hedger.{method.removesuffix('_with_reasons')}", model.name, hint)


def test_the_afterstate_model_needs_its_corridor_when_built():
    with pytest.raises(ValueError) as ex:
        Hedger(HedgerConfig(values="afterstate"), 12)
    one_line(ex, "V over afterstates", "task=")


@pytest.mark.parametrize("model", VALUE_MODELS, ids=IDS)
def test_an_episode_in_another_corridor_is_refused(model):
    agent, _ = built(model)
    other = CorridorEnv(actions=model.actions, goal_reward=5.0)
    with pytest.raises(ValueError) as ex:
        agent.eval_episode(other, 0.0, np.random.default_rng(0), False)
    one_line(ex, model.name, "corridor")
    wrong = CorridorEnv(actions="discrete" if model.actions == "continuous" else "continuous")
    with pytest.raises(ValueError) as ex:
        agent.train_episode(wrong, Supplied(), 0.1, np.random.default_rng(0))
    one_line(ex, model.name, f"takes env.actions={model.actions}")


def test_a_file_of_another_kind_is_refused(tmp_path):
    turn, env = built(TurnQ, max_steps=100)
    env.reset(seed=0)
    turn.train_episode(env, Supplied(), 0.1, np.random.default_rng(0))
    turn.save(tmp_path / "hedger.npz")
    after, _ = built(AfterstateV)
    with np.load(tmp_path / "hedger.npz") as data, pytest.raises(ValueError) as ex:
        after.restore(data)
    one_line(ex, "turn", "V over afterstates")
    again, _ = built(TurnQ)
    with np.load(tmp_path / "hedger.npz") as data:
        again.restore(data)
    assert np.array_equal(again.points, turn.points) and np.array_equal(again.values, turn.values)


# -- the config check reads the declarations --------------------------------------------------
def test_every_declared_combination_passes_and_the_others_name_their_key():
    for model in VALUE_MODELS:
        agent = HedgerConfig(values=model.values, action_input=model.action_input)
        for teacher in model.teachers:
            check_combination(agent, EnvConfig(actions=model.actions), TeacherConfig(teacher, "x"))
    cases = [
        (HedgerConfig(values="afterstate"), "continuous", "scripted", "teacher.name"),
        (HedgerConfig(action_input="direction"), "continuous", "supplied", "agent.action_input"),
        (
            HedgerConfig(values="afterstate", action_input="direction"),
            "discrete",
            "supplied",
            "agent.action_input",
        ),
        (HedgerConfig(), "continuous", "scripted", "teacher.name"),
    ]
    for agent, actions, teacher, key in cases:
        with pytest.raises(ConfigError) as ex:
            check_combination(agent, EnvConfig(actions=actions), TeacherConfig(teacher, "x"))
        assert ex.value.key == key, str(ex.value)


def test_ladder_of_a_kind_without_one_says_so_in_one_line(tmp_path, monkeypatch, capsys):
    from corridor_rl.cli.ladder import ladder_command
    from corridor_rl.learn.values import AfterstateV

    run = tmp_path / "best"
    run_cli("train", "+experiment=smoke", "agent.values=afterstate", f"hydra.run.dir={run}")
    monkeypatch.setattr(AfterstateV, "ladder", False)  # a kind that declares no ladder
    code = ladder_command([str(tmp_path), "--episodes", "1"])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "V over afterstates" in lines[0] and "no ladder yet" in lines[0]
    assert "Traceback" not in err
