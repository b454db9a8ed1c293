"""The study's other agents: tabular Q-learning and fixed controllers (docs/design.md §6.2).

A fixed controller is a row of the same table as the learners only if it is evaluated exactly as
they are; `test_controller_is_evaluated_as_a_learner_is` checks that against a learner whose
greedy action is, by construction, the controller's.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

from corridor_rl.learn.agent import Agent, ValueAgent
from corridor_rl.learn.config import ControllerConfig, TabularConfig
from corridor_rl.learn.controllers import FixedController
from corridor_rl.learn.tabular import TabularQ
from corridor_rl.learn.teachers import Supplied, scripted_action
from corridor_rl.sim.env import CorridorEnv, turn

DEG = math.pi / 180.0


# -- the scripted controller ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("x", "y", "heading_deg", "expected"),
    [
        # At the start, below the target's middle: the bearing is 90 degrees.
        (150.0, 40.0, 90.0, 11),  # already facing it: the 360-degree turn (straight on)
        (150.0, 40.0, 0.0, 2),  # facing right: turn 90 (action 2)
        (150.0, 40.0, 180.0, 8),  # facing left: turn 270 = -90 (action 8)
        (150.0, 40.0, 270.0, 5),  # facing back: 180 (action 5)
        # Bearing from (0+..., 400) to (150, 800): atan2(400, 140) = 70.7 degrees; from heading
        # 0 the lattice offers 60 (10.7 off) and 90 (19.3 off): 60 is action 1.
        (10.0, 400.0, 0.0, 1),
    ],
)
def test_scripted_action_by_hand(x, y, heading_deg, expected):
    assert scripted_action((x, y, heading_deg * DEG), CorridorEnv().geometry) == expected


def test_scripted_action_ties_go_to_the_smaller_turn():
    # Bearing 90; from heading 75 the closest lattice headings are 105 (action 0, a 30-degree
    # turn) and 75 (action 11, straight on), both 15 off: straight on is the smaller turn.
    assert scripted_action((150.0, 40.0, 75.0 * DEG), CorridorEnv().geometry) == 11
    # From heading 105: 75 (turn -30, action 10) and 105 (straight, action 11) tie; straight wins.
    assert scripted_action((150.0, 40.0, 105.0 * DEG), CorridorEnv().geometry) == 11
    # From 60: 90 exactly (action 0).
    assert scripted_action((150.0, 40.0, 60.0 * DEG), CorridorEnv().geometry) == 0


def test_scripted_action_is_closest_to_the_bearing_everywhere():
    rng = np.random.default_rng(3)
    g = CorridorEnv().geometry
    for _ in range(500):
        x, y, h = rng.uniform(10, 290), rng.uniform(10, 750), rng.uniform(0, 2 * math.pi)
        a = scripted_action((x, y, h), g)
        bearing = math.atan2(g.length - y, g.width / 2 - x)
        off = [
            abs((turn(h, b, 12) - bearing + math.pi) % (2 * math.pi) - math.pi) for b in range(12)
        ]
        assert off[a] <= min(off) + 1e-9


# -- the controller agent is evaluated as a learner is ----------------------------------------
class ScriptedLearner(ValueAgent):
    """A stand-in learner whose Q is 1 for the scripted action and 0 elsewhere: its greedy
    action is the controller's, through the learner's own evaluation code."""

    def __init__(self, env: CorridorEnv):
        super().__init__()
        self.env = env

    def q_values(self, obs):
        x, y, heading = self.env.pose
        q = np.zeros(12)
        q[scripted_action((x, y, heading), self.env.geometry)] = 1.0
        return q


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_controller_is_evaluated_as_a_learner_is(seed):
    env_a, env_b = CorridorEnv(), CorridorEnv()
    env_a.reset(seed=seed)
    env_b.reset(seed=seed)
    rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
    controller = FixedController(ControllerConfig(controller="scripted"), 12)
    learner = ScriptedLearner(env_b)
    for _ in range(3):
        a = controller.eval_episode(env_a, 0.2, rng_a, record=True)
        b = learner.eval_episode(env_b, 0.2, rng_b, record=True)
        assert (a.steps, a.success, a.poses) == (b.steps, b.success, b.poses)


def test_controller_runs_write_what_learners_write(tmp_path):
    run = tmp_path / "run"
    run_cli("train", "+experiment=smoke", "agent=controller", "agent.controller=scripted",
            f"hydra.run.dir={run}")  # fmt: skip
    summary = json.loads((run / "summary.json").read_text())
    train = pd.read_csv(run / "train.csv")
    assert summary["agent"] == "controller" and summary["training_points"] == 0
    assert (train["training_points"] == 0).all() and not (run / "hedger.npz").exists()
    evals = pd.read_csv(run / "eval.csv")
    assert evals["success"].all()  # heading for the target reaches it within 300 steps
    out = tmp_path / "plots"
    run_cli("plot", str(run), "--out", str(out))
    assert (out / "steps_to_goal.png").is_file() and not (out / "q_map.png").exists()


# -- tabular Q-learning -----------------------------------------------------------------------
def test_tabular_cells_by_hand():
    agent = TabularQ(TabularConfig(bins_d=4, bins_w=2, bins_theta=3), 12)
    assert agent.cell((0.0, 0.0, 0.0)) == (0, 0, 0)
    assert agent.cell((0.26, 0.5, 0.34)) == (1, 1, 1)
    assert agent.cell((1.0, 1.0, 1.0)) == (3, 1, 2)  # 1.0 falls in the last bin


def test_tabular_update_by_hand():
    agent = TabularQ(TabularConfig(alpha=0.5, gamma=0.9, bins_d=2, bins_w=1, bins_theta=1), 3)
    s, s_next = (0.9, 0.5, 0.5), (0.2, 0.5, 0.5)  # cells (1,0,0) and (0,0,0)
    agent.table[0, 0, 0] = [1.0, 4.0, 2.0]
    agent.table[1, 0, 0] = [0.0, 3.0, 0.0]
    # Q(s, 1) = 3 + 0.5 * (0 + 0.9 * max(1, 4, 2) - 3) = 3 + 0.5 * 0.6 = 3.3
    assert agent.update(s, 1, 0.0, s_next, False) == pytest.approx(3.3, rel=1e-15)
    # Terminal: no bootstrap. Q(s', 0) = 1 + 0.5 * (10 - 1) = 5.5
    assert agent.update(s_next, 0, 10.0, s, True) == pytest.approx(5.5, rel=1e-15)
    assert agent.table[1, 0, 0].tolist() == pytest.approx([0.0, 3.3, 0.0])
    assert agent.n == 2 and agent.q_bounds == (0.0, pytest.approx(100.0))


def test_tabular_compiled_episodes_equal_the_python_loop():
    """The compiled episodes (kernels.TABULAR) against the agents' Python loop on twin tables:
    three supplied rounds, five of its own, three recorded evaluations, the same table, counts,
    episodes and draws, bit for bit."""
    twins = []
    for python in (False, True):
        agent = TabularQ(TabularConfig(bins_d=8), 12)
        env = CorridorEnv(max_steps=300)
        env.reset(seed=4)
        rng = np.random.default_rng(5)
        train = Agent.train_episode if python else TabularQ.train_episode
        episodes = [train(agent, env, Supplied() if k < 3 else None, 0.1, rng, k) for k in range(8)]
        run = Agent.eval_episode if python else TabularQ.eval_episode
        episodes += [run(agent, env, 0.05, rng, True) for _ in range(3)]
        twins.append((agent.table, (agent.n, agent.r_min, agent.r_max), episodes, rng.random()))
    (t1, c1, e1, d1), (t2, c2, e2, d2) = twins
    assert np.array_equal(t1, t2) and c1 == c2 and e1 == e2 and d1 == d2
    assert c1[0] == sum(e.steps for e in e1[:8]) and c1[2] == 10.0  # the goal was reached
    assert len({e.steps for e in e1}) > 2 and all(len(e.poses) == e.steps + 1 for e in e1[8:])


def test_tabular_run_is_deterministic(tmp_path):
    outs = []
    for name in ("a", "b"):
        run = tmp_path / name
        run_cli("train", "+experiment=smoke", "agent=tabular", "seed=4", f"hydra.run.dir={run}")
        outs.append((run / "eval.csv").read_bytes() + (run / "tabular.npz").read_bytes())
    assert outs[0] == outs[1]


@pytest.mark.parametrize(
    ("override", "key"),
    [("agent.bins_d=0", "agent.bins_d"), ("agent.controller=joystick", "agent.controller")],
)
def test_bad_agent_settings_exit_2_with_one_line(tmp_path, override, key):
    agent = "agent=tabular" if "bins" in override else "agent=controller"
    proc = run_cli("train", agent, override, f"hydra.run.dir={tmp_path / 'r'}", check=False)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert key in proc.stderr and not (tmp_path / "r").exists()
