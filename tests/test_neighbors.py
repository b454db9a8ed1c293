"""The grid index against brute force: the same neighbour sets, so bitwise the same predictions.

Hypothesis draws the bandwidth (down to tiny ones, with thousands of cells per axis), the data's
shape (uniform, clustered, or snapped to cell borders, to 0 and 1, and to exactly D from a border)
and the insertion order; numpy fills in the coordinates from a drawn seed, which keeps each
example cheap.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.learn.neighbors import NeighborIndex

N_ACTIONS = 12
SETTINGS = settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


def reference(points: np.ndarray, x, radius2: float) -> np.ndarray:
    """Brute force written out: ((d0² + d1²) + d2²) + d3² < D², the order the spec fixes."""
    d = points - np.asarray(x, dtype=np.float64)
    d2 = ((d[:, 0] ** 2 + d[:, 1] ** 2) + d[:, 2] ** 2) + d[:, 3] ** 2
    return np.flatnonzero(d2 < radius2)


def special_values(radius: float) -> np.ndarray:
    """Cell borders k/cells, 0 and 1, and values exactly D away from a border."""
    cells = max(1, math.floor(1.0 / radius))
    side = 1.0 / cells
    borders = np.arange(min(cells, 400) + 1) * side
    borders = np.append(borders, [0.0, 1.0, 1.0 - side, side])
    shifted = np.concatenate([borders + radius, borders - radius])
    shifted = shifted[(shifted >= 0) & (shifted <= 1)]
    return np.concatenate([borders[borders <= 1], shifted])


def make_points(rng: np.random.Generator, n: int, radius: float, shape: str, snap: float):
    if shape == "uniform":
        pts = rng.uniform(0, 1, (n, 4))
    elif shape == "cluster":  # a few clusters of width ~D, spilling over the cube's faces
        centres = rng.uniform(-0.1, 1.1, (int(rng.integers(1, 4)), 4))
        pts = centres[rng.integers(len(centres), size=n)] + rng.normal(0, radius, (n, 4))
    else:  # "actions": HEDGER's real layout, the action coordinate on (i+1)/12
        pts = rng.uniform(0.3, 0.7, (n, 4)) + rng.normal(0, radius, (n, 4))
        pts[:, 3] = (rng.integers(N_ACTIONS, size=n) + 1) / N_ACTIONS
    pts = np.clip(pts, 0.0, 1.0)
    special = special_values(radius)
    mask = rng.random((n, 4)) < snap
    pts[mask] = rng.choice(special, size=int(mask.sum()))
    return pts


def make_queries(rng, pts, radius, m):
    special = special_values(radius)
    parts = [
        pts[rng.integers(len(pts), size=m)],  # on a training point
        np.clip(pts[rng.integers(len(pts), size=m)] + rng.normal(0, radius / 2, (m, 4)), 0, 1),
        rng.uniform(0, 1, (m, 4)),
        rng.choice(special, size=(m, 4)),  # on cell borders / D from a border
    ]
    # exactly D from a training point along one axis (where < versus <= matters)
    base = pts[rng.integers(len(pts), size=m)].copy()
    axis = rng.integers(4, size=m)
    base[np.arange(m), axis] += np.where(rng.random(m) < 0.5, radius, -radius)
    parts.append(np.clip(base, 0, 1))
    return np.vstack(parts)


scenario = st.fixed_dictionaries(
    {
        "seed": st.integers(0, 2**32 - 1),
        "bandwidth": st.one_of(
            st.sampled_from([1e-9, 1e-6, 3e-5, 0.0005, 0.003, 0.01, 0.03, 0.06, 0.1, 0.25, 0.5]),
            st.floats(0.001, 0.6),
            st.floats(-8, -3).map(lambda e: 10.0**e),
        ),
        "kappa": st.sampled_from([0.01, 0.1, 0.5]),
        "n": st.integers(1, 400),
        "shape": st.sampled_from(["uniform", "cluster", "actions"]),
        "snap": st.sampled_from([0.0, 0.1, 0.5, 1.0]),
    }
)


def scenario_data(sc):
    """A scenario's generator, radius D and points."""
    rng = np.random.default_rng(sc["seed"])
    radius = sc["bandwidth"] * math.sqrt(math.log(1 / sc["kappa"]))
    return rng, radius, make_points(rng, sc["n"], radius, sc["shape"], sc["snap"])


# -- NeighborIndex directly -----------------------------------------------------------------------


@SETTINGS
@given(scenario)
def test_grid_and_brute_give_identical_neighbour_sets(sc):
    rng, radius, pts = scenario_data(sc)
    grid, brute = NeighborIndex("grid", radius), NeighborIndex("brute", radius)
    for i, x in enumerate(pts):
        grid.insert(i, x)
        brute.insert(i, x)
    n = len(pts)
    for x in make_queries(rng, pts, radius, 20):
        expected = reference(pts, x, grid.radius2)
        assert np.array_equal(brute.query(pts, n, x), expected)
        assert np.array_equal(grid.query(pts, n, x), expected), (x, radius)
        # a prefix of the set is what a learner sees part-way through
        k = int(rng.integers(n + 1))
        assert np.array_equal(grid.query(pts, k, x), expected[expected < k])


@SETTINGS
@given(scenario)
def test_neighbour_set_does_not_depend_on_insertion_order(sc):
    rng, radius, pts = scenario_data(sc)
    order = rng.permutation(len(pts))
    a, b = NeighborIndex("grid", radius), NeighborIndex("grid", radius)
    for i in range(len(pts)):
        a.insert(i, pts[i])
        b.insert(i, pts[order[i]])
    shuffled = pts[order]
    for x in make_queries(rng, pts, radius, 10):
        ka = a.query(pts, len(pts), x)
        kb = b.query(shuffled, len(pts), x)
        assert np.all(np.diff(kb) > 0)  # insertion order
        assert set(ka.tolist()) == set(order[kb].tolist())


def test_grid_handles_tiny_bandwidths_and_huge_cell_counts():
    # D = 2e-12: far more cells per axis than any table could hold; still exactly brute force.
    rng = np.random.default_rng(0)
    radius = 2e-12
    base = rng.uniform(0, 1, 4)
    pts = np.vstack([base + rng.uniform(-radius, radius, (50, 4)), rng.uniform(0, 1, (50, 4))])
    grid = NeighborIndex("grid", radius)
    for i, x in enumerate(pts):
        grid.insert(i, x)
    for x in np.vstack([pts, base]):
        assert np.array_equal(grid.query(pts, len(pts), x), reference(pts, x, grid.radius2))


def test_grid_with_a_radius_larger_than_the_cube():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 1, (100, 4))
    grid = NeighborIndex("grid", 3.0)
    for i, x in enumerate(pts):
        grid.insert(i, x)
    assert np.array_equal(grid.query(pts, 100, pts[0]), np.arange(100))


def test_grid_grows_past_its_initial_capacity():
    rng = np.random.default_rng(2)
    pts = rng.uniform(0.45, 0.55, (3000, 4))
    grid = NeighborIndex("grid", 0.05)
    for i, x in enumerate(pts):
        grid.insert(i, x)
    for x in pts[:20]:
        assert np.array_equal(grid.query(pts, 3000, x), reference(pts, x, grid.radius2))


def test_index_rejects_bad_arguments():
    with pytest.raises(ValueError, match="index"):
        NeighborIndex("kdtree", 0.1)
    with pytest.raises(ValueError, match="radius"):
        NeighborIndex("grid", 0.0)


# -- Through HEDGER: bitwise equal predictions ----------------------------------------------------


def twin_hedgers(sc, **overrides):
    cfg = {"bandwidth": sc["bandwidth"], "kappa": sc["kappa"], **overrides}
    return (
        Hedger(HedgerConfig(index="grid", **cfg), N_ACTIONS),
        Hedger(HedgerConfig(index="brute", **cfg), N_ACTIONS),
    )


def assert_same_prediction(pg, pb):
    assert pg.reason == pb.reason
    assert pg.q == pb.q or (math.isnan(pg.q) and math.isnan(pb.q))
    assert np.array_equal(pg.neighbors, pb.neighbors)
    assert np.array_equal(pg.weights, pb.weights)


@SETTINGS
@given(scenario, st.booleans())
def test_grid_and_brute_give_bitwise_equal_predictions(sc, bounds):
    rng, radius, pts = scenario_data(sc)
    vals = rng.normal(0, 3, len(pts))
    grid, brute = twin_hedgers(sc, q_bounds=bounds)
    for x, q in zip(pts, vals, strict=True):
        grid.add(x, float(q))
        brute.add(x, float(q))
    for h in (grid, brute):
        h.r_min, h.r_max = -0.03, 0.03
    for x in make_queries(rng, pts, radius, 8):
        pg, pb = grid.predict(x), brute.predict(x)
        assert_same_prediction(pg, pb)
        assert np.array_equal(pb.neighbors, reference(pts, x, brute.index.radius2)) or (
            pb.reason != "ok"
        )
    for s in make_queries(rng, pts, radius, 3)[:, :3]:
        assert np.array_equal(grid.q_values(s), brute.q_values(s))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.02, 0.06, 0.15]),
    st.sampled_from([0.2, 1.0]),
)
def test_grid_and_brute_learn_identically(seed, bandwidth, alpha):
    """A run of updates in a small region: every value in the training set stays bitwise equal."""
    rng = np.random.default_rng(seed)
    sc = {"bandwidth": bandwidth, "kappa": 0.01}
    grid, brute = twin_hedgers(sc, alpha=alpha)
    state = rng.uniform(0.4, 0.6, 3)
    for t in range(300):
        action = int(rng.integers(N_ACTIONS))
        nxt = np.clip(state + rng.normal(0, 0.02, 3), 0, 1)
        reward = 10.0 if t % 60 == 59 else float(rng.choice([0.0, 0.0, -0.5]))
        terminal = reward == 10.0
        pg = grid.update(state, action, reward, nxt, terminal)
        pb = brute.update(state, action, reward, nxt, terminal)
        assert_same_prediction(pg, pb)
        state = rng.uniform(0.4, 0.6, 3) if terminal else nxt
    assert np.array_equal(grid.points, brute.points)
    assert np.array_equal(grid.values, brute.values)
    assert np.array_equal(grid.reason_counts, brute.reason_counts)
    assert grid.fallbacks == brute.fallbacks
