"""Fitted Q iteration over (s, a), planned once (the value ladder's Rung 2, docs/design.md §7).

A sweep of `kernels.backups` predicts Q̂(s'_i, a') for every stored transition i and action a',
and a ladder runs up to a hundred sweeps over the same points. Only the values change between
sweeps: each query's neighbours, weights, X'X, hull test and the Cholesky factor of X'WX are the
same every time. So `plan` does those once, and `sweep` redoes only what the values enter, the
right-hand side X'Wq, with the same terms added in the same order as `_binned` and
`_query_sums`, and solves with the kept factor as `_fit` does: every target is bit for bit
`kernels.backups`'s (tests/test_ladder_plan.py). A state whose candidates include a point off
the action grid, or a set too large to keep (`MAX_CANDIDATES`), is predicted as before.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from corridor_rl.kernels import (
    N_INPUTS,
    OUTSIDE_HULL,
    SINGULAR,
    TOO_FEW,
    P,
    _binned,
    _cholesky,
    _factor,
    _fill_symmetric,
    _group,
    _inside_hull,
    _query_sums,
    _scratch,
    _solve_cholesky,
    action_factor,
    gather_candidates,
    predict_actions,
    q_bounds,
    state_candidates,
    state_factor,
)

MAX_CANDIDATES = 40_000_000  # about 0.6 GB kept; a larger set is swept as before
SOLVE = -1  # a query whose fit is solved each sweep (else its fallback reason)
UNPLANNED = -2  # a state predicted by `predict_actions` each sweep


class Plan(NamedTuple):
    """What every sweep shares. Per state i: its candidates cand_ids/cand_e/cand_bin between
    starts[i] and starts[i+1] (index order; e their state factor), which bins hold any
    (filled), and per action its status (SOLVE, a reason, or UNPLANNED for the whole state)
    and X'WX's Cholesky factor. factors[a, g]: the action factor between action inputs."""

    starts: np.ndarray
    cand_ids: np.ndarray
    cand_e: np.ndarray
    cand_bin: np.ndarray
    filled: np.ndarray
    status: np.ndarray
    lows: np.ndarray
    factors: np.ndarray


@njit(cache=True, error_model="numpy")
def candidate_count(model, states, terminal):
    """How many candidates a plan would keep (the grid's search alone, no sums)."""
    store, index, params = model
    total = 0
    for i in range(states.shape[0]):
        if not terminal[i]:
            s = (states[i, 0], states[i, 1], states[i, 2])
            total += gather_candidates(store, index, s, params.radius2, params.scales)[0].shape[0]
    return total


@njit(cache=True, error_model="numpy")
def plan(model, states, terminal, total):
    """Each state's candidates and bins, and each query's fallback or factor, as `_lwr` finds
    them: steps 1-3 and step 4's factorisation, which no value enters."""
    store, index, params = model
    xs = params.action_inputs
    n_act, reach = xs.shape[0], params.reach
    n_bins = n_act * (reach + 1) * (reach + 1)
    n = states.shape[0]
    starts = np.zeros(n + 1, dtype=np.int64)
    cand_ids = np.empty(total, dtype=np.int64)
    cand_e = np.empty(total)
    cand_bin = np.empty(total, dtype=np.int64)
    filled = np.zeros((n, n_bins), dtype=np.bool_)
    status = np.full((n, n_act), UNPLANNED, dtype=np.int64)
    lows = np.zeros((n, n_act, P, P))
    factors = np.empty((n_act, n_act))
    for a in range(n_act):
        for g in range(n_act):
            factors[a, g] = action_factor(xs[g] - xs[a], params.h2, params.scales)
    mats, rows = _scratch()
    xtx, xtwx, low, inv = mats[0], mats[1], mats[2], mats[3]
    k = 0
    for i in range(n):
        starts[i] = k
        if terminal[i] or n_act < 2 or not index.use_grid:
            starts[i + 1] = k
            continue
        s = (states[i, 0], states[i, 1], states[i, 2])
        cands = state_candidates(store, index, s, params.radius2, params.scales)
        bins = _binned(cands, params)
        on_grid = bins.off.shape[0] == 0
        for j in range(n_act):
            on_grid = on_grid and _group(xs[j], params) == j
        if not on_grid:
            starts[i + 1] = k
            continue
        c = cands.ids.shape[0]
        for b in range(n_bins):
            filled[i, b] = bins.first[b] != -1
            m = bins.first[b]
            while m != -1:
                cand_bin[k + m] = b
                m = bins.nxt[m]
        for m in range(c):
            cand_ids[k + m] = cands.ids[m]
            cand_e[k + m] = state_factor(cands.part[m], params.h2)
        k += c
        starts[i + 1] = k
        for j in range(n_act):
            total_ = _query_sums(cands, bins, j, xs[j], params, rows[0], rows[1])
            if int(total_[14]) < params.min_points:
                status[i, j] = TOO_FEW
                continue
            _fill_symmetric(xtx, total_, 0)
            _fill_symmetric(xtwx, total_, 15)
            if not _factor(xtx, low, inv, params):
                status[i, j] = SINGULAR
            elif params.use_ivh and not _inside_hull(cands, bins, s, j, xs[j], params, inv):
                status[i, j] = OUTSIDE_HULL
            elif not _cholesky(xtwx, low):
                status[i, j] = SINGULAR
            else:
                status[i, j] = SOLVE
                lows[i, j, :, :] = low
    return Plan(starts, cand_ids, cand_e, cand_bin, filled, status, lows, factors)


@njit(cache=True, error_model="numpy")
def sweep(model, plan, states, rewards, terminal, gamma):
    """One sweep of fitted Q iteration on the current values: `kernels.backups`'s targets."""
    store, _, params = model
    xs, reach = params.action_inputs, params.reach
    n_act = xs.shape[0]
    q_min, q_max = q_bounds(store, params)
    acc = np.zeros((plan.filled.shape[1], 5))
    rhs = np.empty(P)
    beta = np.empty(P)
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = rewards[i]
        if terminal[i]:
            continue
        s = (states[i, 0], states[i, 1], states[i, 2])
        if plan.status[i, 0] == UNPLANNED:
            out[i] += gamma * predict_actions(model, s, xs).q.max()
            continue
        # The bins' X'Wq sums, `_add_point`'s last five, over their members in index order.
        for b in range(acc.shape[0]):
            if plan.filled[i, b]:
                acc[b, :] = 0.0
        for m in range(plan.starts[i], plan.starts[i + 1]):
            b, e, c = plan.cand_bin[m], plan.cand_e[m], plan.cand_ids[m]
            qv = store.values[c]
            acc[b, 0] += (e * store.points[c, 0]) * qv
            acc[b, 1] += (e * store.points[c, 1]) * qv
            acc[b, 2] += (e * store.points[c, 2]) * qv
            acc[b, 3] += (e * store.points[c, 3]) * qv
            acc[b, 4] += e * qv
        best = -np.inf
        for a in range(n_act):
            q = params.q_default
            if plan.status[i, a] == SOLVE:
                rhs[:] = 0.0  # `_query_sums`'s bins in its order, each scaled by its factor
                for g in range(max(a - reach, 0), min(a + reach, n_act - 1) + 1):
                    f = plan.factors[a, g]
                    for dl in range(max(g - a, 0), reach + 1):
                        for dh in range(max(a - g, 0), reach + 1):
                            b = (g * (reach + 1) + dl) * (reach + 1) + dh
                            if plan.filled[i, b]:
                                for r in range(5):
                                    rhs[r] += f * acc[b, r]
                q = _solved(plan.lows[i, a], rhs, beta, s, xs[a], params, q_min, q_max)
            best = max(best, q)
        out[i] += gamma * best
    return out


@njit(cache=True, error_model="numpy")
def _solved(low, rhs, beta, s, xa, params, q_min, q_max):
    """`_fit` after its factorisation: x̃'β, then the finite check and the Q bounds."""
    beta = _solve_cholesky(low, rhs, beta)
    z = (s[0], s[1], s[2], xa)
    q = beta[N_INPUTS]
    for r in range(N_INPUTS):
        q += beta[r] * z[r]
    if not np.isfinite(q):
        return params.q_default
    if params.use_bounds and (q < q_min or q > q_max):
        return params.q_default
    return q
