"""HEDGER over afterstates (agent.values=afterstate, docs/design.md §6.4) against hand-worked
cases: the 2-input fit against lstsq and a linear function, the hull, the lookahead by hand
geometry, one Algorithm 2 step by hand, the compiled loop against the Python one, and the
report's learner unchanged."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from helpers import run_cli

from corridor_rl import kernels
from corridor_rl.learn.agent import Agent
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.learn.teachers import Supplied
from corridor_rl.sim.env import CorridorEnv

UP = math.pi / 2
GAMMA = 0.99


def v_learner(**kw) -> Hedger:
    return Hedger(HedgerConfig(values="afterstate", **kw), 12, task=CorridorEnv().task)


def fill(h: Hedger, points, values) -> Hedger:
    for (d, w), v in zip(points, values, strict=True):
        h.add([d, w, 0.0, 0.0], float(v))
    h.r_max = 10.0
    return h


def predict(h, d, w):
    v, reason, _ = kernels.predict_low(h.model, (d, w, 0.0), 2, kernels._scratch_low(3))
    return v, int(reason)


def test_the_fit_is_weighted_least_squares_on_d_w():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.4, 0.6, (60, 2))
    vals = rng.uniform(1, 5, 60)
    h = fill(v_learner(bandwidth=0.2, ivh=False, q_bounds=False), pts, vals)
    for d, w in rng.uniform(0.45, 0.55, (20, 2)):
        near = np.sum((pts - [d, w]) ** 2, axis=1) < h.index.radius2
        x = np.c_[pts[near], np.ones(near.sum())]
        sw = np.sqrt(np.exp(-np.sum((pts[near] - [d, w]) ** 2, axis=1) / 0.2**2))
        beta = np.linalg.lstsq(x * sw[:, None], vals[near] * sw, rcond=None)[0]
        v, reason = predict(h, d, w)
        assert reason == kernels.OK
        assert v == pytest.approx(beta @ [d, w, 1.0], rel=1e-10)


def test_a_linear_value_is_reproduced_and_the_hull_refuses_outside():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0.3, 0.5, (80, 2))
    h = fill(v_learner(bandwidth=0.5), pts, 2.0 + 3.0 * pts[:, 0] - pts[:, 1])
    v, reason = predict(h, 0.4, 0.4)
    assert reason == kernels.OK and v == pytest.approx(2.0 + 1.2 - 0.4, rel=1e-12)
    assert predict(h, 0.4, 0.75)[1] == kernels.OUTSIDE_HULL  # beyond every point in w
    narrow = fill(v_learner(bandwidth=0.05), pts, np.ones(len(pts)))
    assert predict(narrow, 0.95, 0.95)[1] == kernels.TOO_FEW  # farther than D from them all


def test_the_lookahead_by_hand_geometry():
    env = CorridorEnv()
    g = env.geometry
    rng = np.random.default_rng(2)
    pts = np.c_[rng.uniform(0.0, 1.0, 3000), rng.uniform(0.0, 1.0, 3000)]
    h = fill(v_learner(bandwidth=0.1), pts, 5.0 - 2.0 * pts[:, 0] + pts[:, 1])  # exact: linear
    pose = (150.0, 400.0, 0.0)
    q, reasons = h.action_values(pose, env.task)
    for a in range(12):
        heading = (a + 1) * 2 * math.pi / 12
        x, y = 150.0 + 10 * math.cos(heading), 400.0 + 10 * math.sin(heading)
        d, w = (g.length - y) / g.length, x / g.width
        assert reasons[a] == kernels.OK
        assert q[a] == pytest.approx(GAMMA * (5.0 - 2.0 * d + w), rel=1e-9)
    # One step short of the reward area facing up: straight on (action 11) enters it: G.
    q, _ = h.action_values((150.0, 745.0, UP), env.task)
    assert q[11] == 10.0


@pytest.mark.parametrize("bandwidth", [0.06, [0.03, 0.12]])
def test_the_lookahead_is_each_afterstates_own_prediction_bit_for_bit(bandwidth):
    """A choice's dozen predictions read one superset in place (kernels._predict_within); each
    must be exactly γ·V̂ that predict_low makes at that afterstate from its own neighbour search
    (state_candidates, _direct_sums), reasons included, on a set with gaps and edges so that
    some predictions fall back (too few, outside the hull)."""
    env = CorridorEnv()
    g = env.geometry
    rng = np.random.default_rng(4)
    pts = np.r_[rng.uniform(0.2, 0.5, (1500, 2)), rng.uniform(0.6, 0.62, (6, 2))]
    h = fill(v_learner(bandwidth=bandwidth), pts, rng.normal(3.0, 1.0, len(pts)))
    seen = set()
    poses = np.c_[rng.uniform(20, 280, 200), rng.uniform(100, 700, 200),
                  rng.uniform(0, 2 * math.pi, 200)]  # fmt: skip
    for x, y, heading in poses:
        q, reasons = h.action_values((x, y, heading), env.task)
        for a in range(12):
            nx, ny, _, _ = kernels.move(x, y, heading, a, g)
            d, w, _ = kernels.observe3(nx, ny, 0.0, g)
            v, reason = predict(h, d, w)
            assert (q[a], reasons[a]) == (GAMMA * v, reason)
            seen.add(reason)
    assert {kernels.OK, kernels.TOO_FEW, kernels.OUTSIDE_HULL} <= seen


def test_one_learning_step_by_hand():
    env = CorridorEnv()
    h = v_learner()
    # An empty set: every lookahead falls back to q_default = 0 except the move into the reward
    # area (G = 10), so the target is 10; q_t falls back too, and q_new = 0 + α(10 − 0).
    h.learn(None, 11, 0.0, None, False, pose=(150.0, 745.0, UP))
    assert h.n == 1 and h.values[0] == pytest.approx(0.2 * 10.0)
    x, y = 150.0, 745.0
    assert np.allclose(h.points[0], [(800 - y) / 800, x / 300, 0, 0])
    # With neighbours: each is pulled towards q_new by α·w_i, as in Algorithm 2's step 5.
    rng = np.random.default_rng(3)
    pts = np.c_[rng.uniform(0.30, 0.34, 40), rng.uniform(0.48, 0.52, 40)]
    h = fill(v_learner(bandwidth=0.1), pts, 4.0 + pts[:, 0])
    pose = (150.0, 800 * (1 - 0.32), UP)
    before = h.values.copy()
    q = h.action_values(pose, env.task)[0]
    v_t, _ = predict(h, 0.32, 0.5)
    h.learn(None, 11, 0.0, None, False, pose=pose)
    q_new = v_t + 0.2 * (q.max() - v_t)
    assert h.values[-1] == pytest.approx(q_new, rel=1e-12)
    part = np.sum((pts - [0.32, 0.5]) ** 2, axis=1)
    w = np.exp(-part / 0.1**2) * (part < h.index.radius2)
    assert np.allclose(h.values[:-1], before + 0.2 * w * (q_new - before), rtol=1e-12)


def test_the_compiled_episodes_equal_the_python_loop():
    twins = []
    for python in (False, True):
        env = CorridorEnv(max_steps=300)
        env.reset(seed=4)
        h = v_learner(alpha=0.9)
        rng = np.random.default_rng(5)
        for k in range(6):  # supplied rounds, then the learner drives
            teacher = Supplied() if k < 3 else None
            if python:
                Agent.train_episode(h, env, teacher, 0.1, rng)
            else:
                h.train_episode(env, teacher, 0.1, rng)
            run = Agent.eval_episode if python else type(h).eval_episode
        poses = run(h, env, 0.05, rng, True).poses
        twins.append((h.points.copy(), h.values.copy(), h.reason_counts.copy(), poses))
    (p1, v1, r1, e1), (p2, v2, r2, e2) = twins
    assert np.array_equal(p1, p2) and np.array_equal(v1, v2) and np.array_equal(r1, r2)
    assert e1 == e2


def test_a_bandwidth_per_input_of_the_wrong_length_is_a_one_line_error(tmp_path):
    args = ["+experiment=smoke", "agent.values=afterstate", "agent.bandwidth=[0.04,0.05,0.06]"]
    proc = run_cli("train", *args, f"hydra.run.dir={tmp_path}/r", check=False)
    assert proc.returncode == 2 and "agent.bandwidth" in proc.stderr and "d, w" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# sha256 of eval.csv of the default experiment (the report's learner) before the options
# existed (main at a04fe55): every option off by default leaves it bit for bit.
DEFAULT_EVAL_SHA256 = {
    0: "02c63bf1a9cce4f4f3d9e04ecdb47ab03a0f991a8090205b3ff15c5e394cd296",
    1: "c70ddad0b173c3cf7d62c6f7bf11a268db13b288d4799564f1091a3509e3cb96",
}


@pytest.mark.parametrize("seed", sorted(DEFAULT_EVAL_SHA256))
def test_the_report_learner_is_unchanged_bit_for_bit(tmp_path, seed):
    run_cli("train", f"seed={seed}", "progress=false", f"hydra.run.dir={tmp_path}")
    lines = (tmp_path / "eval.csv").read_text().splitlines()
    assert lines[0].endswith(",env_steps")  # the column added since; the rest byte for byte
    before = "".join(line.rsplit(",", 1)[0] + "\n" for line in lines)
    assert hashlib.sha256(before.encode()).hexdigest() == DEFAULT_EVAL_SHA256[seed]


# -- the direction of motion as HEDGER's action input (agent.action_input=direction, §6.5) ------
def dir_learner(**kw) -> Hedger:
    return Hedger(HedgerConfig(action_input="direction", **kw), 12)


def test_the_direction_after_the_turn_by_hand():
    # Facing the target (θ = 0.5): straight on (action 11, 360°) keeps θ′ = 0.5; a quarter turn
    # left (action 2, 90°) puts the target on the right, a quarter turn away: θ′ = 0.25.
    state = (0.5, 0.5, 0.5)
    assert kernels.direction(state, 11, 12) == pytest.approx(0.5)
    assert kernels.direction(state, 2, 12) == pytest.approx(0.25)
    assert kernels.direction((0.5, 0.5, 0.1), 5, 12) == pytest.approx(0.6)  # (0.1 − 0.5) mod 1
    env = CorridorEnv()
    env.reset(seed=0)
    for a in range(12):  # against the observation after the turn, by the simulator
        x, y, h = env.pose
        g = env.geometry
        turned = kernels.observe3(x, y, kernels.turn(h, a, 12), g)[2]
        theta = kernels.observe3(x, y, h, g)[2]
        assert kernels.direction((0, 0, theta), a, 12) == pytest.approx(turned % 1.0, abs=1e-12)


def test_direction_predictions_are_least_squares_on_d_w_theta():
    rng = np.random.default_rng(6)
    h = dir_learner(bandwidth=0.3, ivh=False, q_bounds=False)
    pts = rng.uniform(0.35, 0.65, (300, 3))
    vals = rng.uniform(1, 5, 300)
    for p, v in zip(pts, vals, strict=True):
        h.add([*p, 0.0], float(v))
    state = (0.5, 0.48, 0.9)
    q, reasons = h.q_values_with_reasons(state)
    for a in range(12):
        z = np.array([0.5, 0.48, kernels.direction(state, a, 12)])
        d2 = np.sum((pts - z) ** 2, axis=1)
        near = d2 < h.index.radius2
        if near.sum() < 5:
            assert reasons[a] == kernels.TOO_FEW
            continue
        sw = np.sqrt(np.exp(-d2[near] / 0.3**2))
        x = np.c_[pts[near], np.ones(near.sum())]
        beta = np.linalg.lstsq(x * sw[:, None], vals[near] * sw, rcond=None)[0]
        assert reasons[a] == kernels.OK
        assert q[a] == pytest.approx(beta @ [*z, 1.0], rel=1e-9)


def test_one_direction_learning_step_by_hand():
    h = dir_learner()
    # An empty set: q' and q_t fall back to 0, the reward is the goal's: q_new = α·10, stored at
    # (d, w, θ′ of the action).
    h.update((0.1, 0.5, 0.5), 11, 10.0, (0.05, 0.5, 0.5), True)
    assert h.values[0] == pytest.approx(2.0)
    assert np.allclose(h.points[0], [0.1, 0.5, 0.5, 0.0])
    assert h.r_max == 10.0


def test_direction_compiled_episodes_equal_the_python_loop():
    twins = []
    for python in (False, True):
        env = CorridorEnv(max_steps=300)
        env.reset(seed=7)
        h = dir_learner(alpha=0.9, bandwidth=0.04)
        rng = np.random.default_rng(8)
        for k in range(6):
            teacher = Supplied() if k < 3 else None
            if python:
                Agent.train_episode(h, env, teacher, 0.1, rng)
            else:
                h.train_episode(env, teacher, 0.1, rng)
        run = Agent.eval_episode if python else type(h).eval_episode
        poses = run(h, env, 0.05, rng, True).poses
        twins.append((h.points.copy(), h.values.copy(), h.reason_counts.copy(), poses))
    (p1, v1, r1, e1), (p2, v2, r2, e2) = twins
    assert np.array_equal(p1, p2) and np.array_equal(v1, v2) and np.array_equal(r1, r2)
    assert e1 == e2


# -- afterstates with real actions (agent.values=afterstate env.actions=continuous, §6.6) -------
def test_real_actions_maximise_the_lookahead_by_the_lattice_then_brent():
    from scipy.optimize import minimize_scalar

    env = CorridorEnv(actions="continuous")
    g = env.geometry
    rng = np.random.default_rng(9)
    pts = np.c_[rng.uniform(0.0, 1.0, 3000), rng.uniform(0.0, 1.0, 3000)]
    h = Hedger(HedgerConfig(values="afterstate", bandwidth=0.1), 12, "continuous", env.task)
    fill(h, pts, 5.0 - 2.0 * pts[:, 0] + pts[:, 1])  # LWR reproduces a linear V exactly
    pose = (150.0, 400.0, 0.3)

    def lookahead(u):  # r + γ·V(p'(s, u)) by hand geometry
        heading = (0.3 + math.pi * u) % (2 * math.pi)
        x, y = 150.0 + 10 * math.cos(heading), 400.0 + 10 * math.sin(heading)
        return GAMMA * (5.0 - 2.0 * (g.length - y) / g.length + x / g.width)

    lattice = np.sort([kernels.lattice_u(i, 12) for i in range(12)])
    best = lattice[np.argmax([lookahead(u) for u in lattice])]
    ref = minimize_scalar(lambda u: -lookahead(u), method="bounded",
                          bounds=(max(best - 2 / 12, -1.0), min(best + 2 / 12, 1.0)),
                          options={"xatol": kernels.LOOKAHEAD_XATOL})  # fmt: skip
    u, q, ok = h.best_move(pose)
    assert ok and u == pytest.approx(ref.x, abs=1e-6) and q == pytest.approx(-ref.fun, rel=1e-9)
    assert q >= max(lookahead(v) for v in lattice) - 1e-12  # Brent kept: at least the lattice best
    # the heading it picks is the gradient's, atan2(1/400, 1/300) from +x, within the tolerance
    gradient = math.atan2(1 / 400, 1 / 300)
    assert (0.3 + math.pi * u) == pytest.approx(gradient, abs=math.pi * kernels.LOOKAHEAD_XATOL)
    # One step short of the reward area facing up, every forward-enough move is worth G.
    assert h.best_move((150.0, 745.0, UP))[1] == 10.0


def test_one_real_afterstate_learning_step_by_hand():
    env = CorridorEnv(actions="continuous")
    h = Hedger(HedgerConfig(values="afterstate"), 12, "continuous", env.task)
    # An empty set: every lookahead falls back to 0 except moves into the reward area (G), so
    # the target is G = 10; q_t falls back too: q_new = 0 + α(10 − 0), stored at (d, w, 0, 0).
    h.learn(None, 0.0, 0.0, None, False, pose=(150.0, 745.0, UP))
    assert h.n == 1 and h.values[0] == pytest.approx(0.2 * 10.0)
    assert np.allclose(h.points[0], [(800 - 745.0) / 800, 150.0 / 300, 0, 0])


# -- a set of +0.0 values (a sparse reward not yet reached): the fit without the weights --------
def weighted_fit(h, z, n_in):
    """predict_low's steps with every weight computed (the path every other set takes)."""
    store, index, params = h.model
    cands = kernels.state_candidates(store, index, z, params.radius2, params.scales)
    if cands.ids.shape[0] < params.min_points:
        return params.q_default, kernels.TOO_FEW
    mats, rows = kernels._scratch_low(n_in + 1)
    xtx, xtwx, low, inv = mats[0], mats[1], mats[2], mats[3]
    rhs, row = rows[0, : n_in + 1], rows[1, : n_in + 1]
    kernels._direct_sums(cands, n_in, params.h2, xtx, xtwx, rhs, row, True)
    if not kernels._factor(xtx, low, inv, params):
        return params.q_default, kernels.SINGULAR
    if params.use_ivh and not kernels._inside_hull_low(cands, z, n_in, inv, row):
        return params.q_default, kernels.OUTSIDE_HULL
    return kernels._fit(
        xtwx, rhs, z, n_in, low, mats[4, 0], params, kernels.q_bounds(store, params)
    )


def test_values_all_zero_predict_as_the_weighted_fit_does_bit_for_bit():
    """Where every neighbour holds +0.0, predict_low and the lookahead skip the weights unless
    X'X is nearly singular (kernels.zero_fit_holds); each (v, reason) must equal the weighted
    fit's, +0.0 and not −0.0. The last 30 points lie on one line to 1e-4: their X'X passes
    step 2 (rcond 1e-10) but not the shortcut's margin, so those fits take the weighted path."""
    env = CorridorEnv()
    rng = np.random.default_rng(9)
    line = np.c_[rng.uniform(0.7, 0.8, 30), 0.7 + 1e-4 * rng.standard_normal(30)]
    pts = np.r_[rng.uniform(0.2, 0.5, (400, 2)), rng.uniform(0.6, 0.62, (6, 2)), line]
    h = fill(v_learner(bandwidth=0.06), pts, np.zeros(len(pts)))
    seen, guarded = set(), 0
    for d, w in np.r_[rng.uniform(0.15, 0.65, (300, 2)), line[:10] + [0.001, 0.0]]:
        v, reason = predict(h, d, w)
        assert (v, reason) == weighted_fit(h, (d, w, 0.0), 2)
        assert math.copysign(1.0, v) == 1.0
        seen.add(reason)
        if reason == kernels.OK:
            store, index, params = h.model
            mats, _ = kernels._scratch_low(3)
            cands = kernels.state_candidates(
                store, index, (d, w, 0.0), params.radius2, params.scales
            )
            kernels._direct_sums(
                cands, 2, params.h2, mats[0], mats[1], mats[4, 0], mats[4, 1], False
            )
            kernels._factor(mats[0], mats[2], mats[3], params)
            guarded += not kernels.zero_fit_holds(mats[0], mats[2], mats[3], params, len(cands.ids))
    assert {kernels.OK, kernels.TOO_FEW, kernels.OUTSIDE_HULL} <= seen
    assert 0 < guarded < 300  # some fits, near singular, took the weighted path
    for x, y, heading in np.c_[rng.uniform(20, 280, 50), rng.uniform(100, 700, 50), np.zeros(50)]:
        q, reasons = h.action_values((x, y, heading), env.task)
        for a in range(12):
            nx, ny, _, bumped = kernels.move(x, y, heading, a, env.geometry)
            if not bumped and ny >= env.geometry.length - env.geometry.reward_depth:
                continue
            d, w, _ = kernels.observe3(nx, ny, 0.0, env.geometry)
            assert (q[a], reasons[a]) == (
                GAMMA * weighted_fit(h, (d, w, 0.0), 2)[0],
                weighted_fit(h, (d, w, 0.0), 2)[1],
            )


def test_a_pull_towards_zero_leaves_zero_values_as_they_are():
    """q_new = 0 on neighbours that all hold +0.0: each pull v + αw(q_new − v) is +0.0 again,
    so the update skips the weights; any other value or target pulls as before."""
    rng = np.random.default_rng(10)
    pts = np.c_[rng.uniform(0.30, 0.34, 40), rng.uniform(0.48, 0.52, 40)]
    pose = (150.0, 800 * (1 - 0.32), UP)
    h = fill(v_learner(bandwidth=0.1), pts, np.zeros(40))
    h.learn(None, 11, 0.0, None, False, pose=pose)
    assert h.values.tobytes() == np.zeros(41).tobytes()
    h = fill(v_learner(bandwidth=0.1), pts, np.r_[np.zeros(39), 1.0])  # one value not zero
    h.learn(None, 11, 0.0, None, False, pose=pose)
    assert np.count_nonzero(h.values[:39]) == 39


def test_direction_values_all_zero_predict_as_the_weighted_fit_does_bit_for_bit():
    rng = np.random.default_rng(11)
    h = dir_learner(bandwidth=0.1)
    for p in rng.uniform(0.3, 0.6, (500, 3)):
        h.add([*p, 0.0], 0.0)
    seen = set()
    for z in rng.uniform(0.25, 0.65, (200, 3)):
        z = tuple(z)
        v, reason, _ = kernels.predict_low(h.model, z, 3, kernels._scratch_low(4))
        assert (v, reason) == weighted_fit(h, z, 3) and math.copysign(1.0, v) == 1.0
        seen.add(reason)
    assert {kernels.OK, kernels.OUTSIDE_HULL} <= seen
