"""HEDGER (docs/design.md §3) against a second computation of every step.

The independent truths: the hat matrix X (X'X)^-1 X' formed with numpy's inverse, weighted least
squares solved by `numpy.linalg.lstsq` on the sqrt-weighted system, the brute-force neighbour set
{i : ||x_i - x|| < D}, and Algorithm 2 replayed by hand from predictions made before the update.

To control the neighbour set most tests use a bandwidth of 10 (every point of the unit cube is a
neighbour, with weights between exp(-4/100) and 1) and switch the Q bounds off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from corridor_rl.common.schema import REASONS
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger

N_ACTIONS = 12


def make(points=None, values=None, n_actions: int = N_ACTIONS, **overrides) -> Hedger:
    settings = {"bandwidth": 10.0, "q_bounds": False, **overrides}
    h = Hedger(HedgerConfig(**settings), n_actions)
    if points is not None:
        for x, q in zip(points, values, strict=True):
            h.add(x, float(q))
    return h


def design(points: np.ndarray) -> np.ndarray:
    return np.column_stack([points, np.ones(len(points))])


def hat_test(points: np.ndarray, x) -> tuple[float, float]:
    """(x~' M x~, max_i of diag(X M X')) with M = inv(X'X), computed directly: the hat matrix's
    diagonal row by row, x_i' M x_i, without forming its n x n off-diagonal part."""
    X = design(points)
    M = np.linalg.inv(X.T @ X)
    diagonal = np.einsum("ij,jk,ik->i", X, M, X)
    xt = np.append(np.asarray(x, dtype=float), 1.0)
    return float(xt @ M @ xt), float(diagonal.max())


def brute_neighbors(points: np.ndarray, x, radius: float) -> np.ndarray:
    d = np.linalg.norm(points - np.asarray(x, dtype=float), axis=1)
    return np.flatnonzero(d < radius)


def wls_prediction(points, values, x, bandwidth):
    """Weighted least squares of values on [points, 1], by lstsq on the sqrt-weighted rows."""
    x = np.asarray(x, dtype=float)
    w = np.exp(-np.sum((points - x) ** 2, axis=1) / bandwidth**2)
    sw = np.sqrt(w)
    beta, *_ = np.linalg.lstsq(design(points) * sw[:, None], values * sw, rcond=None)
    return float(np.append(x, 1.0) @ beta), w


def cloud(rng, n, lo=0.0, hi=1.0):
    return rng.uniform(lo, hi, size=(n, 4))


# -- HedgerConfig ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [
        ("alpha", 0.0, "(0, 1]"),
        ("alpha", 1.5, "(0, 1]"),
        ("alpha", -0.1, "(0, 1]"),
        ("gamma", -0.01, "[0, 1)"),
        ("gamma", 1.0, "[0, 1)"),
        ("bandwidth", 0.0, "> 0"),
        ("bandwidth", -0.5, "> 0"),
        ("kappa", 0.0, "(0, 1)"),
        ("kappa", 1.0, "(0, 1)"),
        ("kappa", 2.0, "(0, 1)"),
        ("min_points", 4, ">= 5"),
        ("min_points", 0, ">= 5"),
        ("min_points", 5.5, "integer >= 5"),
        ("q_default", math.nan, "finite"),
        ("q_default", math.inf, "finite"),
        ("rcond", 0.0, "> 0"),
        ("rcond", -1e-10, "> 0"),
        ("index", "kdtree", "grid, brute"),
        ("alpha", math.nan, "(0, 1]"),
        ("bandwidth", math.inf, "> 0"),
    ],
)
def test_config_rejects_bad_values(key, value, allowed):
    with pytest.raises(ValueError) as err:
        HedgerConfig(**{key: value})
    message = str(err.value)
    assert message.startswith(f"agent.{key}="), message
    assert allowed in message, message


def test_config_accepts_the_edges_of_each_range():
    HedgerConfig(alpha=1.0, gamma=0.0, kappa=0.999, min_points=5, rcond=1e-300, index="brute")
    HedgerConfig(alpha=1e-9, gamma=0.999999, bandwidth=1e-6, kappa=1e-300, min_points=50)


def test_config_defaults_match_the_spec():
    c = HedgerConfig()
    assert (c.alpha, c.gamma, c.bandwidth, c.kappa, c.min_points) == (0.2, 0.99, 0.06, 0.01, 5)
    assert (c.q_default, c.rcond, c.ivh, c.q_bounds, c.index) == (0.0, 1e-10, True, True, "grid")


def test_radius_is_where_the_weight_falls_to_kappa():
    c = HedgerConfig(bandwidth=0.2, kappa=0.05)
    assert c.radius == pytest.approx(0.2 * math.sqrt(math.log(20.0)), rel=1e-15)
    assert math.exp(-(c.radius**2) / c.bandwidth**2) == pytest.approx(0.05, rel=1e-12)


def test_hedger_rejects_bad_n_actions():
    with pytest.raises(ValueError, match="n_actions"):
        Hedger(HedgerConfig(), 1)


def test_add_rejects_points_outside_the_unit_cube():
    h = make()
    for x in ([0.5, 0.5, 0.5, 1.1], [-0.1, 0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [math.nan] * 4):
        with pytest.raises(ValueError):
            h.add(x, 0.0)
    with pytest.raises(ValueError):
        h.add([0.5] * 4, math.inf)
    assert h.n == 0


# -- The independent variable hull ----------------------------------------------------------------


def test_ivh_centroid_inside_and_pushed_vertex_outside():
    rng = np.random.default_rng(0)
    pts = cloud(rng, 40, 0.3, 0.7)
    h = make(pts, rng.normal(size=40))
    centroid = pts.mean(axis=0)
    t, hmax = hat_test(pts, centroid)
    assert t <= hmax  # the centroid's leverage is 1/n, the smallest possible
    assert t == pytest.approx(1 / 40)
    assert h.predict(centroid).reason == "ok"
    for corner in ([0, 0, 0, 0], [1, 1, 1, 1], [0, 1, 0, 1], [1, 0, 0, 1]):
        corner = np.array(corner, dtype=bool)
        # a vertex of the bounding box, pushed outwards by 0.05 in every coordinate
        vertex = np.where(corner, pts.max(axis=0) + 0.05, pts.min(axis=0) - 0.05)
        t, hmax = hat_test(pts, vertex)
        assert t > hmax
        p = h.predict(vertex)
        assert p.reason == "outside_hull"
        assert p.q == 0.0 and len(p.neighbors) == 0 and len(p.weights) == 0


def test_ivh_agrees_with_the_hat_matrix_on_random_queries():
    rng = np.random.default_rng(1)
    pts = cloud(rng, 30, 0.2, 0.8)
    h = make(pts, rng.normal(size=30))
    seen = {"ok": 0, "outside_hull": 0}
    for x in cloud(rng, 400, 0.0, 1.0):
        t, hmax = hat_test(pts, x)
        if abs(t - hmax) < 1e-9 * hmax:
            continue  # a tie to rounding: either answer is defensible
        reason = h.predict(x).reason
        assert reason == ("outside_hull" if t > hmax else "ok"), (x, t, hmax)
        seen[reason] += 1
    assert min(seen.values()) > 20  # both sides of the hull were exercised


def test_ivh_every_training_point_is_inside():
    rng = np.random.default_rng(2)
    pts = cloud(rng, 25)
    h = make(pts, rng.normal(size=25))
    X = design(pts)
    lev = np.diag(X @ np.linalg.inv(X.T @ X) @ X.T)
    for i in np.argsort(lev)[:-1]:  # all but the point of largest leverage, which ties exactly
        assert h.predict(pts[i]).reason == "ok"


def test_ivh_off_extrapolates_with_plain_lwr():
    rng = np.random.default_rng(3)
    pts = cloud(rng, 40, 0.3, 0.7)
    vals = rng.normal(size=40)
    vertex = pts.max(axis=0) + 0.1
    assert make(pts, vals).predict(vertex).reason == "outside_hull"
    p = make(pts, vals, ivh=False).predict(vertex)
    assert p.reason == "ok"
    q, _ = wls_prediction(pts, vals, vertex, 10.0)
    assert p.q == pytest.approx(q, rel=1e-9, abs=1e-9)


def test_ivh_uses_only_the_neighbours():
    # The hull is that of the neighbour set K, not of the whole training set: a far cluster that
    # would enclose the query must not make it "inside".
    rng = np.random.default_rng(4)
    near = cloud(rng, 30, 0.3, 0.4)
    far = cloud(rng, 30, 0.9, 1.0)
    h = make(np.vstack([near, far]), rng.normal(size=60), bandwidth=0.2)  # D = 0.43
    query = near.max(axis=0) + 0.05
    assert np.array_equal(brute_neighbors(h.points, query, h.config.radius), np.arange(30))
    t, hmax = hat_test(near, query)
    assert t > hmax
    assert h.predict(query).reason == "outside_hull"


# -- LWR ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("bandwidth", [10.0, 0.5, 0.3])
def test_lwr_matches_weighted_least_squares(bandwidth):
    rng = np.random.default_rng(5)
    pts = cloud(rng, 150)
    vals = np.sin(3 * pts[:, 0]) + pts[:, 1] * pts[:, 2] - pts[:, 3] ** 2 + rng.normal(0, 0.1, 150)
    h = make(pts, vals, bandwidth=bandwidth, ivh=False)
    radius = h.config.radius
    checked = 0
    for x in cloud(rng, 40, 0.1, 0.9):
        k = brute_neighbors(pts, x, radius)
        p = h.predict(x)
        assert p.reason == "ok", p.reason
        q, w = wls_prediction(pts[k], vals[k], x, bandwidth)
        assert np.array_equal(p.neighbors, k)
        np.testing.assert_allclose(p.weights, w, rtol=1e-12)
        assert p.q == pytest.approx(q, rel=1e-8, abs=1e-10)
        checked += 1
    assert checked == 40


def test_lwr_recovers_a_linear_function_exactly():
    rng = np.random.default_rng(6)
    pts = cloud(rng, 300)
    coef = np.array([-3.0, 0.5, 4.0, -1.0])
    vals = 2.0 + pts @ coef
    h = make(pts, vals, bandwidth=0.3)
    ok = 0
    for x in cloud(rng, 100, 0.05, 0.95):
        p = h.predict(x)
        if p.reason == "ok":
            assert p.q == pytest.approx(2.0 + x @ coef, abs=1e-10)
            ok += 1
    assert ok > 80


def test_lwr_weights_are_gaussian_in_distance():
    # Four-point star plus centre, at hand-chosen distances from the query.
    x0 = np.array([0.5, 0.5, 0.5, 0.5])
    offsets = np.array(
        [[0.1, 0, 0, 0], [0, -0.2, 0, 0], [0, 0, 0.15, 0], [0, 0, 0, 0.05], [0, 0, 0, 0]]
    )
    offsets = np.vstack([offsets, [[-0.1, -0.1, -0.1, -0.1]]])
    h = make(x0 + offsets, np.arange(6.0), bandwidth=0.5)
    p = h.predict(x0)
    assert p.reason == "ok"
    d2 = np.array([0.01, 0.04, 0.0225, 0.0025, 0.0, 0.04])
    np.testing.assert_allclose(p.weights, np.exp(-d2 / 0.25), rtol=1e-12)


# -- Fallback reasons -----------------------------------------------------------------------------


def test_too_few_neighbours():
    h = make()
    p = h.predict([0.5] * 4)
    assert (p.q, p.reason, len(p.neighbors), len(p.weights)) == (0.0, "too_few", 0, 0)
    rng = np.random.default_rng(7)
    for x in cloud(rng, 4):
        h.add(x, 1.0)
    assert h.predict([0.5] * 4).reason == "too_few"
    h.add([0.1, 0.2, 0.3, 0.4], 1.0)
    assert h.predict([0.5] * 4).reason != "too_few"


def test_too_few_counts_only_points_within_d():
    x0 = np.array([0.5, 0.5, 0.5, 0.5])
    h = make(bandwidth=0.1)  # D = 0.2146
    rng = np.random.default_rng(8)
    for _ in range(4):  # four near
        h.add(x0 + rng.uniform(-0.05, 0.05, 4), 1.0)
    for _ in range(20):  # twenty far
        h.add(np.clip(x0 + 0.3 * np.sign(rng.normal(size=4)), 0, 1), 1.0)
    assert h.predict(x0).reason == "too_few"


def test_min_points_is_respected():
    rng = np.random.default_rng(9)
    pts = cloud(rng, 7, 0.3, 0.7)
    assert make(pts, np.ones(7)).predict(pts.mean(0)).reason == "ok"
    assert make(pts, np.ones(7), min_points=8).predict(pts.mean(0)).reason == "too_few"
    assert make(pts, np.ones(7), min_points=7).predict(pts.mean(0)).reason == "ok"


def test_singular_identical_points():
    h = make([[0.5] * 4] * 10, np.arange(10.0))
    assert h.predict([0.5] * 4).reason == "singular"


@pytest.mark.parametrize(
    "constraint",
    [
        lambda p: np.column_stack([p[:, :3], np.full(len(p), 0.5)]),  # one action only
        lambda p: np.column_stack([p[:, 0], 1 - p[:, 0], p[:, 2], p[:, 3]]),  # d + w = 1
        lambda p: np.column_stack([p[:, 0]] * 2 + [p[:, 2], 0.3 + 0.5 * p[:, 0]]),  # rank 3
    ],
)
def test_singular_points_on_a_plane(constraint):
    rng = np.random.default_rng(10)
    pts = constraint(cloud(rng, 40, 0.2, 0.8))
    X = design(pts)
    assert np.linalg.matrix_rank(X) < 5
    h = make(pts, rng.normal(size=40))
    p = h.predict(pts.mean(0))
    assert (p.reason, p.q, len(p.neighbors)) == ("singular", 0.0, 0)


def test_nearly_singular_follows_rcond():
    # Points on a plane plus a tiny thickness eps: X'X has a smallest eigenvalue of order eps^2.
    rng = np.random.default_rng(11)
    pts = cloud(rng, 40, 0.2, 0.8)
    pts[:, 3] = 0.5 + 1e-4 * rng.uniform(-1, 1, 40)
    X = design(pts)
    lam = np.linalg.eigvalsh(X.T @ X)
    ratio = lam.min() / lam.max()
    assert 1e-12 < ratio < 1e-8
    assert make(pts, np.zeros(40)).predict(pts.mean(0)).reason == "ok"
    assert make(pts, np.zeros(40), rcond=ratio * 10).predict(pts.mean(0)).reason == "singular"
    assert make(pts, np.zeros(40), rcond=ratio / 10).predict(pts.mean(0)).reason == "ok"


def test_out_of_bounds_and_ok():
    rng = np.random.default_rng(12)
    pts = cloud(rng, 30, 0.3, 0.7)
    centre = pts.mean(0)
    h = make(pts, np.ones(30), q_bounds=True)  # gamma 0.99: q in [r_min, r_max] * 100
    assert h.q_bounds == (0.0, 0.0)
    p = h.predict(centre)
    assert (p.reason, p.q, len(p.neighbors)) == ("out_of_bounds", 0.0, 0)
    h.r_max = 0.02  # q_max = 2
    p = h.predict(centre)
    assert p.reason == "ok" and p.q == pytest.approx(1.0, abs=1e-12)
    h.r_max = 0.005  # q_max = 0.5 < 1
    assert h.predict(centre).reason == "out_of_bounds"
    neg = make(pts, -np.ones(30), q_bounds=True)
    assert neg.predict(centre).reason == "out_of_bounds"  # below q_min = 0
    neg.r_min = -0.02
    assert neg.predict(centre).reason == "ok"


def test_a_value_on_the_bound_is_allowed():
    rng = np.random.default_rng(13)
    pts = cloud(rng, 30, 0.3, 0.7)
    p = make(pts, np.zeros(30), q_bounds=True).predict(pts.mean(0))  # bounds [0, 0], q exactly 0
    assert p.reason == "ok" and p.q == 0.0


def test_every_reason_with_a_custom_default():
    rng = np.random.default_rng(14)
    good = cloud(rng, 30, 0.3, 0.7)
    h = make(good, np.ones(30), q_default=-2.5, q_bounds=True)
    h.r_max = 1.0  # q_max = 100
    reasons = {
        "ok": h.predict(good.mean(0)),
        "outside_hull": h.predict(good.max(0) + 0.05),
    }
    h.r_max = 0.0
    reasons["out_of_bounds"] = h.predict(good.mean(0))
    reasons["too_few"] = make(good[:4], np.ones(4), q_default=-2.5).predict(good.mean(0))
    reasons["singular"] = make([[0.5] * 4] * 6, np.ones(6), q_default=-2.5).predict([0.5] * 4)
    assert set(reasons) == set(REASONS)
    for name, p in reasons.items():
        assert p.reason == name
        if name == "ok":
            assert p.q == pytest.approx(1.0) and len(p.neighbors) == 30
        else:
            assert p.q == -2.5 and len(p.neighbors) == 0 and len(p.weights) == 0


# -- Q bounds follow the rewards ------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [0.99, 0.5, 0.0])
def test_q_bounds_follow_rewards(gamma):
    h = Hedger(HedgerConfig(gamma=gamma), N_ACTIONS)
    s = [0.5, 0.5, 0.5]
    assert h.q_bounds == (0.0, 0.0)
    h.update(s, 0, 0.0, s, False)
    assert h.q_bounds == (0.0, 0.0)
    h.update(s, 0, -1.0, s, False)
    assert h.q_bounds == pytest.approx((-1.0 / (1 - gamma), 0.0))
    h.update(s, 0, 10.0, s, True)
    assert h.q_bounds == pytest.approx((-1.0 / (1 - gamma), 10.0 / (1 - gamma)))
    h.update(s, 0, 3.0, s, False)  # within the range seen: no change
    assert h.q_bounds == pytest.approx((-1.0 / (1 - gamma), 10.0 / (1 - gamma)))
    assert (h.r_min, h.r_max) == (-1.0, 10.0)


def test_bounds_are_widened_before_the_update_predicts():
    # Algorithm 2 step 1 comes first: the reward of this very transition already widens the
    # bounds used for q_t, so a neighbourhood of value 5 is not refused on the first reward 10.
    rng = np.random.default_rng(15)
    pts = cloud(rng, 30, 0.4, 0.6)
    pts[:, 3] = rng.choice([0.5, 7 / 12], size=30)
    h = make(pts, np.full(30, 5.0), q_bounds=True)
    obs = pts[:, :3].mean(0)
    p = h.update(obs, 5, 10.0, obs, True)  # a = 6/12 = 0.5
    assert p.reason == "ok" and p.q == pytest.approx(5.0)


# -- Algorithm 2 ----------------------------------------------------------------------------------


def replay_update(h: Hedger, obs, action, reward, next_obs, terminal):
    """Algorithm 2 by hand from predictions made before the update: (q_t prediction, q_new,
    expected values of the old points)."""
    c = h.config
    x = np.array([*obs, (action + 1) / h.n_actions])
    before = h.values.copy()
    if terminal:
        q_next = 0.0
    else:
        q_next = max(h.predict([*next_obs, (a + 1) / h.n_actions]).q for a in range(h.n_actions))
    pred = h.predict(x)
    q_new = pred.q + c.alpha * (reward + c.gamma * q_next - pred.q)
    expected = before.copy()
    for i, w in zip(pred.neighbors, pred.weights, strict=True):
        expected[i] = before[i] + c.alpha * w * (q_new - before[i])
    return x, pred, q_new, expected


@pytest.mark.parametrize("terminal", [False, True])
@pytest.mark.parametrize("bandwidth", [0.4, 10.0])
def test_update_moves_each_neighbour_by_alpha_w_delta(terminal, bandwidth):
    rng = np.random.default_rng(16)
    pts = cloud(rng, 120)
    h = make(pts, rng.normal(size=120), bandwidth=bandwidth, alpha=0.3, gamma=0.9)
    obs, action, reward, next_obs = [0.5, 0.45, 0.55], 5, 1.0, [0.48, 0.5, 0.52]
    x, pred, q_new, expected = replay_update(h, obs, action, reward, next_obs, terminal)
    assert pred.reason == "ok" and len(pred.neighbors) >= 5
    if bandwidth < 1:
        assert len(pred.neighbors) < 120  # some points are not neighbours and must not move
    counts = h.reason_counts.copy()
    out = h.update(obs, action, reward, next_obs, terminal)
    assert out.q == pred.q and out.reason == pred.reason
    assert np.array_equal(out.neighbors, pred.neighbors)
    assert np.array_equal(out.weights, pred.weights)
    assert h.n == 121
    assert np.array_equal(h.points[-1], x)
    assert h.values[-1] == q_new
    assert np.array_equal(h.values[:-1], expected)
    assert (h.reason_counts - counts).sum() == (1 if terminal else 1 + N_ACTIONS)


def test_update_terminal_ignores_the_next_state():
    rng = np.random.default_rng(17)
    pts = cloud(rng, 60)
    vals = rng.normal(size=60)
    a, b = make(pts, vals, alpha=0.5), make(pts, vals, alpha=0.5)
    pa = a.update([0.5] * 3, 3, 2.0, [0.1, 0.9, 0.2], True)
    pb = b.update([0.5] * 3, 3, 2.0, [0.9, 0.1, 0.7], True)
    assert pa.q == pb.q
    assert np.array_equal(a.values, b.values)
    assert a.values[-1] == pa.q + 0.5 * (2.0 - pa.q)


def test_update_on_an_empty_set_uses_the_default_everywhere():
    h = make(alpha=0.25, gamma=0.8, q_default=2.0)
    p = h.update([0.5] * 3, 0, 1.0, [0.5] * 3, False)
    assert (p.q, p.reason, len(p.neighbors)) == (2.0, "too_few", 0)
    assert h.n == 1
    assert h.values[0] == 2.0 + 0.25 * (1.0 + 0.8 * 2.0 - 2.0)
    assert h.fallbacks == {"too_few": 13, "singular": 0, "outside_hull": 0, "out_of_bounds": 0}
    assert h.reason_counts.sum() == 13


def test_update_when_q_t_fell_back_moves_nothing():
    rng = np.random.default_rng(18)
    pts = cloud(rng, 40, 0.3, 0.7)
    vals = rng.normal(size=40)
    h = make(pts, vals)
    obs = [0.99, 0.99, 0.99]  # with a = 1 this is far outside the cloud's hull
    x, pred, q_new, expected = replay_update(h, obs, 11, 0.5, [0.5] * 3, False)
    assert pred.reason == "outside_hull"
    h.update(obs, 11, 0.5, [0.5] * 3, False)
    assert np.array_equal(h.values[:-1], vals)
    assert h.values[-1] == q_new


def test_many_updates_match_the_replay():
    # A run of transitions through a small region, each checked against the hand replay.
    rng = np.random.default_rng(19)
    h = Hedger(HedgerConfig(bandwidth=0.15, q_bounds=True), N_ACTIONS)
    state = np.array([0.5, 0.5, 0.5])
    seen = set()
    for t in range(400):
        action = int(rng.integers(N_ACTIONS))
        nxt = np.clip(state + rng.normal(0, 0.02, 3), 0, 1)
        reward = 10.0 if t % 97 == 96 else 0.0
        terminal = reward > 0
        x, pred, q_new, expected = replay_update(h, state, action, reward, nxt, terminal)
        n = h.n
        out = h.update(state, action, reward, nxt, terminal)
        seen.add(out.reason)
        assert out.q == pred.q and out.reason == pred.reason
        assert h.values[n] == q_new
        assert np.array_equal(h.values[:n], expected)
        state = rng.uniform(0.4, 0.6, 3) if terminal else nxt
    assert "ok" in seen and "too_few" in seen


# -- q_values -------------------------------------------------------------------------------------


@pytest.mark.parametrize("index", ["grid", "brute"])
@pytest.mark.parametrize("n_actions", [12, 5])
def test_q_values_equal_separate_predictions(index, n_actions):
    rng = np.random.default_rng(20)
    n = 3000
    pts = np.column_stack(
        [
            rng.uniform(0.4, 0.6, (n, 3)),
            (rng.integers(n_actions, size=n) + 1) / n_actions + rng.normal(0, 0.02, n),
        ]
    ).clip(0, 1)
    vals = rng.uniform(-1.5, 12.0, n)
    h = make(pts, vals, n_actions=n_actions, bandwidth=0.06, q_bounds=True, index=index)
    h.r_min, h.r_max = -0.001, 0.05  # bounds [-0.1, 5]
    reasons = set()
    for s in rng.uniform(0.3, 0.7, (60, 3)):
        q = h.q_values(s)
        assert q.shape == (n_actions,)
        for i in range(n_actions):
            p = h.predict([*s, (i + 1) / n_actions])
            assert q[i] == p.q, (s, i)
            reasons.add(p.reason)
    assert {"ok", "outside_hull", "out_of_bounds", "too_few"} <= reasons


# -- The neighbour set ----------------------------------------------------------------------------


@pytest.mark.parametrize("index", ["grid", "brute"])
def test_neighbours_are_the_points_strictly_within_d(index):
    # Points at hand-chosen fractions of D from the query, along random directions, inserted in a
    # shuffled order: exactly those closer than D are neighbours, listed in insertion order.
    bandwidth, kappa = 0.05, 0.1
    radius = bandwidth * math.sqrt(math.log(10.0))
    rng = np.random.default_rng(21)
    x0 = np.array([0.45, 0.5, 0.55, 0.5])
    fractions = np.array([0.0, 0.2, 0.5, 0.9, 0.99, 0.999, 1.001, 1.01, 1.5, 2.0, 3.0] * 3)
    order = rng.permutation(len(fractions))
    h = make(bandwidth=bandwidth, kappa=kappa, ivh=False, index=index)
    for j in order:
        u = rng.normal(size=4)
        h.add(x0 + fractions[j] * radius * u / np.linalg.norm(u), 0.0)
    expected = np.flatnonzero(fractions[order] < 1)
    assert np.array_equal(brute_neighbors(h.points, x0, radius), expected)
    p = h.predict(x0)
    assert p.reason == "ok"
    assert np.array_equal(p.neighbors, expected)
    assert np.all(p.weights > kappa)


@pytest.mark.parametrize("index", ["grid", "brute"])
def test_neighbour_set_matches_brute_force_on_random_data(index):
    rng = np.random.default_rng(22)
    centres = rng.uniform(0, 1, (6, 4))
    pts = np.vstack([np.clip(c + rng.normal(0, 0.05, (300, 4)), 0, 1) for c in centres])
    pts = pts[rng.permutation(len(pts))]
    h = make(pts, np.zeros(len(pts)), bandwidth=0.06, ivh=False, index=index)
    assert h.index.kind == index
    radius = h.config.radius
    checked = 0
    for x in np.vstack([pts[:100], rng.uniform(0, 1, (100, 4))]):
        k = brute_neighbors(pts, x, radius)
        p = h.predict(x)
        if p.reason == "ok":
            assert np.array_equal(p.neighbors, k)
            checked += 1
        elif p.reason == "too_few":
            assert len(k) < 5
    assert checked > 80


# -- The on-grid (binned) path, the one training uses ---------------------------------------------


def lattice_cloud(rng, n, lo=0.0, hi=1.0):
    """Points whose action input lies on the lattice (i+1)/12, as every training point does."""
    pts = rng.uniform(lo, hi, size=(n, 4))
    pts[:, 3] = (rng.integers(N_ACTIONS, size=n) + 1) / N_ACTIONS
    return pts


@pytest.mark.parametrize("index", ["grid", "brute"])
@pytest.mark.parametrize("bandwidth", [0.15, 0.3, 10.0])
def test_binned_path_matches_lstsq_and_the_hat_matrix(index, bandwidth):
    # Queries at lattice actions go through the bins (a point's sums shared across the range
    # of actions it serves, weights factored); checked against lstsq and the explicit hat
    # matrix on that query's own brute-force neighbour set, for every action of q_values.
    rng = np.random.default_rng(30)
    pts = lattice_cloud(rng, 400, 0.2, 0.8)
    vals = np.sin(3 * pts[:, 0]) + pts[:, 1] - 2 * pts[:, 3] ** 2 + rng.normal(0, 0.1, 400)
    h = make(pts, vals, bandwidth=bandwidth, index=index)
    radius = h.config.radius
    seen = {"ok": 0, "outside_hull": 0}
    for s in rng.uniform(0.15, 0.85, (25, 3)):
        q = h.q_values(s)
        for a in range(N_ACTIONS):
            x = np.array([*s, (a + 1) / N_ACTIONS])
            k = brute_neighbors(pts, x, radius)
            p = h.predict(x)
            assert q[a] == p.q  # the batch and the single query: bit for bit
            if len(k) < 5:
                assert p.reason == "too_few"
                continue
            t, hmax = hat_test(pts[k], x)
            if abs(t - hmax) < 1e-9 * hmax:
                continue  # a tie to rounding
            if t > hmax:
                assert p.reason == "outside_hull"
                seen["outside_hull"] += 1
                continue
            assert p.reason == "ok", (s, a, p.reason)
            expected, w = wls_prediction(pts[k], vals[k], x, bandwidth)
            assert np.array_equal(p.neighbors, k)
            np.testing.assert_allclose(p.weights, w, rtol=1e-12)
            assert p.q == pytest.approx(expected, rel=1e-8, abs=1e-10)
            seen["ok"] += 1
    assert seen["ok"] > 50
    if bandwidth < 1:
        assert seen["outside_hull"] > 5


# -- The batch that update may reuse --------------------------------------------------------------


def test_update_with_the_policys_batch_equals_update_without():
    rng = np.random.default_rng(31)
    pts = lattice_cloud(rng, 300, 0.3, 0.7)
    vals = rng.normal(size=300)
    with_batch, without = make(pts, vals, bandwidth=0.2), make(pts, vals, bandwidth=0.2)
    state = np.array([0.5, 0.5, 0.5])
    for t in range(60):
        action = int(rng.integers(N_ACTIONS))
        nxt = np.clip(state + rng.normal(0, 0.03, 3), 0.3, 0.7)
        reward = 1.0 if t == 30 else 0.0  # widens the bounds: the batch made before must not hold
        batch = with_batch.batch(state)
        assert np.array_equal(batch.q, with_batch.q_values(state))
        pa = with_batch.update(state, action, reward, nxt, False, batch=batch)
        pb = without.update(state, action, reward, nxt, False)
        assert (pa.q, pa.reason) == (pb.q, pb.reason)
        assert np.array_equal(pa.neighbors, pb.neighbors)
        assert np.array_equal(pa.weights, pb.weights)
        state = nxt
    assert np.array_equal(with_batch.values, without.values)


def test_a_stale_batch_is_not_used():
    # A batch made before the training set changed must not stand in for q_t: update predicts
    # afresh, exactly as without a batch.
    rng = np.random.default_rng(32)
    pts = lattice_cloud(rng, 200, 0.3, 0.7)
    vals = rng.normal(size=200)
    a, b = make(pts, vals, bandwidth=0.2), make(pts, vals, bandwidth=0.2)
    s = [0.5, 0.5, 0.5]
    stale = a.batch(s)
    for h in (a, b):
        h.add([0.5, 0.5, 0.5, 0.5], 40.0)  # a new neighbour: q_t changes
    pa = a.update(s, 5, 0.0, s, True, batch=stale)
    pb = b.update(s, 5, 0.0, s, True)
    assert pa.q == pb.q and pa.q != stale.q[5]
    assert np.array_equal(a.values, b.values)


@pytest.mark.parametrize("spread", [0.3, 3e-3])
def test_values_all_zero_predict_as_the_weighted_bins_do_bit_for_bit(spread):
    """A state whose candidates all hold +0.0 bins them without weights (kernels._binned): every
    query, on the action lattice or between its points (real actions), must give the weighted
    bins' (q, reason), +0.0 and not −0.0. Spread 3e-3 puts the points nearly on a plane in w,
    where X'X passes step 2 but not the shortcut's margin (kernels.zero_fit_holds)."""
    from corridor_rl import kernels

    rng = np.random.default_rng(12)
    pts = np.c_[rng.uniform(0.3, 0.6, (2000, 3)), rng.integers(0, 12, 2000) / 11.0]
    pts[:, 1] = 0.45 + spread * (pts[:, 1] - 0.45)
    h = make(pts, np.zeros(len(pts)), bandwidth=0.1)
    store, index, params = h.model
    bounds, seen = kernels.q_bounds(store, params), set()
    for s in rng.uniform(0.25, 0.65, (60, 3)):
        s = (s[0], 0.45 + spread * (s[1] - 0.45), s[2])
        cands = kernels.state_candidates(store, index, s, params.radius2, params.scales)
        plain, weighted = kernels._binned(cands, params), kernels._binned_as(cands, params, True)
        assert not plain.weighted
        for xa in [*h.action_inputs, *rng.uniform(0, 1, 4)]:
            a = kernels._group(xa, params)
            q, reason = kernels._lwr(cands, plain, s, a, xa, params, bounds, kernels._scratch())
            assert (q, reason) == kernels._lwr(cands, weighted, s, a, xa, params, bounds,
                                               kernels._scratch())  # fmt: skip
            assert math.copysign(1.0, q) == 1.0
            seen.add(int(reason))
            work = kernels._scratch()
            seen.add(int(kernels._lwr_factored(cands, plain, s, a, xa, params, work)))
    assert kernels.OK in seen  # some fits
    # the shortcut taken, or (near the plane) the weights summed after all
    assert (kernels.ZERO_FIT if spread > 0.1 else kernels.NEEDS_WEIGHTS) in seen
