"""The value ladder (report/ladder.py, docs/design.md §7) against hand-worked values: Q*_ideal by
hand geometry, the observation inverted, fitted Q iteration on a set whose answer is known, the
compiled backup against a second formula, and `corridor-rl ladder` end to end."""

from __future__ import annotations

import hashlib
import json
import math
import shutil

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

from corridor_rl import kernels
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.report import ladder as ld
from corridor_rl.report import ladder_kinds as kinds
from corridor_rl.report.ideal import IdealValue, pose_of
from corridor_rl.sim.env import CorridorEnv, observe
from corridor_rl.sim.obstacles import optimum

G, GAMMA = 10.0, 0.99
UP = math.pi / 2


def ideal(**env) -> IdealValue:
    return IdealValue(CorridorEnv(**env), GAMMA)


def test_the_observation_inverts_to_its_pose():
    env = CorridorEnv()
    rng = np.random.default_rng(0)
    for x, y, h in zip(rng.uniform(10, 290, 200), rng.uniform(10, 790, 200),
                       rng.uniform(0, 2 * math.pi, 200), strict=True):  # fmt: skip
        px, py, ph = pose_of(observe(x, y, h, env.geometry), env.geometry)
        assert px == pytest.approx(x, abs=1e-9) and py == pytest.approx(y, abs=1e-9)
        assert math.cos(ph - h) == pytest.approx(1.0, abs=1e-12)


def test_q_star_ideal_by_hand():
    q = ideal()
    # Facing +x, a quarter turn (action 2 of 12: 90°) moves up 10 px to y = 50: 700 px, 70
    # steps, to the goal line at 750: Q = γ·G·γ^69.
    assert q.after((150.0, 40.0, 0.0), 2) == pytest.approx(G * GAMMA**70, rel=1e-12)
    # Straight on (action 11, 360°) from y = 745 facing up enters the reward area: Q = G.
    assert q.after((150.0, 745.0, UP), 11) == G
    # Straight into the start wall is blocked: the robot stays at y = 15, 735 px, 73.5 steps.
    assert q.after((150.0, 15.0, 3 * UP), 11) == pytest.approx(G * GAMMA**73.5, rel=1e-12)
    # Fractional steps: 4.5 px short of the line after the move counts as one step (m >= 1).
    assert q.after((150.0, 735.5, UP), 11) == pytest.approx(G * GAMMA, rel=1e-12)


def test_q_star_ideal_goes_round_obstacles():
    pillar = [[150.0, 400.0, 50.0]]
    q = ideal(obstacles=pillar)
    g = q.geometry
    for x, y in [(100.0, 200.0), (150.0, 300.0), (40.0, 420.0)]:
        exact = optimum(g.width, g.length, g.robot_radius, g.reward_depth, g.obstacles, x, y)
        assert q.distance(x, y) == pytest.approx(exact.length, rel=1e-12)
        assert q.distance(x, y) > g.goal_y - y - 1e-9  # never shorter than the straight line
    assert ideal().distance(150.0, 300.0) == 450.0


def test_values_at_points_are_those_of_their_poses():
    q = ideal()
    rng = np.random.default_rng(1)
    points, expected = [], []
    for _ in range(100):
        pose = (rng.uniform(20, 280), rng.uniform(20, 740), rng.uniform(0, 2 * math.pi))
        a = int(rng.integers(12))
        points.append([*observe(*pose, q.geometry), (a + 1) / 12])
        expected.append(q.after(pose, a))
    assert np.allclose(kinds.ACTIONS.exact(q, np.array(points)), expected, rtol=1e-9)


def near_goal_learner() -> Hedger:
    """Points one straight step short of the reward area, facing up: every transition ends the
    episode with the goal reward, so fitted Q iteration must land on G in two sweeps."""
    env = CorridorEnv()
    h = Hedger(HedgerConfig(), 12)
    rng = np.random.default_rng(2)
    for x, y in zip(rng.uniform(60, 240, 40), rng.uniform(741, 749, 40), strict=True):
        h.add([*observe(x, y, UP, env.geometry), 1.0], 0.0)
    h.r_max = G
    return h


def test_fitted_q_iteration_lands_on_the_terminal_rewards():
    h = near_goal_learner()
    data = kinds.ACTIONS.transitions(h, ideal(), None)
    sweeps, converged = ld.fitted_iteration(h, kinds.ACTIONS, data, CorridorEnv().task, GAMMA)
    assert (sweeps, converged) == (2, True)
    assert np.all(h.values == G)


def test_the_compiled_backup_is_r_plus_gamma_max_q():
    h = Hedger(HedgerConfig(bandwidth=0.3), 12)
    rng = np.random.default_rng(3)
    for _ in range(400):
        h.add([*rng.uniform(0.2, 0.8, 3), (rng.integers(12) + 1) / 12], float(rng.uniform(0, 5)))
    h.r_max = G
    states = rng.uniform(0.3, 0.7, (50, 3))
    rewards = rng.choice([0.0, G], 50)
    terminal = rewards > 0
    got = kernels.backups(h.model, states, rewards, terminal, GAMMA)
    by_hand = [r if t else r + GAMMA * h.q_values(s).max() for s, r, t in
               zip(states, rewards, terminal, strict=True)]  # fmt: skip
    assert np.array_equal(got, by_hand)


@pytest.mark.parametrize("off_grid", [False, True])
def test_planned_sweeps_give_the_compiled_backups_bit_for_bit(off_grid):
    """Sweeps of fitted Q iteration through one plan (kernels.fqi_plan) against `kernels.backups`
    on the same values, sweep after sweep as the values change, every fallback among them."""
    h = Hedger(HedgerConfig(bandwidth=0.15), 12)
    rng = np.random.default_rng(4)
    for _ in range(600):  # dense in the middle, sparse towards the edges
        x = np.clip(rng.normal(0.5, 0.15, 3), 0, 1)
        h.add([*x, (rng.integers(12) + 1) / 12], float(rng.uniform(0, 5)))
    if off_grid:  # a real action among them: the states near it are predicted as before
        h.add([0.5, 0.5, 0.5, 0.5 / 12], 1.0)
    h.values[rng.random(h.n) < 0.02] = 2000.0  # fits beyond q_max = G / (1 - γ): out of bounds
    h.r_max = G
    states = np.concatenate([rng.uniform(0, 1, (150, 3)), np.full((1, 3), 0.5)])
    rewards = rng.choice([0.0, G], states.shape[0], p=[0.9, 0.1])
    terminal = rewards > 0
    model = h.model
    total = kernels.fqi_candidate_count(model, states, terminal)
    plan = kernels.fqi_plan(model, states, terminal, total)
    solved = plan.status[~terminal] == kernels.FQI_SOLVE
    assert solved.any() and not solved.all()
    for reason in (kernels.TOO_FEW, kernels.OUTSIDE_HULL):
        assert (plan.status == reason).any(), reason
    assert (plan.status[~terminal, 0] == kernels.FQI_UNPLANNED).any() == off_grid
    xs, out_of_bounds = model.params.action_inputs, 0
    for _ in range(4):
        expected = kernels.backups(model, states, rewards, terminal, GAMMA)
        got = kernels.fqi_sweep(model, plan, states, rewards, terminal, GAMMA)
        assert np.array_equal(got, expected)
        for s in states[~terminal]:
            reasons = kernels.predict_actions(model, tuple(s), xs).reasons
            out_of_bounds += int((reasons == kernels.OUT_OF_BOUNDS).sum())
        # New values at the points, as a sweep of Rung 2 sets them (the bounds stay).
        h.values[:] = rng.uniform(-5.0, 1500.0, h.n)
    assert out_of_bounds > 0


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("ladder") / "sweep"
    run_cli("train", "-m", "+experiment=smoke", "seed=0,1", f"hydra.sweep.dir={out}")
    return out


def test_ladder_command_writes_each_runs_rungs(sweep):
    proc = run_cli("ladder", str(sweep), "--episodes", "3", "--jobs", "1")
    for seed in (0, 1):
        frame = pd.read_csv(sweep / str(seed) / ld.LADDER_FILE)
        assert list(frame["rung"]) == [0, 1, 2, 3]
        assert list(frame.columns) == list(ld.LADDER_COLUMNS)
        assert frame.loc[0, "agreement"] == 1.0 and frame.loc[0, "turn_error"] == 0.0
        assert frame.loc[1, "value_ratio"] == 1.0
        assert np.allclose(frame["ratio"] * 71, frame["final_steps"])  # smoke: optimum 71
    summary = pd.read_csv(sweep / "ladder.csv")
    assert list(summary["seeds"]) == [2, 2, 2, 2]
    assert proc.stdout.count("| default |") == 4
    before = (sweep / "0" / ld.LADDER_FILE).stat().st_mtime_ns
    run_cli("ladder", str(sweep), "--episodes", "3", "--jobs", "1", new_process=True)
    assert (sweep / "0" / ld.LADDER_FILE).stat().st_mtime_ns == before  # made once, reused


def test_a_rerun_reuses_only_rungs_made_with_its_options(sweep):
    """The same options: every file as it was, byte for byte; another --episodes, or a
    ladder.csv without its record (an older corridor-rl): made again, and the line says why."""
    args, runs = [str(sweep), "--jobs", "1"], [sweep / str(seed) for seed in (0, 1)]
    run_cli("ladder", *args, "--episodes", "3")
    made = {p: p.read_bytes() for r in runs for p in (r / ld.LADDER_FILE, r / ld.LADDER_OPTIONS)}
    proc = run_cli("ladder", *args, "--episodes", "3")
    assert {p: p.read_bytes() for p in made} == made
    assert "corridor-rl: ladder: reused 2 runs' rungs (same options)\n" in proc.stderr
    proc = run_cli("ladder", *args, "--episodes", "2")
    assert "ladder: recomputed 2 runs' rungs (made with --episodes 3)\n" in proc.stderr
    for r in runs:
        record = json.loads((r / ld.LADDER_OPTIONS).read_text())
        csv = (r / ld.LADDER_FILE).read_bytes()
        assert record == {"episodes": 2, "fqi": True, "sha256": hashlib.sha256(csv).hexdigest()}
    (runs[1] / ld.LADDER_OPTIONS).unlink()
    proc = run_cli("ladder", *args, "--episodes", "2")
    assert (
        "ladder: reused 1 run's rungs (same options); recomputed 1 (options not recorded: an "
        "older ladder.csv)\n" in proc.stderr
    )
    # Rung 2 on seed 0 only: seed 1's ladder.csv, made with it, serves without its Rung 2 row.
    proc = run_cli("ladder", *args, "--episodes", "2", "--fqi-seeds", "1")
    assert "ladder: reused 2 runs' rungs (same options)\n" in proc.stderr
    assert list(pd.read_csv(sweep / "ladder.csv")["seeds"]) == [2, 2, 1, 2]


def test_the_reuse_line():
    assert ld.reuse_line([ld.NEW, ld.NEW]) is None and ld.reuse_line(["fresh"]) is None
    made = "made with --episodes 2"
    assert ld.reuse_line([None, made, ld.UNKNOWN, made, ld.NEW]) == (
        "ladder: reused 1 run's rungs (same options); recomputed 3 (2 made with --episodes 2, "
        "1 options not recorded: an older ladder.csv); made 1 new"
    )


def test_ladder_refusals(tmp_path, sweep):
    for args, part in [
        ([str(tmp_path / "nothing")], "nothing"),
        ([str(sweep), "--episodes", "0"], "--episodes=0"),
    ]:
        proc = run_cli("ladder", *args, check=False)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert part in proc.stderr


def test_a_run_removed_while_the_ladder_runs_ends_in_one_line(tmp_path, sweep, monkeypatch):
    """A run's folder removed while its rungs were computed ended ladder in a traceback."""
    copy = tmp_path / "sweep"
    shutil.copytree(sweep, copy)
    real = ld.ladder

    def then_removed(run_dir, *args):
        rungs = real(run_dir, *args)
        shutil.rmtree(run_dir)
        return rungs

    monkeypatch.setattr(ld, "ladder", then_removed)
    proc = run_cli("ladder", str(copy), "--fresh", "--episodes", "2", "--jobs", "1", check=False)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"corridor-rl: {copy / '0'}: ") and "No such file" in lines[0]


def test_the_ladder_table_gives_no_interval_for_one_seed():
    """From one seed there is no bootstrap interval: the mean alone, not "[nan, nan]"."""
    from corridor_rl.report.ladder import markdown_ladder

    row = {"group": "default", "rung": 1, "name": "exact", "median_ratio": 1.2, "mean_ratio": 1.25,
           "mean_low": 1.1, "mean_high": 1.4, "value_ratio": 0.9, "agreement": 0.8,
           "turn_error": 3.0, "converged": 0}  # fmt: skip
    two = markdown_ladder(pd.DataFrame([{**row, "seeds": 2}])).splitlines()[-1]
    one = markdown_ladder(pd.DataFrame([{**row, "seeds": 1, "mean_low": math.nan,
                                         "mean_high": math.nan}])).splitlines()[-1]  # fmt: skip
    assert "| 1.25 [1.10, 1.40] |" in two
    assert "| 1.25 |" in one and "nan" not in one
