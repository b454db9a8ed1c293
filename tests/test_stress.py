"""HEDGER under extreme but valid input: nothing raises, no NaN or inf enters the training set,
and every prediction is finite and either inside the Q bounds or the default.

Hypothesis draws the settings (bandwidths from 1e-6 to 10, every kappa, rcond and gamma range,
both index kinds, the hull test on or off) and a stream of transitions whose states are all the
same point, lie on a line or on a plane, sit on the cube's faces, or are uniform; the rewards are
all zero, sparse, or large; the Q values seeded into the set may all be equal.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from corridor_rl.common.schema import REASONS
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.learn.hedger import Hedger

N_ACTIONS = 12
SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)

hedger_configs = st.builds(
    HedgerConfig,
    alpha=st.sampled_from([1e-9, 0.2, 1.0]),
    gamma=st.sampled_from([0.0, 0.5, 0.99, 0.999999]),
    bandwidth=st.sampled_from([1e-6, 1e-3, 0.02, 0.06, 0.5, 10.0]),
    kappa=st.sampled_from([1e-12, 0.01, 0.5, 0.999]),
    min_points=st.sampled_from([5, 6, 30]),
    q_default=st.sampled_from([0.0, -1.0, 3.5]),
    rcond=st.sampled_from([1e-300, 1e-10, 0.5]),
    ivh=st.booleans(),
    q_bounds=st.just(True),
    index=st.sampled_from(["grid", "brute"]),
)


@st.composite
def states(draw, n: int) -> np.ndarray:
    """n states (d, w, θ) in [0, 1]^3 of one degenerate or ordinary shape."""
    shape = draw(st.sampled_from(["same", "line", "plane", "faces", "uniform", "tiny"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    centre = rng.uniform(0.25, 0.75, 3)
    if shape == "same":
        return np.tile(centre, (n, 1))
    if shape == "line":  # collinear: X'X of rank 2 (with the action fixed)
        return centre + rng.uniform(-1, 1, (n, 1)) * rng.uniform(-0.25, 0.25, 3)
    if shape == "plane":
        u, v = rng.uniform(-0.12, 0.12, (2, 3))
        t = rng.uniform(-1, 1, (n, 2))
        return centre + t[:, :1] * u + t[:, 1:] * v
    if shape == "faces":  # every coordinate 0 or 1, or next to it
        return rng.choice([0.0, 1.0, 5e-324, 1.0 - 2**-53], size=(n, 3))
    if shape == "tiny":  # distinct points a rounding error apart
        return centre + rng.integers(-3, 4, (n, 3)) * 1e-15
    return rng.uniform(0, 1, (n, 3))


@st.composite
def transitions(draw):
    n = draw(st.integers(1, 60))
    s = draw(states(n + 1))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_used = draw(st.sampled_from([1, 2, N_ACTIONS]))  # one action keeps the shape degenerate
    actions = rng.integers(n_used, size=n)
    kind = draw(st.sampled_from(["zero", "sparse", "signed", "large"]))
    rewards = {
        "zero": np.zeros(n),
        "sparse": np.where(rng.random(n) < 0.1, 10.0, 0.0),
        "signed": rng.choice([-1.0, 0.0, 1.0], size=n),
        "large": rng.choice([-1e6, 0.0, 1e6], size=n),
    }[kind]
    terminal = rng.random(n) < draw(st.sampled_from([0.0, 0.2, 1.0]))
    return s, actions, rewards, terminal


@st.composite
def seeded_sets(draw):
    """Raw training points to start from: duplicates or a line in all four inputs, with all
    values equal or spread."""
    n = draw(st.sampled_from([0, 5, 40]))
    s = draw(states(n))
    a = np.full((n, 1), (draw(st.integers(0, N_ACTIONS - 1)) + 1) / N_ACTIONS)
    q = np.full(n, draw(st.sampled_from([0.0, 1.0, -1e3])))
    if draw(st.booleans()):
        q = q + np.linspace(0, 1, n)
    return np.hstack([s, a]) if n else np.empty((0, 4)), q


def assert_safe(h: Hedger, q: float, reason: str) -> None:
    assert reason in REASONS
    assert math.isfinite(q)
    if reason != "ok":
        assert q == h.config.q_default
    lo, hi = h.q_bounds
    assert q == h.config.q_default or lo <= q <= hi


def assert_safe_q_values(h: Hedger, obs) -> None:
    qs = h.q_values(obs)
    assert qs.shape == (N_ACTIONS,)
    lo, hi = h.q_bounds
    for q in qs:
        assert math.isfinite(q) and (q == h.config.q_default or lo <= q <= hi)


@SETTINGS
@given(config=hedger_configs, seeded=seeded_sets(), data=transitions())
def test_update_and_predict_stay_finite_and_bounded(config, seeded, data):
    h = Hedger(config, N_ACTIONS)
    for x, q in zip(*seeded, strict=True):
        h.add(x, float(q))
    s, actions, rewards, terminal = data
    for t in range(len(actions)):
        p = h.update(s[t], int(actions[t]), float(rewards[t]), s[t + 1], bool(terminal[t]))
        assert_safe(h, p.q, p.reason)
        assert len(p.neighbors) == len(p.weights)
        assert np.all(np.isfinite(p.weights))
        assert np.all(np.isfinite(h.values)), "NaN or inf entered the training set"
    for t in range(0, len(s), max(1, len(s) // 5)):
        for a in (0, int(actions[0]), N_ACTIONS - 1):
            p = h.predict(h.query_input(s[t], a))
            assert_safe(h, p.q, p.reason)
        assert_safe_q_values(h, s[t])
    assert h.n == len(seeded[1]) + len(actions)
    assert int(h.reason_counts.sum()) > 0


@settings(SETTINGS, max_examples=60)
@given(config=hedger_configs, data=transitions())
def test_plain_lwr_without_bounds_never_stores_nan(config, data):
    """With the bounds test off (the ablation) predictions may be anything finite, but still
    never NaN or inf, in the set or out of it."""
    config.q_bounds = False
    h = Hedger(config, N_ACTIONS)
    s, actions, rewards, terminal = data
    for t in range(len(actions)):
        p = h.update(s[t], int(actions[t]), float(rewards[t]), s[t + 1], bool(terminal[t]))
        assert math.isfinite(p.q)
        assert np.all(np.isfinite(h.values)), "NaN or inf entered the training set"
    assert np.all(np.isfinite(h.q_values(s[-1])))
