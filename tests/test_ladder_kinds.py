"""The value ladder for every HEDGER kind (report/ideal.py, report/ladder_kinds.py, docs/design.md
§7) against independent truth: V*_ideal at hand-worked poses, the maximiser over u on Q*_ideal
against brute force over a fine grid of u and against hand geometry, each kind's stored points
against the simulator's own episodes, the heading lattice of afterstate points against the
headings the episodes really had, fitted V iteration on a set whose answer is known, and
`corridor-rl ladder` end to end on tiny runs of each kind, with and without obstacles."""

from __future__ import annotations

import math
import shutil
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

from corridor_rl import kernels
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.report import ladder as ld
from corridor_rl.report import ladder_kinds as kinds
from corridor_rl.report.ideal import IdealValue, turn_gap
from corridor_rl.sim.actions import avoid_bump, avoid_bump_u, supplied_action, supplied_u
from corridor_rl.sim.env import CorridorEnv, observe

G, GAMMA = 10.0, 0.99
UP = math.pi / 2
PILLAR = [[150.0, 400.0, 50.0]]
SLALOM = [[60.0, 300.0, 100.0], [240.0, 550.0, 100.0]]


def ideal(**env) -> IdealValue:
    return IdealValue(CorridorEnv(**env), GAMMA)


# -- V*_ideal --------------------------------------------------------------------------------------
def test_v_star_ideal_by_hand():
    v = ideal()
    assert v.of_position(150.0, 50.0) == pytest.approx(G * GAMMA**69, rel=1e-12)  # 700 px
    assert v.of_position(150.0, 745.0) == G  # 5 px short: one step, m = max(1, 0.5)
    assert v.of_position(20.0, 300.5) == pytest.approx(G * GAMMA**43.95, rel=1e-12)  # 449.5 px
    # Below the pillar (grown to 60 px, centre (150, 400)) from (150, 300): the tangent (80 px,
    # 100 px from the centre), the arc to the leftmost point (60·asin 0.6) and the climb from
    # y = 400 to 750.
    length = 80.0 + 60.0 * math.asin(0.6) + 350.0
    pillar = ideal(obstacles=PILLAR)
    assert pillar.of_position(150.0, 300.0) == pytest.approx(
        G * GAMMA ** (length / 10.0 - 1.0), rel=1e-12
    )


def test_q_star_ideal_is_gamma_v_star_after_the_move():
    for q in (ideal(), ideal(obstacles=PILLAR)):
        assert q.after((150.0, 40.0, 0.0), 2) == pytest.approx(GAMMA * q.of_position(150.0, 50.0))
        assert q.after((150.0, 745.0, UP), 11) == G  # into the reward area: r alone
    assert ideal().after((150.0, 40.0, 0.0), 2) == pytest.approx(G * GAMMA**70, rel=1e-12)


# -- the maximiser over u on Q*_ideal --------------------------------------------------------------
def free_poses(q: IdealValue, count: int, seed: int) -> list[tuple[float, float, float]]:
    """Poses whose every move, any u, is unblocked and does not reach the goal."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        pose = (rng.uniform(25, 275), rng.uniform(25, 700), rng.uniform(0, 2 * math.pi))
        if not any(kernels.move_u(*pose, u, q.geometry)[3] for u in np.linspace(-1, 1, 73)):
            out.append(pose)
    return out


@pytest.mark.parametrize("obstacles", [[], PILLAR, SLALOM], ids=["empty", "pillar", "slalom"])
def test_the_maximiser_matches_brute_force_over_a_fine_grid(obstacles):
    """Brent's bracket [u* − 2/n, u* + 2/n] ∩ [−1, 1] does not wrap at u = ±1 (as in §6.1): a best
    turn within π/n of 180° is cut to exactly 180°, which costs under 5e-4 of Q*_ideal."""
    q = ideal(obstacles=obstacles, actions="continuous")
    coarse = np.linspace(-1.0, 1.0, 2001)  # every 0.18° of turn, then every 0.0004° near the top
    for pose in free_poses(q, 8, seed=len(obstacles)):
        u, best = q.best_u(pose)
        top = coarse[np.argmax([q.of_u(pose, v) for v in coarse])]
        grid = np.clip(np.linspace(top - 2e-3, top + 2e-3, 1001), -1.0, 1.0)
        values = np.array([q.of_u(pose, v) for v in grid])
        top = grid[values.argmax()]
        assert best == pytest.approx(q.of_u(pose, u), rel=1e-15)
        if turn_gap(math.pi * top, math.pi) > math.pi / 12:
            assert best >= values.max() * (1 - 1e-9), pose
            assert turn_gap(math.pi * u, math.pi * top) < 1e-3, pose
        else:  # the seam
            assert best >= q.of_u(pose, -1.0) and best >= values.max() * (1 - 5e-4), pose


def test_the_maximiser_heads_straight_up_the_empty_corridor():
    q = ideal(actions="continuous")
    for x, y, heading in free_poses(q, 20, seed=5):
        u, best = q.best_u((x, y, heading))
        up = ((UP - heading + math.pi) % (2 * math.pi) - math.pi) / math.pi  # the turn to π/2
        assert turn_gap(math.pi * u, math.pi * up) < 1e-4
        assert best == pytest.approx(G * GAMMA ** ((750.0 - y - 10.0) / 10.0), rel=1e-9)


# -- each kind's stored points against the simulator -----------------------------------------------
def episodes(env, count, seed, steps=80):
    """Forward-controller episodes (bump avoidance included): per step the pose it started from,
    the observation, the action, and what the environment returned."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    out = []
    for _ in range(count):
        obs, info = env.reset()
        rows = []
        for _ in range(steps):
            pose = info["pose"]
            if env.continuous:
                action = avoid_bump_u(supplied_u(pose[2], rng), pose, env.geometry, rng)
                step = np.array([action])
            else:
                action = avoid_bump(supplied_action(pose[2], env.geometry, rng), pose,
                                    env.geometry, rng)  # fmt: skip
                step = action
            next_obs, reward, terminated, _, info = env.step(step)
            rows.append((pose, obs, action, next_obs, reward, terminated, info["bumped"]))
            obs = next_obs
            if terminated:
                break
        out.append(rows)
    return out


@pytest.mark.parametrize("obstacles", [[], SLALOM], ids=["empty", "slalom"])
def test_directions_and_real_actions_replay_their_transitions(obstacles):
    for kind, actions in ((kinds.DIRECTIONS, "discrete"), (kinds.REAL_ACTIONS, "continuous")):
        env = CorridorEnv(obstacles=obstacles, actions=actions, start_y=680.0)
        q = IdealValue(env, GAMMA)
        rows = [row for ep in episodes(env, 6, seed=7) for row in ep]
        if kind is kinds.DIRECTIONS:
            points = [(o[0], o[1], kernels.direction(tuple(o), a, 12), 0.0)
                      for _, o, a, *_ in rows]  # fmt: skip
        else:
            points = [(o[0], o[1], o[2], kernels.action_input(a)) for _, o, a, *_ in rows]
        states, rewards, terminal = kind.transitions(
            SimpleNamespace(points=np.array(points)), q, None
        )
        assert np.allclose(states, [r[3] for r in rows], atol=1e-9)
        assert list(rewards) == [r[4] for r in rows] and list(terminal) == [r[5] for r in rows]
        assert any(terminal)
        expected = [q.after(pose, a) for pose, _, a, *_ in rows]
        assert np.allclose(kind.exact(q, np.array(points)), expected, rtol=1e-9)


def test_afterstate_points_take_v_star_ideal_of_their_position():
    q = ideal(obstacles=PILLAR)
    rng = np.random.default_rng(8)
    xy = [(rng.uniform(20, 280), rng.uniform(20, 320)) for _ in range(50)]
    points = np.array([[*observe(x, y, 0.0, q.geometry)[:2], 0.0, 0.0] for x, y in xy])
    assert np.allclose(kinds.AFTERSTATES.exact(q, points), [q.of_position(*p) for p in xy])


# -- the heading lattice of afterstate points ------------------------------------------------------
def afterstate_set(obstacles=()):
    """Afterstate points (d, w, 0, 0) of real episodes, the true start poses, and round ends."""
    env = CorridorEnv(obstacles=list(obstacles))
    runs = episodes(env, 5, seed=9, steps=120)
    poses = [row[0] for ep in runs for row in ep]
    points = np.array([[*observe(x, y, 0.0, env.geometry)[:2], 0.0, 0.0] for x, y, _ in poses])
    return env, points, np.array(poses), np.cumsum([len(ep) for ep in runs])


@pytest.mark.parametrize("obstacles", [[], SLALOM], ids=["empty", "slalom"])
def test_the_heading_lattice_is_read_off_the_stored_path(obstacles):
    env, points, truth, ends = afterstate_set(obstacles)
    got = kinds.lattice_poses(points, ends, env.geometry)
    spacing = 2 * math.pi / 12
    assert np.allclose(got[:, :2], truth[:, :2], atol=1e-9)
    off = (truth[:, 2] - got[:, 2]) % spacing
    assert np.all(np.minimum(off, spacing - off) < 1e-9)
    assert np.all((got[:, 2] >= 0) & (got[:, 2] < spacing))
    # The lookahead from the recovered pose sees the same n moves as from the true one.
    h = Hedger(HedgerConfig(values="afterstate", bandwidth=0.3), 12, "discrete", env.task)
    for p, v in zip(points, np.random.default_rng(1).uniform(0, 5, len(points)), strict=True):
        h.add(p, float(v))
    h.r_max = G
    task = env.task
    by_hand = [h.action_values(tuple(p), task)[0].max() for p in truth]
    assert np.allclose(kinds.AFTERSTATES.backups(h, got, GAMMA, task), by_hand, rtol=1e-9)


def test_the_heading_lattice_refuses_what_is_not_a_path(tmp_path):
    env, points, _, ends = afterstate_set()
    bent = points.copy()
    bent[7, 1] += 1.0 / env.geometry.width  # one point 1 px off its path
    with pytest.raises(kinds.LadderError, match="round 1: consecutive points are not single"):
        kinds.lattice_poses(bent, ends, env.geometry)
    pd.DataFrame({"training_points": ends[:-1]}).to_csv(tmp_path / "train.csv", index=False)
    with pytest.raises(kinds.LadderError, match=f"holds {len(points)} points"):
        kinds.episode_ends(tmp_path, len(points))


# -- Rung 2 of each kind ---------------------------------------------------------------------------
def test_fitted_v_iteration_lands_on_the_goal_reward(tmp_path):
    """Pairs of points one step apart across the corridor (heading 0, so π/2 is on the lattice)
    just short of the reward area: every lookahead reaches it, so every V must become G in one
    sweep, and the second sweep changes nothing."""
    env = CorridorEnv()
    h = Hedger(HedgerConfig(values="afterstate"), 12, "discrete", env.task)
    rng = np.random.default_rng(2)
    for x, y in zip(rng.uniform(60, 230, 20), rng.uniform(741, 749, 20), strict=True):
        for px in (x, x + 10.0):
            h.add([*observe(px, y, 0.0, env.geometry)[:2], 0.0, 0.0], 0.0)
    pd.DataFrame({"training_points": np.arange(2, 41, 2)}).to_csv(tmp_path / "train.csv")
    data = kinds.AFTERSTATES.transitions(h, ideal(), tmp_path)
    sweeps, converged = ld.fitted_iteration(h, kinds.AFTERSTATES, data, env.task, GAMMA)
    assert (sweeps, converged) == (2, True)
    assert np.all(h.values == G)


def test_the_compiled_backups_are_each_kinds_greedy_value():
    rng = np.random.default_rng(3)
    states = rng.uniform(0.3, 0.7, (40, 3))
    rewards = rng.choice([0.0, G], 40)
    terminal = rewards > 0
    real = HedgerConfig(bandwidth=0.3, alpha=1.0)
    directions = HedgerConfig(bandwidth=0.3, action_input="direction")
    for cfg, actions in ((real, "continuous"), (directions, "discrete")):
        h = Hedger(cfg, 12, actions)
        for _ in range(400):
            x = rng.uniform(0.2, 0.8, 4)
            if h.value_model.key == "direction":
                x[3] = 0.0
            h.add(x, float(rng.uniform(0, 5)))
        h.r_max = G
        if h.value_model.key == "real":
            got = kernels.backups_u(h.model, states, rewards, terminal, GAMMA)
            best = [h.best_action(s).q for s in states]
        else:
            got = kernels.backups_directions(h.model, states, rewards, terminal, GAMMA, 12)
            best = [h.q_values(s).max() for s in states]
        by_hand = [
            r if t else r + GAMMA * b for r, t, b in zip(rewards, terminal, best, strict=True)
        ]
        assert np.array_equal(got, by_hand)


def test_the_real_afterstate_backup_is_the_maximiser_at_each_position():
    """Rung 2 with real actions over afterstates: each pose's target is best_move's value,
    compared with the Python interface one pose at a time (heading 0, as the kind takes it)."""
    env = CorridorEnv(actions="continuous")
    h = Hedger(HedgerConfig(values="afterstate", bandwidth=0.2), 12, "continuous", env.task)
    rng = np.random.default_rng(5)
    for d, w in rng.uniform(0.1, 0.9, (300, 2)):
        h.add([d, w, 0.0, 0.0], float(rng.uniform(0, 5)))
    h.r_max = G
    data = kinds.REAL_AFTERSTATES.transitions(h, ideal(actions="continuous"), None)
    g = env.geometry
    assert np.allclose(data[:, 0], g.width * h.points[:, 1]) and np.all(data[:, 2] == 0.0)
    by_hand = [h.best_move(tuple(p), env.task)[1] for p in data[:25]]
    assert np.array_equal(kinds.REAL_AFTERSTATES.backups(h, data[:25], GAMMA, env.task), by_hand)


# -- agreement with Rung 0 for real actions --------------------------------------------------------
@pytest.mark.parametrize("offset, agrees", [(0.05, 1.0), (0.1, 0.0)])
def test_real_actions_agree_within_half_a_lattice_step(offset, agrees):
    """A policy turning a fixed 9° (u + 0.05) or 18° (u + 0.1) off Rung 0's best u: agreement
    is being within π/n = 15° of it, and the turn error is the offset itself."""
    cfg = SimpleNamespace(
        seed=4, env=CorridorEnv(actions="continuous", max_steps=40).config,
        eval=SimpleNamespace(noise=0.0),
    )  # fmt: skip
    q = IdealValue(CorridorEnv.from_config(cfg.env), GAMMA)
    off = kinds.Greedy(lambda obs, pose, rng: (q.best_u(pose)[0] + offset + 1.0) % 2.0 - 1.0)
    _, _, agreement, turn_error = ld.evaluate(off, cfg, 2, q)
    assert agreement == agrees
    assert turn_error == pytest.approx(180.0 * offset, rel=1e-6)


# -- `corridor-rl ladder` end to end, every kind, with and without obstacles -----------------------
KINDS = {
    "afterstate": ["agent.values=afterstate"],
    "afterstate_real": ["agent.values=afterstate", "env.actions=continuous"],
    "continuous": ["env.actions=continuous", "agent.alpha=1.0"],
    "direction": ["agent.action_input=direction", "agent.bandwidth=0.03"],
    "discrete": [],
}


@pytest.fixture(scope="module")
def kinds_sweep(tmp_path_factory):
    """Tiny runs of every kind on the empty corridor, the pillar and the slalom."""
    out = tmp_path_factory.mktemp("ladder_kinds")
    for name, overrides in KINDS.items():
        run_cli("train", "-m", "+experiment=smoke", "env=default,pillar,slalom",
                "env.max_steps=100", "schedule.phase1_rounds=3", "schedule.phase2_rounds=3",
                *overrides, f"hydra.sweep.dir={out / name}")  # fmt: skip
    return out


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_climbs_every_rung(kinds_sweep, kind):
    proc = run_cli("ladder", str(kinds_sweep / kind), "--episodes", "2", "--jobs", "1")
    fitted = "fitted V iteration" if kind.startswith("afterstate") else "fitted Q iteration"
    for run in range(3):  # default, pillar, slalom
        frame = pd.read_csv(kinds_sweep / kind / str(run) / ld.LADDER_FILE)
        assert list(frame.columns) == list(ld.LADDER_COLUMNS)
        assert list(frame["rung"]) == [0, 1, 2, 3]
        assert list(frame["name"]) == ["planner", "exact values", fitted, "learned"]
        assert frame.loc[0, "agreement"] == 1.0 and frame.loc[0, "turn_error"] == 0.0
        assert frame.loc[1, "value_ratio"] == 1.0
        assert frame["final_steps"].between(1, 100).all()
        assert frame.loc[0, "ratio"] < 1.2  # the planner: the optimum, the lattice and the noise
    assert proc.stdout.count("| 2: ") == 3


def test_an_afterstate_set_without_its_rounds_is_refused_in_one_line(kinds_sweep, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(kinds_sweep / "afterstate" / "0", run)
    train = pd.read_csv(run / "train.csv")
    train["training_points"] -= 1  # no longer the agent file's points
    train.to_csv(run / "train.csv", index=False)
    proc = run_cli("ladder", str(run), "--episodes", "1", "--jobs", "1", "--fresh", check=False)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "train.csv: training_points end at" in lines[0]
