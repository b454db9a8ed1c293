"""A bandwidth per input (agent.bandwidth: one number, or one per input of the value model):
the neighbours, weights and fit against a weighted regression worked with numpy, the grid
against brute force, and one number meaning what it always meant, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from corridor_rl import kernels
from corridor_rl.common.checks import ConfigError
from corridor_rl.learn.config import HedgerConfig, TeacherConfig
from corridor_rl.learn.hedger import Hedger
from corridor_rl.learn.registry import check_combination
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv

KAPPA = 0.01


def by_hand(points, values, query, hs):
    """Algorithm 1's steps 1 and 4 worked with numpy: the neighbours are the points with
    Σ_k Δ_k²/h_k² < ln(1/κ) (weight above κ), weighted exp(−Σ_k Δ_k²/h_k²); β by weighted least
    squares of q on (x, 1). Returns (prediction, neighbour indices, their weights)."""
    u = np.sum(((points - query) / hs) ** 2, axis=1)
    near = np.flatnonzero(u < math.log(1.0 / KAPPA))
    w = np.exp(-u[near])
    x = np.c_[points[near], np.ones(len(near))]
    sw = np.sqrt(w)
    beta = np.linalg.lstsq(x * sw[:, None], values[near] * sw, rcond=None)[0]
    return float(beta @ np.r_[query, 1.0]), near, w


def loaded(config: HedgerConfig, points, values, task=None) -> Hedger:
    h = Hedger(config, 12, task=task)
    for x, q in zip(points, values, strict=True):
        h.add(x, float(q))
    return h


def test_q_over_s_a_with_four_bandwidths_is_the_hand_worked_regression():
    rng = np.random.default_rng(0)
    hs = np.array([0.2, 0.3, 0.25, 0.5])  # h_d, h_w, h_θ, h_a
    points = rng.uniform(0.3, 0.7, (400, 4))
    values = rng.uniform(1.0, 5.0, 400)
    cfg = HedgerConfig(bandwidth=hs.tolist(), kappa=KAPPA, ivh=False, q_bounds=False)
    h = loaded(cfg, points, values)
    assert h.params.scales == pytest.approx(tuple((0.2 / hs) ** 2))
    for query in rng.uniform(0.4, 0.6, (15, 4)):
        q, near, w = by_hand(points, values, query, hs)
        p = h.predict(query)
        assert p.reason == "ok"
        assert p.q == pytest.approx(q, rel=1e-9)
        # Algorithm 2's step 5 pulls these very neighbours by these very weights
        assert np.array_equal(p.neighbors, near)
        assert np.allclose(p.weights, w, rtol=1e-12)


def test_afterstates_with_h_d_and_h_w_are_the_hand_worked_regression():
    rng = np.random.default_rng(1)
    hs = np.array([0.03, 0.12])  # h_d, h_w: narrow along the corridor, wide across it
    pts = np.c_[rng.uniform(0.4, 0.6, 500), rng.uniform(0.2, 0.8, 500)]
    values = 3.0 + np.sin(6 * pts[:, 0]) + pts[:, 1] ** 2
    cfg = HedgerConfig(values="afterstate", bandwidth=hs.tolist(), kappa=KAPPA, ivh=False,
                       q_bounds=False)  # fmt: skip
    h = loaded(cfg, np.c_[pts, np.zeros((500, 2))], values, CorridorEnv().task)
    for query in np.c_[rng.uniform(0.45, 0.55, 15), rng.uniform(0.3, 0.7, 15)]:
        v, near, w = by_hand(pts, values, query, hs)
        p = h.predict([*query, 0.0, 0.0])
        assert p.reason == "ok"
        assert p.q == pytest.approx(v, rel=1e-9)
        assert np.array_equal(p.neighbors, near) and np.allclose(p.weights, w, rtol=1e-12)


def test_the_grid_finds_what_brute_force_finds_with_a_bandwidth_per_input():
    rng = np.random.default_rng(2)
    points = rng.uniform(0, 1, (3000, 4))
    values = rng.uniform(0, 10, 3000)
    for hs in ([0.03, 0.2, 0.06, 0.1], [0.2, 0.03, 0.1, 0.06]):
        grid = loaded(HedgerConfig(bandwidth=hs, index="grid"), points, values)
        brute = loaded(HedgerConfig(bandwidth=hs, index="brute"), points, values)
        grid.r_max = brute.r_max = 10.0
        for s in rng.uniform(0, 1, (40, 3)):
            g, b = grid.q_values_with_reasons(s), brute.q_values_with_reasons(s)
            assert np.array_equal(g[0], b[0]) and np.array_equal(g[1], b[1])


@pytest.mark.parametrize("values", ["action", "afterstate"])
def test_one_bandwidth_and_the_same_one_per_input_give_the_same_bits(values):
    rng = np.random.default_rng(3)
    n = 4 if values == "action" else 2
    points = rng.uniform(0.3, 0.7, (500, 4))
    if values == "afterstate":
        points[:, 2:] = 0.0
    q = rng.uniform(0, 10, 500)
    task = CorridorEnv().task
    one = loaded(HedgerConfig(values=values, bandwidth=0.07), points, q, task)
    many = loaded(HedgerConfig(values=values, bandwidth=[0.07] * n), points, q, task)
    assert many.params.scales == (1.0, 1.0, 1.0, 1.0) and many.params.h2 == one.params.h2
    one.r_max = many.r_max = 10.0
    for x in rng.uniform(0.35, 0.65, (30, 4)):
        a, b = one.predict(x), many.predict(x)
        assert (a.q, a.reason) == (b.q, b.reason)
        assert np.array_equal(a.neighbors, b.neighbors) and np.array_equal(a.weights, b.weights)


def test_a_bandwidth_list_of_the_wrong_length_is_refused_naming_the_inputs():
    for values, given, inputs in (("afterstate", [0.04, 0.05, 0.06], "d, w"),
                                  ("action", [0.04, 0.05], "d, w, θ, a")):  # fmt: skip
        agent = HedgerConfig(values=values, bandwidth=given)
        with pytest.raises(ConfigError) as ex:
            check_combination(agent, EnvConfig(), TeacherConfig())
        assert ex.value.key == "agent.bandwidth" and inputs in str(ex.value)
    with pytest.raises(ConfigError, match="agent.bandwidth"):
        HedgerConfig(bandwidth=[0.04, -1.0])


def test_weights_fall_to_kappa_at_the_ellipse():
    # A point exactly on the ellipse Σ Δ²/h_k² = ln(1/κ) (just inside) has weight κ.
    hs = (0.05, 0.2)
    h = Hedger(HedgerConfig(values="afterstate", bandwidth=list(hs)), 12, task=CorridorEnv().task)
    r = math.sqrt(math.log(1.0 / KAPPA)) * (1 - 1e-9)
    query = (0.5, 0.5, 0.0)
    for dx, dy in ((r * hs[0], 0.0), (0.0, r * hs[1])):
        h.add([0.5 + dx, 0.5 + dy, 0.0, 0.0], 1.0)
    cands = kernels.state_candidates(h.store, h.index.bundle, query, h.params.radius2,
                                     h.params.scales)  # fmt: skip
    w = [kernels.state_factor(p, h.params.h2) for p in cands.part]
    assert len(w) == 2 and np.allclose(w, KAPPA, rtol=1e-6)
