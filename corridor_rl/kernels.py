"""HEDGER's arithmetic as numba kernels: Algorithm 1 on a candidate set, batched over actions,
and Algorithm 2's update. They run 13 times per training step, so they avoid LAPACK calls
(whose overhead dominates 5×5 systems), Python objects and per-call allocations.

Both neighbour indexes feed these kernels the same candidates in the same order, so the fast
index and brute force give bitwise-identical predictions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

OK, TOO_FEW, SINGULAR, OUTSIDE_HULL, OUT_OF_BOUNDS = range(5)
P = 5  # regression parameters: 4 inputs + intercept
CHUNK = 16  # points per chunk of a grid bucket's chain
SUBDIV = 3  # grid cells per radius D along each coordinate

# Every compiled function lives in this one file: numba's cache only notices changes to the file
# that holds a function, so a kernel calling into another module could run stale code.


# -- neighbour search (see neighbors.py) ------------------------------------------------------


@njit(cache=True, inline="always")
def _cell(v, cell_side, cells_per_dim):
    c = int(v / cell_side)
    if c < 0:
        return 0
    if c >= cells_per_dim:
        return cells_per_dim - 1
    return c


@njit(cache=True, inline="always")
def _gap(v, cell, cell_side):
    """Distance from v to the nearest point of cell number `cell` along one coordinate."""
    lo = cell * cell_side
    if v < lo:
        return lo - v
    hi = lo + cell_side
    return v - hi if v > hi else 0.0


@njit(cache=True, inline="always")
def _bucket(c0, c1, c2, cells_per_dim, n_buckets):
    if cells_per_dim * cells_per_dim * cells_per_dim <= n_buckets:  # one bucket per cell
        return (c0 * cells_per_dim + c1) * cells_per_dim + c2
    return ((c0 * 73856093) ^ (c1 * 19349663) ^ (c2 * 83492791)) % n_buckets


@njit(cache=True)
def grid_insert(bucket_head, bucket_tail, chunk_points, chunk_ids, chunk_len, chunk_next,
                n_chunks, i, x, cell_side, cells_per_dim, n_buckets):  # fmt: skip
    b = _bucket(_cell(x[0], cell_side, cells_per_dim), _cell(x[1], cell_side, cells_per_dim),
                _cell(x[2], cell_side, cells_per_dim), cells_per_dim, n_buckets)  # fmt: skip
    c = bucket_tail[b]
    if c == -1 or chunk_len[c] == CHUNK:
        new = n_chunks[0]
        n_chunks[0] += 1
        chunk_len[new] = 0
        chunk_next[new] = -1
        if c == -1:
            bucket_head[b] = new
        else:
            chunk_next[c] = new
        bucket_tail[b] = new
        c = new
    k = chunk_len[c]
    for r in range(4):
        chunk_points[c, k, r] = x[r]
    chunk_ids[c, k] = i
    chunk_len[c] = k + 1


@njit(cache=True, inline="always")
def _partial_d2(p0, p1, p2, s0, s1, s2):
    """Squared distance over the three state coordinates; the action term is added last."""
    d0 = p0 - s0
    d1 = p1 - s1
    d2 = p2 - s2
    return (d0 * d0 + d1 * d1) + d2 * d2


@njit(cache=True)
def brute_candidates(points, n, x0, x1, x2, x3, radius2):
    """Brute force, the reference: every point's distance to the one query (x0, x1, x2, x3).
    Returns the neighbours' indices (ascending) and their partial squared distances."""
    keep = np.empty(n, dtype=np.int64)
    part = np.empty(n, dtype=np.float64)
    m = 0
    for i in range(n):
        p = _partial_d2(points[i, 0], points[i, 1], points[i, 2], x0, x1, x2)
        da = points[i, 3] - x3
        if p + da * da < radius2:
            keep[m] = i
            part[m] = p
            m += 1
    return keep[:m], part[:m]


# ctz for 64-bit words by de Bruijn multiplication (numba has no count-trailing-zeros).
_DEBRUIJN_INT = 0x03F79D71B4CB0A89
_DEBRUIJN = np.uint64(_DEBRUIJN_INT)
_DEBRUIJN_TABLE = np.zeros(64, dtype=np.int64)
for _k in range(64):
    _DEBRUIJN_TABLE[(((1 << _k) * _DEBRUIJN_INT) & 0xFFFFFFFFFFFFFFFF) >> 58] = _k


@njit(cache=True)
def gather_candidates(points, n, s0, s1, s2, radius2, bucket_head, chunk_points,
                      chunk_ids, chunk_len, chunk_next, marks, scratch, cell_side,
                      cells_per_dim, n_buckets):  # fmt: skip
    """Grid: indices (ascending) of the first n points with partial d² < D², and those d²,
    for every action at the state (s0, s1, s2) at once."""
    # The cells within SUBDIV of the query's cell in each coordinate, less those whose nearest
    # point is already D or more away.
    # A small margin keeps points at exactly D (up to rounding) among the cells looked at; the
    # exact test below decides.
    reach = math.sqrt(radius2) * (1.0 + 1e-9) + 1e-12
    hashed = cells_per_dim * cells_per_dim * cells_per_dim > n_buckets
    buckets = np.empty((2 * SUBDIV + 2) ** 3, dtype=np.int64)
    nb = 0
    for k0 in range(_cell(s0 - reach, cell_side, cells_per_dim),
                    _cell(s0 + reach, cell_side, cells_per_dim) + 1):  # fmt: skip
        g0 = _gap(s0, k0, cell_side)
        for k1 in range(_cell(s1 - reach, cell_side, cells_per_dim),
                        _cell(s1 + reach, cell_side, cells_per_dim) + 1):  # fmt: skip
            g1 = _gap(s1, k1, cell_side)
            for k2 in range(_cell(s2 - reach, cell_side, cells_per_dim),
                            _cell(s2 + reach, cell_side, cells_per_dim) + 1):  # fmt: skip
                g2 = _gap(s2, k2, cell_side)
                if g0 * g0 + g1 * g1 + g2 * g2 >= reach * reach:
                    continue
                if nb == buckets.shape[0]:  # numba checks no bounds: never write past the end
                    raise RuntimeError("grid query spans more cells than SUBDIV allows")
                buckets[nb] = _bucket(k0, k1, k2, cells_per_dim, n_buckets)
                nb += 1
    if hashed:  # several cells may share a bucket: walk each bucket once
        buckets[:nb].sort()
    # Mark every candidate in the bitset, keeping its distance in the dense scratch array.
    m = 0
    lowest = n
    highest = -1
    for j in range(nb):
        if hashed and j > 0 and buckets[j] == buckets[j - 1]:
            continue
        c = bucket_head[buckets[j]]
        while c != -1:
            for k in range(chunk_len[c]):
                i = chunk_ids[c, k]
                if i >= n:
                    continue
                p = _partial_d2(chunk_points[c, k, 0], chunk_points[c, k, 1],
                                chunk_points[c, k, 2], s0, s1, s2)  # fmt: skip
                if p < radius2:
                    marks[i >> 6] |= np.uint64(1) << np.uint64(i & 63)
                    scratch[i] = p
                    m += 1
                    lowest = min(lowest, i)
                    highest = max(highest, i)
            c = chunk_next[c]
    keep = np.empty(m, dtype=np.int64)
    part = np.empty(m, dtype=np.float64)
    if m == 0:
        return keep, part
    # Read the marks back in index order, clearing them for the next query.
    k = 0
    for word in range(lowest >> 6, (highest >> 6) + 1):
        bits = marks[word]
        marks[word] = np.uint64(0)
        while bits != np.uint64(0):
            low_bit = bits & (~bits + np.uint64(1))
            i = (word << 6) + _DEBRUIJN_TABLE[(low_bit * _DEBRUIJN) >> np.uint64(58)]
            keep[k] = i
            part[k] = scratch[i]
            k += 1
            bits ^= low_bit
    return keep, part


# -- linear algebra and Algorithms 1 and 2 ---------------------------------------------------


@njit(cache=True, inline="always")
def _cholesky(a, low):
    """Lower Cholesky factor of the P×P symmetric matrix a into low; False if not PD."""
    for i in range(P):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
    return True


@njit(cache=True, inline="always")
def _invert_lower(low, inv):
    """inv = low⁻¹ for a lower-triangular P×P matrix."""
    for j in range(P):
        inv[j, j] = 1.0 / low[j, j]
        for i in range(j + 1, P):
            s = 0.0
            for k in range(j, i):
                s -= low[i, k] * inv[k, j]
            inv[i, j] = s / low[i, i]
        for i in range(j):
            inv[i, j] = 0.0


@njit(cache=True, inline="always")
def _lower_norm2(inv, z0, z1, z2, z3):
    """‖inv·(z, 1)‖², which is (z, 1)' M (z, 1) when M = inv'inv."""
    total = 0.0
    for r in range(P):
        s = inv[r, 4]
        s += inv[r, 0] * z0
        s += inv[r, 1] * z1
        s += inv[r, 2] * z2
        s += inv[r, 3] * z3
        total += s * s
    return total


@njit(cache=True)
def reciprocal_condition(a, low, inv):
    """1-norm reciprocal condition number of SPD a, 1 / (‖a‖₁ ‖a⁻¹‖₁) as LAPACK defines it,
    from its Cholesky factor (low) and that factor's inverse (inv); a⁻¹ = inv'·inv."""
    norm_a = 0.0
    norm_inv = 0.0
    for c in range(P):
        col_a = 0.0
        col_inv = 0.0
        for r in range(P):
            col_a += abs(a[r, c])
            s = 0.0
            for k in range(P):
                s += inv[k, r] * inv[k, c]
            col_inv += abs(s)
        norm_a = max(norm_a, col_a)
        norm_inv = max(norm_inv, col_inv)
    return 1.0 / (norm_a * norm_inv)


# fmt: off
# -- sums over neighbour sets -------------------------------------------------------------------
# A prediction needs 35 running sums over its neighbours: X'X (for the hull), X'WX and X'Wq (for
# the fit). The 12 queries of a batch share their state, so a point's weight factors as
# w = exp(-p/h²)·exp(-(a_i - a)²/h²), with p its squared distance over the state coordinates.
# A point whose action input is one of the actions (its group g) is a neighbour of a contiguous
# range [lo, hi] of actions around g; points with the same (g, lo, hi) form a bin, whose sums of
# exp(-p/h²)-weighted terms are made once and shared by every action in the range, each scaling
# them by exp(-(a_g - a)²/h²). A single query puts its neighbours into the same bins in the same
# (index) order and combines the bins in the same order, so it gives bit for bit what the batch
# gives, with either index. Points off the action grid are summed per query.
NS = 35  # per bin: X'X's upper triangle (14) and count, X'EX's (14) and Σe, X'Eq (5)


@njit(cache=True, inline="always")
def _add_point(s, p0, p1, p2, p3, q, e):
    s[0] += p0 * p0
    s[1] += p0 * p1
    s[2] += p0 * p2
    s[3] += p0 * p3
    s[4] += p0
    s[5] += p1 * p1
    s[6] += p1 * p2
    s[7] += p1 * p3
    s[8] += p1
    s[9] += p2 * p2
    s[10] += p2 * p3
    s[11] += p2
    s[12] += p3 * p3
    s[13] += p3
    s[14] += 1.0
    e0 = e * p0
    e1 = e * p1
    e2 = e * p2
    e3 = e * p3
    s[15] += e0 * p0
    s[16] += e0 * p1
    s[17] += e0 * p2
    s[18] += e0 * p3
    s[19] += e0
    s[20] += e1 * p1
    s[21] += e1 * p2
    s[22] += e1 * p3
    s[23] += e1
    s[24] += e2 * p2
    s[25] += e2 * p3
    s[26] += e2
    s[27] += e3 * p3
    s[28] += e3
    s[29] += e
    s[30] += e0 * q
    s[31] += e1 * q
    s[32] += e2 * q
    s[33] += e3 * q
    s[34] += e * q


@njit(cache=True)
def action_reach(action_inputs, radius2):
    """(spacing, reach): the actions' even spacing, and how many actions apart a point and a
    query can be and still be neighbours."""
    n_act = action_inputs.shape[0]
    spacing = (action_inputs[n_act - 1] - action_inputs[0]) / (n_act - 1)
    return spacing, min(int(math.sqrt(radius2) / spacing) + 1, n_act - 1)


@njit(cache=True, inline="always")
def _group(aj, action_inputs, spacing):
    """The action whose input is exactly aj, or -1 for a point off the action grid."""
    k = int(round((aj - action_inputs[0]) / spacing))
    if 0 <= k < action_inputs.shape[0] and action_inputs[k] == aj:
        return k
    return -1


@njit(cache=True, inline="always")
def _bin_of(p, g, action_inputs, radius2, reach):
    """The bin of an on-grid point: the range of actions it is a neighbour of, found with the
    very test d² = p + (a_g - a)² < D²; |a_g - a| only grows away from g, so the range ends at
    the first failure on each side."""
    n_act = action_inputs.shape[0]
    ag = action_inputs[g]
    lo = g
    while lo > 0:
        da = ag - action_inputs[lo - 1]
        if not p + da * da < radius2:
            break
        lo -= 1
    hi = g
    while hi < n_act - 1:
        da = ag - action_inputs[hi + 1]
        if not p + da * da < radius2:
            break
        hi += 1
    if g - lo > reach or hi - g > reach:  # numba checks no bounds: never index past the end
        raise RuntimeError("a neighbour's action range exceeds the reach")
    return (g * (reach + 1) + (g - lo)) * (reach + 1) + (hi - g)


@njit(cache=True)
def _binned(cx, cq, cp, keep, action_inputs, radius2, h2, use_bins):
    """Sort the kept candidates into bins (sums, first member, next member) and list the
    off-grid ones (all of them without use_bins); all in index order."""
    n_act = action_inputs.shape[0]
    spacing, reach = action_reach(action_inputs, radius2)
    n_bins = n_act * (reach + 1) * (reach + 1)
    sums = np.zeros((n_bins, NS))
    first = np.full(n_bins, -1, dtype=np.int64)
    last = np.empty(n_bins, dtype=np.int64)
    nxt = np.empty(cp.shape[0], dtype=np.int64)
    off = np.empty(cp.shape[0], dtype=np.int64)
    n_off = 0
    for j in range(cp.shape[0]):
        if not keep[j]:
            continue
        g = _group(cx[j, 3], action_inputs, spacing) if use_bins else -1
        if g < 0:
            off[n_off] = j
            n_off += 1
            continue
        b = _bin_of(cp[j], g, action_inputs, radius2, reach)
        _add_point(sums[b], cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3], cq[j], math.exp(-cp[j] / h2))
        nxt[j] = -1
        if first[b] == -1:
            first[b] = j
        else:
            nxt[last[b]] = j
        last[b] = j
    return sums, first, nxt, off[:n_off], reach


@njit(cache=True)
def _query_sums(a, xa, cx, cq, cp, action_inputs, radius2, h2, sums, first, off, reach, total):
    """total = the 35 sums over the neighbours of query action a (input xa; a = -1 when xa is
    off the grid): its bins in a fixed order, each scaled by exp(-(a_g - xa)²/h²), then the
    off-grid neighbours, each with its own weight."""
    total[:] = 0.0
    if a >= 0:
        n_act = action_inputs.shape[0]
        for g in range(max(a - reach, 0), min(a + reach, n_act - 1) + 1):
            da = action_inputs[g] - xa
            f = math.exp(-(da * da) / h2)
            for dl in range(max(g - a, 0), reach + 1):
                for dh in range(max(a - g, 0), reach + 1):
                    b = (g * (reach + 1) + dl) * (reach + 1) + dh
                    if first[b] == -1:
                        continue
                    s = sums[b]
                    for k in range(15):
                        total[k] += s[k]
                    for k in range(15, NS):
                        total[k] += f * s[k]
    if off.shape[0] > 0:
        extra = np.zeros(NS)
        for j in off:
            da = cx[j, 3] - xa
            if cp[j] + da * da < radius2:
                w = math.exp(-cp[j] / h2) * math.exp(-(da * da) / h2)
                _add_point(extra, cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3], cq[j], w)
        for k in range(NS):
            total[k] += extra[k]


@njit(cache=True)
def _inside_hull(a, xa, x0, x1, x2, inv, cx, cp, action_inputs, radius2, first, nxt, off,
                 reach):
    """Step 3: x̃'Mx̃ <= max_i of the hat matrix's diagonal, so the first neighbour whose
    leverage reaches x̃'Mx̃ settles it, in whatever order they are visited."""
    lev = _lower_norm2(inv, x0, x1, x2, xa)
    if a >= 0:
        n_act = action_inputs.shape[0]
        for g in range(max(a - reach, 0), min(a + reach, n_act - 1) + 1):
            for dl in range(max(g - a, 0), reach + 1):
                for dh in range(max(a - g, 0), reach + 1):
                    j = first[(g * (reach + 1) + dl) * (reach + 1) + dh]
                    while j != -1:
                        if _lower_norm2(inv, cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3]) >= lev:
                            return True
                        j = nxt[j]
    for j in off:
        da = cx[j, 3] - xa
        if cp[j] + da * da < radius2:
            if _lower_norm2(inv, cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3]) >= lev:
                return True
    return False


@njit(cache=True)
def lwr_predict(a, xa, x0, x1, x2, cx, cq, cp, action_inputs, radius2, h2, min_points, rcond,
                q_min, q_max, use_ivh, use_bounds, q_default, sums, first, nxt, off, reach,
                total, work):
    """Algorithm 1 for query action a (input xa) at state (x0, x1, x2), on binned candidates.
    Returns (q, reason)."""
    _query_sums(a, xa, cx, cq, cp, action_inputs, radius2, h2, sums, first, off, reach, total)
    t = total
    # Step 1: fewer than k neighbours.
    if int(t[14]) < min_points:
        return q_default, TOO_FEW
    xtx = work[0]
    xtwx = work[1]
    low = work[2]
    inv = work[3]
    _fill_symmetric(xtx, t, 0)
    _fill_symmetric(xtwx, t, 15)
    # Step 2: M = (X'X)⁻¹ = inv'inv with inv = L⁻¹; singular when badly conditioned.
    if not _cholesky(xtx, low):
        return q_default, SINGULAR
    _invert_lower(low, inv)
    if reciprocal_condition(xtx, low, inv) < rcond:
        return q_default, SINGULAR
    # Step 3: the independent variable hull.
    if use_ivh and not _inside_hull(a, xa, x0, x1, x2, inv, cx, cp, action_inputs, radius2,
                                    first, nxt, off, reach):
        return q_default, OUTSIDE_HULL
    # Step 4: weighted least squares of q on X, by Cholesky of X'WX.
    if not _cholesky(xtwx, low):
        return q_default, SINGULAR
    beta = work[4, 0]
    for r in range(P):
        s = t[30 + r]
        for k in range(r):
            s -= low[r, k] * beta[k]
        beta[r] = s / low[r, r]
    for r in range(P - 1, -1, -1):
        s = beta[r]
        for k in range(r + 1, P):
            s -= low[k, r] * beta[k]
        beta[r] = s / low[r, r]
    q = beta[4] + beta[0] * x0 + beta[1] * x1 + beta[2] * x2 + beta[3] * xa
    if not math.isfinite(q):  # never let NaN or inf reach the training set
        return q_default, SINGULAR
    # Step 5: the Q bounds.
    if use_bounds and (q < q_min or q > q_max):
        return q_default, OUT_OF_BOUNDS
    return q, OK


@njit(cache=True, inline="always")
def _fill_symmetric(a, t, o):
    """a = the symmetric 5×5 matrix whose upper triangle, row by row, is t[o:o+15]."""
    k = o
    for r in range(P):
        for c in range(r, P):
            a[r, c] = t[k]
            a[c, r] = t[k]
            k += 1


@njit(cache=True)
def _contiguous(points, values, cand):
    """The candidates' inputs and values, copied next to each other for the per-query passes."""
    c = cand.shape[0]
    cx = np.empty((c, 4))
    cq = np.empty(c)
    for j in range(c):
        i = cand[j]
        cx[j, 0] = points[i, 0]
        cx[j, 1] = points[i, 1]
        cx[j, 2] = points[i, 2]
        cx[j, 3] = points[i, 3]
        cq[j] = values[i]
    return cx, cq


@njit(cache=True)
def q_values_kernel(points, values, n, s0, s1, s2, action_inputs, use_grid, bucket_head,
                    chunk_points, chunk_ids, chunk_len, chunk_next, marks, scratch, cell_side,
                    cells_per_dim, n_buckets, radius2, h2, min_points, rcond, q_min, q_max,
                    use_ivh, use_bounds, q_default):
    """Q at one state for every action, with the reasons, and (grid only) the candidates
    (indices, inputs, partial squared distances) from which `neighbors_and_weights` gives any
    action's neighbours. The grid gathers once for all actions and bins the candidates once;
    brute force, the reference, scans every point for every query."""
    n_act = action_inputs.shape[0]
    q = np.empty(n_act)
    reasons = np.empty(n_act, dtype=np.int64)
    work = np.empty((5, P, P))
    total = np.empty(NS)
    if use_grid:
        cand, part = gather_candidates(points, n, s0, s1, s2, radius2, bucket_head,
                                       chunk_points, chunk_ids, chunk_len, chunk_next, marks,
                                       scratch, cell_side, cells_per_dim, n_buckets)
        cx, cq = _contiguous(points, values, cand)
        keep = np.ones(cand.shape[0], dtype=np.bool_)
        sums, first, nxt, off, reach = _binned(cx, cq, part, keep, action_inputs, radius2, h2,
                                               True)
        for a in range(n_act):
            q[a], reasons[a] = lwr_predict(a, action_inputs[a], s0, s1, s2, cx, cq, part,
                                           action_inputs, radius2, h2, min_points, rcond,
                                           q_min, q_max, use_ivh, use_bounds, q_default, sums,
                                           first, nxt, off, reach, total, work)
        return q, reasons, cand, cx, part
    for a in range(n_act):
        x = np.array([s0, s1, s2, action_inputs[a]])
        q[a], reasons[a], _, _ = single_query(points, values, x, brute_candidates(
            points, n, s0, s1, s2, action_inputs[a], radius2), action_inputs, radius2, h2,
            min_points, rcond, q_min, q_max, use_ivh, use_bounds, q_default)
    # Brute force keeps no shared candidates: its batch cannot stand in for a later query.
    return q, reasons, np.empty(0, dtype=np.int64), np.empty((0, 4)), np.empty(0)


@njit(cache=True)
def single_query(points, values, x, candidates, action_inputs, radius2, h2, min_points, rcond,
                 q_min, q_max, use_ivh, use_bounds, q_default):
    """One query on its candidates: (q, reason, neighbour indices, weights); no neighbours on
    a fallback. Its neighbours go through the same bins as in a batch."""
    cand, part = candidates
    cx, cq = _contiguous(points, values, cand)
    keep = np.empty(cand.shape[0], dtype=np.bool_)
    for j in range(cand.shape[0]):
        da = cx[j, 3] - x[3]
        keep[j] = part[j] + da * da < radius2  # step 1: strictly closer than D
    spacing, _ = action_reach(action_inputs, radius2)
    a = _group(x[3], action_inputs, spacing)  # -1 off the grid: every neighbour on its own
    sums, first, nxt, off, reach = _binned(cx, cq, part, keep, action_inputs, radius2, h2, a >= 0)
    q, reason = lwr_predict(a, x[3], x[0], x[1], x[2], cx, cq, part, action_inputs, radius2,
                            h2, min_points, rcond, q_min, q_max, use_ivh, use_bounds, q_default,
                            sums, first, nxt, off, reach, np.empty(NS), np.empty((5, P, P)))
    if reason != OK:
        return q, reason, np.empty(0, dtype=np.int64), np.empty(0)
    idx, w = neighbors_and_weights(cand, cx, part, x[3], radius2, h2)
    return q, reason, idx, w


@njit(cache=True)
def neighbors_and_weights(cand, cx, part, xa, radius2, h2):
    """The neighbours of query action input xa among the candidates, in insertion order, with
    the weights the fit used, exp(-p/h²)·exp(-(a_i - xa)²/h²), for Algorithm 2's step 5."""
    m = 0
    idx = np.empty(cand.shape[0], dtype=np.int64)
    w = np.empty(cand.shape[0])
    for j in range(cand.shape[0]):
        da = cx[j, 3] - xa
        if part[j] + da * da < radius2:
            idx[m] = cand[j]
            w[m] = math.exp(-part[j] / h2) * math.exp(-(da * da) / h2)
            m += 1
    return idx[:m], w[:m]


@njit(cache=True)
def predict_kernel(points, values, n, x, use_grid, bucket_head, chunk_points, chunk_ids,
                   chunk_len, chunk_next, marks, scratch, cell_side, cells_per_dim, n_buckets,
                   radius2, h2, min_points, rcond, q_min, q_max, use_ivh, use_bounds, q_default,
                   action_inputs):
    """One query: (q, reason, neighbour indices, weights); no neighbours on a fallback."""
    if use_grid:
        candidates = gather_candidates(points, n, x[0], x[1], x[2], radius2, bucket_head,
                                       chunk_points, chunk_ids, chunk_len, chunk_next, marks,
                                       scratch, cell_side, cells_per_dim, n_buckets)
    else:
        candidates = brute_candidates(points, n, x[0], x[1], x[2], x[3], radius2)
    return single_query(points, values, x, candidates, action_inputs, radius2, h2, min_points,
                        rcond, q_min, q_max, use_ivh, use_bounds, q_default)


@njit(cache=True)
def train_step_kernel(points, values, n, x, t0, t1, t2, terminal, reward, alpha, gamma,
                      action_inputs, reason_counts, batch, use_grid, bucket_head, chunk_points,
                      chunk_ids, chunk_len, chunk_next, marks, scratch, cell_side,
                      cells_per_dim, n_buckets, radius2, h2, min_points, rcond, q_min, q_max,
                      use_ivh, use_bounds, q_default):
    """Algorithm 2 steps 2-5; writes the new point at row n (the caller makes room first).
    `batch` = (usable, action, q, reasons, cand, cx, part): the grid's batch at s on this very
    training set and these bounds, when the policy just made one; it gives q_t exactly."""
    # Step 2: q' = max_a' Q(s', a'), or 0 at a terminal state.
    q_next = 0.0
    if not terminal:
        qs, rs, _, _, _ = q_values_kernel(points, values, n, t0, t1, t2, action_inputs, use_grid,
                                 bucket_head, chunk_points, chunk_ids, chunk_len, chunk_next,
                                 marks, scratch, cell_side, cells_per_dim, n_buckets, radius2,
                                 h2, min_points, rcond, q_min, q_max, use_ivh, use_bounds,
                                 q_default)
        q_next = qs.max()
        for r in rs:
            reason_counts[r] += 1
    # Step 3: q_t with the neighbours and weights it used.
    usable, action, batch_q, batch_reasons, cand, cx, part = batch
    if usable:
        q_t = batch_q[action]
        reason = batch_reasons[action]
        if reason == OK:
            idx, w = neighbors_and_weights(cand, cx, part, x[3], radius2, h2)
        else:
            idx, w = np.empty(0, dtype=np.int64), np.empty(0)
    else:
        q_t, reason, idx, w = predict_kernel(points, values, n, x, use_grid, bucket_head,
                                             chunk_points, chunk_ids, chunk_len, chunk_next,
                                             marks, scratch, cell_side, cells_per_dim,
                                             n_buckets, radius2, h2, min_points, rcond, q_min,
                                             q_max, use_ivh, use_bounds, q_default,
                                             action_inputs)
    reason_counts[reason] += 1
    # Step 4: the new point.
    q_new = q_t + alpha * (reward + gamma * q_next - q_t)
    for r in range(4):
        points[n, r] = x[r]
    values[n] = q_new
    # Step 5: pull each neighbour towards q_new by its own weight (none if q_t fell back).
    for j in range(idx.shape[0]):
        i = idx[j]
        values[i] += alpha * w[j] * (q_new - values[i])
    return q_t, reason, idx, w
# fmt: on
