"""Continuous actions (docs/design.md §6.1): the environment, the action module, the maximiser (the
lattice, then Brent's bounded method, checked against scipy's and against a dense lattice) and
the experiment with real actions (grid = brute force, compiled = Python, same seed = same bytes).
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import reference_loops as ref
from gymnasium.utils.env_checker import check_env
from scipy import stats
from scipy.optimize import minimize_scalar

from corridor_rl import kernels
from corridor_rl.common.schema import REASONS
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.run import experiment as ex
from corridor_rl.run.config import EvalConfig, ScheduleConfig, TrainConfig
from corridor_rl.run.files import load_agent
from corridor_rl.sim.actions import avoid_bump_u, random_u, supplied_u
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv, lattice_u, move_u, observe

N = 12
GEOMETRY = CorridorEnv().geometry


# -- the environment ------------------------------------------------------------------------------
def test_lattice_points_by_hand():
    # Action 11 (360°) is u = 0, action 5 (180°) is u = −1, action 0 (30°) is u = 1/6, and
    # action 6 (210° = −150°) is u = −5/6.
    assert lattice_u(11, N) == 0.0
    assert lattice_u(5, N) == -1.0
    assert lattice_u(0, N) == pytest.approx(1 / 6, abs=1e-15)
    assert lattice_u(6, N) == pytest.approx(-5 / 6, abs=1e-15)
    assert sorted(lattice_u(i, N) for i in range(N)) == pytest.approx(
        [-1 + 2 * k / N for k in range(N)], abs=1e-15
    )


@pytest.mark.parametrize("u, degrees", [(0.0, 0), (0.5, 90), (-0.5, -90), (1 / 6, 30), (-1.0, 180)])
def test_u_turns_by_pi_u_then_moves(u, degrees):
    x, y, heading, bumped = move_u(150.0, 400.0, 0.3, u, GEOMETRY)
    new = (0.3 + math.radians(degrees)) % (2 * math.pi)
    assert not bumped
    assert math.cos(heading - new) == pytest.approx(1.0, abs=1e-12)
    assert (x, y) == pytest.approx((150 + 10 * math.cos(new), 400 + 10 * math.sin(new)), abs=1e-9)


@pytest.mark.parametrize("n_actions", [12, 8, 5])
def test_lattice_u_is_discrete_action_i_step_for_step(n_actions):
    # Two environments with the same seed: one takes discrete actions i, the other u_i. Poses
    # agree (to rounding: π·u_i and (i+1)·2π/n differ in the last bit), and so do bumps,
    # rewards and episode ends, over long random walks that hit every wall.
    disc = CorridorEnv(n_actions=n_actions, max_steps=3000)
    cont = CorridorEnv(n_actions=n_actions, max_steps=3000, actions="continuous")
    rng = np.random.default_rng(n_actions)
    for episode in range(6):
        disc.reset(seed=episode)
        cont.reset(seed=episode)
        bumps = 0
        while True:
            i = int(rng.integers(n_actions))
            o1, r1, t1, tr1, info1 = disc.step(i)
            o2, r2, t2, tr2, info2 = cont.step(np.array([lattice_u(i, n_actions)]))
            (x1, y1, h1), (x2, y2, h2) = info1["pose"], info2["pose"]
            assert abs(x1 - x2) < 1e-9 and abs(y1 - y2) < 1e-9
            assert abs(math.remainder(h1 - h2, 2 * math.pi)) < 1e-12
            assert np.allclose(o1, o2, rtol=0, atol=1e-9) or abs(o1[2] - o2[2]) > 0.999
            assert (r1, t1, tr1, info1["bumped"]) == (r2, t2, tr2, info2["bumped"])
            bumps += info1["bumped"]
            if t1 or tr1:
                break
        assert bumps > 0 or t1


def test_float32_lattice_actions_match_the_float64_ones():
    # The Box is float32; u_i in float32 moves within 1e-6 px of the exact u_i.
    for i in range(N):
        a = move_u(150.0, 400.0, 1.0, lattice_u(i, N), GEOMETRY)
        b = move_u(150.0, 400.0, 1.0, float(np.float32(lattice_u(i, N))), GEOMETRY)
        assert np.allclose(a[:3], b[:3], atol=1e-5)


def test_continuous_env_passes_check_env_and_has_the_box_libraries_expect():
    env = gym.make("corridor_rl/Corridor-v0", actions="continuous")
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    assert space.shape == (1,) and space.dtype == np.float32
    assert space.low.tolist() == [-1.0] and space.high.tolist() == [1.0]
    check_env(env.unwrapped)
    check_env(CorridorEnv(actions="continuous", n_actions=5))


def test_continuous_env_clips_u_and_refuses_nan():
    env = CorridorEnv(actions="continuous")
    env.reset(seed=0)
    start = env.pose
    a = env.step(np.array([3.0]))[4]["pose"]
    env.reset(seed=0)
    b = env.step(np.array([1.0]))[4]["pose"]
    assert a == b and a != start
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan]))


def test_actions_must_be_discrete_or_continuous():
    with pytest.raises(ValueError, match="actions.*discrete, continuous"):
        CorridorEnv(actions="real")


# -- the action module ---------------------------------------------------------------------------
@pytest.mark.parametrize("heading", [0.0, 1.0, math.pi / 2, 3.0, 4.5, 2 * math.pi - 1e-9])
def test_supplied_new_heading_is_uniform_on_zero_to_pi(heading):
    rng = np.random.default_rng(7)
    us = np.array([supplied_u(heading, rng) for _ in range(4000)])
    assert us.min() >= -1 and us.max() < 1
    new = (heading + math.pi * us) % (2 * math.pi)
    assert np.all(np.sin(new) > 0)  # every new heading points forward
    assert stats.kstest(new / math.pi, "uniform").pvalue > 1e-3


def test_noise_u_is_uniform_on_minus_one_to_one():
    rng = np.random.default_rng(8)
    us = np.array([random_u(rng) for _ in range(5000)])
    assert us.min() >= -1 and us.max() < 1
    assert stats.kstest((us + 1) / 2, "uniform").pvalue > 1e-3


def random_poses(rng, n, geometry=GEOMETRY):
    """Poses anywhere the robot can be, half of them touching a wall or in a corner."""
    r = geometry.robot_radius
    x = rng.uniform(r, geometry.width - r, n)
    y = rng.uniform(r, geometry.goal_y - 1, n)
    wall = rng.integers(0, 6, n)
    x[wall == 1] = r
    x[wall == 2] = geometry.width - r
    y[wall == 3] = r
    x[wall == 4], y[wall == 4] = r, r
    x[wall == 5], y[wall == 5] = geometry.width - r, r
    return np.column_stack([x, y, rng.uniform(0, 2 * math.pi, n)])


def test_bump_avoidance_never_returns_a_blocked_action():
    rng = np.random.default_rng(9)
    replaced = 0
    for pose in random_poses(rng, 3000):
        u = random_u(rng)
        v = avoid_bump_u(u, pose, GEOMETRY, rng)
        assert not move_u(*pose, v, GEOMETRY)[3]
        if move_u(*pose, u, GEOMETRY)[3]:
            replaced += 1
        else:
            assert v == u  # an unblocked action is kept
    assert replaced > 300


def test_bump_avoidance_draws_uniformly_from_the_free_arc():
    # Touching the left wall, exactly the headings with cos φ' >= 0 are free: the replacement's
    # new heading is uniform on [−π/2, π/2].
    rng = np.random.default_rng(10)
    pose = (10.0, 400.0, math.pi)  # facing the wall: u = 0 is blocked
    new = []
    for _ in range(3000):
        v = avoid_bump_u(0.0, pose, GEOMETRY, rng)
        new.append(((pose[2] + math.pi * v + math.pi) % (2 * math.pi)) - math.pi)
    assert stats.kstest((np.array(new) + math.pi / 2) / math.pi, "uniform").pvalue > 1e-3


def test_bump_avoidance_fallback_in_a_corridor_with_a_narrow_free_arc():
    # A corridor 1 px wider than the robot: only headings within 0.05 rad of straight ahead or
    # back are free (about 3% of u), so the 64 redraws often all miss and the fallback lattice
    # decides; it too returns only unblocked actions.
    g = CorridorEnv().geometry._replace(
        width=21.0, length=800.0, robot_radius=10.0, speed=10.0, reward_depth=50.0
    )
    rng = np.random.default_rng(11)
    for _ in range(500):
        pose = (10.5, float(rng.uniform(10, 700)), float(rng.uniform(0, 2 * math.pi)))
        v = avoid_bump_u(0.0 if rng.random() < 0.5 else 0.5, pose, g, rng)
        assert not move_u(*pose, v, g)[3]


# -- the maximiser --------------------------------------------------------------------------------
def continuous_config(**overrides) -> TrainConfig:
    settings = {"phase1_rounds": 30, "phase2_rounds": 10, **overrides}
    return TrainConfig(
        progress=False,
        env=EnvConfig(actions="continuous"),
        schedule=ScheduleConfig(settings["phase1_rounds"], settings["phase2_rounds"]),
        eval=EvalConfig(every=20, episodes=2),
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Hedger:
    """A continuous learner after 30 supplied and 10 learned rounds."""
    out = tmp_path_factory.mktemp("continuous")
    cfg = continuous_config()
    ex.run_experiment(cfg, out)
    return load_agent(out, cfg)


def random_states(rng, n):
    return [observe(*pose, GEOMETRY) for pose in random_poses(rng, n)]


def predict_u(agent: Hedger, obs, u: float):
    return agent.predict(agent.query_input(obs, u))


def test_maximiser_against_a_dense_lattice_of_1001_actions(trained):
    # The target: the maximiser's value is at least the best `ok` prediction of a dense
    # lattice of 1,001 actions, minus 1e-6. The maximiser (§6.1) searches only between the best
    # lattice point's neighbours, so a higher peak elsewhere (or a kink that Brent steps over)
    # escapes it: measured on this learner, 4 of 124 states miss by more than 1e-6. Checked
    # here: never below the lattice best, and within 1e-6 of the dense best on at least 90%.
    rng = np.random.default_rng(12)
    dense = np.linspace(-1, 1, 1001)
    gaps = []
    for obs in random_states(rng, 150):
        best = trained.best_action(obs)
        if best.reason != kernels.OK:  # no ok lattice point: a random action, no value
            assert not (best.lattice_reasons == kernels.OK).any()
            continue
        # Every dense action in one call (as predict does one, bit for bit: checked below).
        inputs = np.array([kernels.action_input(float(u)) for u in dense])
        preds = kernels.predict_actions(trained.model, tuple(map(float, obs)), inputs)
        ok = preds.q[preds.reasons == kernels.OK]
        lattice_ok = best.lattice_q[best.lattice_reasons == kernels.OK]
        assert best.q >= lattice_ok.max()
        assert predict_u(trained, obs, best.u).q == best.q  # the value of the action it returns
        j = int(rng.integers(len(dense)))
        assert predict_u(trained, obs, dense[j]).q == preds.q[j]
        gaps.append(best.q - max(ok))
    gaps = np.array(gaps)
    assert len(gaps) > 50
    assert np.mean(gaps >= -1e-6) >= 0.9, np.sort(gaps)[:10]


def test_brent_is_scipys_bounded_method_on_the_same_functions(trained):
    # scipy.optimize.minimize_scalar(method="bounded") on −Q(s, u) over the same bracket visits
    # the same points: the same minimiser, value and number of evaluations, to the bit.
    rng = np.random.default_rng(13)
    n_refined = 0
    for obs in random_states(rng, 60):
        best = trained.best_action(obs)
        if best.brent_nfev == 0:
            continue
        ok = best.lattice_reasons == kernels.OK
        k = int(np.flatnonzero(ok & (best.lattice_q == best.lattice_q[ok].max()))[0])
        u0 = trained.lattice_u[k]
        lo, hi = max(u0 - 2 / N, -1.0), min(u0 + 2 / N, 1.0)
        res = minimize_scalar(lambda u, obs=obs: -predict_u(trained, obs, u).q, bounds=(lo, hi),
                              method="bounded")  # fmt: skip
        assert (res.x, -res.fun, res.nfev) == (best.brent_u, best.brent_q, best.brent_nfev)
        n_refined += best.u == best.brent_u
    assert n_refined > 5


def test_maximiser_keeps_only_ok_refinements_at_least_the_lattice_best(trained):
    rng = np.random.default_rng(14)
    for obs in random_states(rng, 100):
        best = trained.best_action(obs)
        ok = best.lattice_reasons == kernels.OK
        if not ok.any():
            assert best.reason != kernels.OK
            continue
        top = best.lattice_q[ok].max()
        if best.brent_reason == kernels.OK and best.brent_q >= top:
            assert (best.u, best.q) == (best.brent_u, best.brent_q)
        else:
            k = int(np.flatnonzero(ok & (best.lattice_q == top))[0])
            assert (best.u, best.q) == (trained.lattice_u[k], top)


def test_lattice_predictions_are_the_single_predictions(trained):
    rng = np.random.default_rng(15)
    for obs in random_states(rng, 30):
        best = trained.best_action(obs)
        for k, u in enumerate(trained.lattice_u):
            p = predict_u(trained, obs, u)
            assert (p.q, p.reason) == (best.lattice_q[k], REASONS[best.lattice_reasons[k]])


def test_no_ok_lattice_point_gives_a_random_action():
    h = Hedger(HedgerConfig(), N, "continuous")  # empty: every prediction falls back
    best = h.best_action([0.5, 0.5, 0.5])
    assert best.reason == kernels.TOO_FEW and best.q == 0.0
    rng = np.random.default_rng(16)
    us = [ref.greedy_u(h, [0.5, 0.5, 0.5], rng)[0] for _ in range(2000)]
    assert stats.kstest((np.array(us) + 1) / 2, "uniform").pvalue > 1e-3


# -- the experiment with real actions --------------------------------------------------------------
def run_files(cfg, out: Path) -> dict:
    out.mkdir(parents=True)
    ex.run_experiment(cfg, out)
    data = np.load(out / "hedger.npz")
    return {"eval": (out / "eval.csv").read_bytes(), "paths": (out / "paths.csv").read_bytes(),
            "points": data["points"], "values": data["values"]}  # fmt: skip


def small_config(index="grid", seed=0) -> TrainConfig:
    return TrainConfig(
        progress=False,
        seed=seed,
        env=EnvConfig(actions="continuous", max_steps=400),
        agent=HedgerConfig(index=index),
        schedule=ScheduleConfig(4, 4),
        eval=EvalConfig(every=4, episodes=2),
    )


def same(a: dict, b: dict) -> bool:
    return (a["eval"] == b["eval"] and a["paths"] == b["paths"]
            and np.array_equal(a["points"], b["points"])
            and np.array_equal(a["values"], b["values"]))  # fmt: skip


def test_grid_and_brute_force_agree_bit_for_bit_with_real_actions(tmp_path):
    grid = run_files(small_config("grid"), tmp_path / "grid")
    brute = run_files(small_config("brute"), tmp_path / "brute")
    assert len(grid["points"]) > 500
    on_lattice = np.isin(grid["points"][:, 3], np.arange(N) / N).mean()
    assert 0 < on_lattice < 1  # both kinds of action input: the binned and the single sums
    assert same(grid, brute)


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    a = run_files(small_config(seed=3), tmp_path / "a")
    b = run_files(small_config(seed=3), tmp_path / "b")
    c = run_files(small_config(seed=4), tmp_path / "c")
    assert same(a, b) and not same(a, c)


@pytest.mark.parametrize("supplied", [True, False])
def test_compiled_loops_equal_the_python_loops(supplied):
    # Twin learners, twin environments, twin generators: the compiled episode and the Python
    # loop over the public pieces (env.step, policies, Hedger.best_action, Hedger.update) make
    # the same moves from the same draws and learn the same set.
    twins = []
    for loop in (ref.compiled_train, ref.train_episode_python_u):
        env = CorridorEnv(actions="continuous", max_steps=300)
        env.reset(seed=5)
        h = Hedger(HedgerConfig(), N, "continuous")
        rng = np.random.default_rng(6)
        for _ in range(3):  # supplied rounds first, so that learned control has a set to use
            ref.compiled_train(env, h, True, 0.1, rng)
        steps = [loop(env, h, supplied, 0.1, rng).steps for _ in range(3)]
        poses = ref.compiled_eval(env, h, 0.05, rng, True).poses
        twins.append((steps, h.points.copy(), h.values.copy(), poses))
    (s1, p1, v1, e1), (s2, p2, v2, e2) = twins
    assert s1 == s2 and np.array_equal(p1, p2) and np.array_equal(v1, v2) and e1 == e2
    h = Hedger(HedgerConfig(), N, "continuous")
    trainer = CorridorEnv(actions="continuous", max_steps=300)
    trainer.reset(seed=9)
    for _ in range(3):
        ref.compiled_train(trainer, h, True, 0.1, np.random.default_rng(1))
    env, env2 = (CorridorEnv(actions="continuous", max_steps=300) for _ in range(2))
    env.reset(seed=7)
    env2.reset(seed=7)
    rng1, rng2 = np.random.default_rng(8), np.random.default_rng(8)
    a = ref.compiled_eval(env, h, 0.2, rng1, True)
    b = ref.eval_episode_python_u(env2, h, 0.2, rng2, True)
    assert a.poses == b.poses


def test_the_learner_records_the_u_actually_taken():
    # Start touching the left wall, so supplied turns to the left are often replaced: every
    # point's a = (u+1)/2 is the turn that takes one recorded pose to the next.
    env = CorridorEnv(actions="continuous", start_x=10.0, max_steps=1)
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    replaced = 0
    for _ in range(300):
        h = Hedger(HedgerConfig(), N, "continuous")
        state = env.np_random.bit_generator.state  # peek at the heading reset will draw
        heading = env.np_random.uniform(0.0, 2 * math.pi)
        env.np_random.bit_generator.state = state
        ref.compiled_train(env, h, True, 0.0, rng)
        u = 2 * h.points[0, 3] - 1
        x, y, new_heading, bumped = move_u(10.0, 40.0, heading, u, env.geometry)
        assert not bumped and (x, y) != (10.0, 40.0)
        # A forward draw into the left half is blocked and replaced by any free u, which may
        # point backwards: those were replaced.
        replaced += math.sin(new_heading) <= 0
    assert replaced > 20


def test_cli_trains_and_plots_continuous_runs(tmp_path):
    # The whole path a user takes: train with env.actions=continuous, then Figures 4, 5 and
    # the Q map (max over u by the learner's maximiser); paths.csv holds real headings.
    from helpers import run_cli

    run = tmp_path / "run"
    run_cli("train", "+experiment=smoke", "env.actions=continuous", f"hydra.run.dir={run}")
    headings = np.loadtxt(run / "paths.csv", delimiter=",", skiprows=1)[:, 5]
    turns = np.diff(headings) / math.pi
    assert not np.allclose(turns * 6, np.round(turns * 6))  # off the 30° lattice
    run_cli("plot", str(run), "--out", str(tmp_path / "plots"))
    for name in ("steps_to_goal.png", "paths.png", "q_map.png", "summary.csv"):
        assert (tmp_path / "plots" / name).stat().st_size > 0


def test_bad_actions_value_is_a_one_line_config_error():
    from helpers import run_cli

    proc = run_cli("train", "env.actions=real", check=False)
    assert proc.returncode == 2
    assert "env.actions='real': must be one of discrete, continuous" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_continuous_presets_set_real_actions():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from corridor_rl.run.app import find_conf_dir

    with initialize_config_dir(config_dir=str(find_conf_dir()), version_base="1.3"):
        plain = OmegaConf.to_object(compose(config_name="config", overrides=["+experiment=report"]))
        for name in ("continuous", "tuned_continuous"):
            cfg = OmegaConf.to_object(
                compose(config_name="config", overrides=[f"+experiment={name}"])
            )
            assert cfg.env.actions == "continuous" and plain.env.actions == "discrete"
            assert cfg.eval == plain.eval and cfg.schedule == plain.schedule
