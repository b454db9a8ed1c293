"""Fixed-radius neighbour search for HEDGER: a hashed uniform grid, and brute force as reference.

Both give exactly the same neighbour sets in the same (insertion) order, because both test every
candidate with the same arithmetic: d² = ((dx₀² + dx₁²) + dx₂²) + dx₃² < D². The grid only decides
which points are looked at. Its cells have side D, so every point closer than D to a query lies in
one of the 3⁴ cells around the query's cell; cells are hashed into a fixed table of buckets, so
even a tiny bandwidth needs no more memory than a large one, and an insertion is O(1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

INDEX_KINDS = ("grid", "brute")
_EMPTY = -1


class NeighborIndex:
    """Where the training points are, for radius-D queries. One `insert` per new point."""

    def __init__(self, kind: str, radius: float, n_buckets: int = 1 << 16):
        if kind not in INDEX_KINDS:
            raise ValueError(f"agent.index={kind!r}: must be one of {', '.join(INDEX_KINDS)}")
        if not radius > 0:
            raise ValueError(f"radius={radius}: must be > 0")
        self.kind = kind
        self.radius = float(radius)
        self.radius2 = self.radius * self.radius
        # Cells of side ≥ D over [0, 1]; the last cell also holds coordinates equal to 1.
        self.cells_per_dim = max(1, int(math.floor(1.0 / self.radius)))
        self.cell_side = 1.0 / self.cells_per_dim
        self.n_buckets = int(min(n_buckets, self.cells_per_dim**4))
        self.head = np.full(self.n_buckets, _EMPTY, dtype=np.int64)
        self.tail = np.full(self.n_buckets, _EMPTY, dtype=np.int64)
        self.next = np.full(1024, _EMPTY, dtype=np.int64)

    @property
    def use_grid(self) -> bool:
        return self.kind == "grid"

    def insert(self, i: int, x: np.ndarray) -> None:
        """Register point number i (points are inserted in order 0, 1, 2, ...)."""
        if not self.use_grid:
            return
        if i >= len(self.next):
            grown = np.full(2 * len(self.next), _EMPTY, dtype=np.int64)
            grown[: len(self.next)] = self.next
            self.next = grown
        grid_insert(self.head, self.tail, self.next, i, x, self.cell_side, self.cells_per_dim)

    def query(self, points: np.ndarray, n: int, x: np.ndarray) -> np.ndarray:
        """Indices of the first n points strictly closer than D to x, in insertion order."""
        idx, partial = self.candidates(points, n, x[:3], x[3], x[3])
        d2 = partial + (points[idx, 3] - x[3]) ** 2
        return idx[d2 < self.radius2]

    def candidates(self, points, n, state, a_lo, a_hi):
        """Points within D of `state` in the first three coordinates whose action coordinate lies
        within D of [a_lo, a_hi], sorted by index, with their partial squared distances."""
        return gather_candidates(
            points,
            n,
            state[0],
            state[1],
            state[2],
            a_lo,
            a_hi,
            self.radius2,
            self.use_grid,
            self.head,
            self.next,
            self.cell_side,
            self.cells_per_dim,
            self.n_buckets,
        )


@njit(cache=True, inline="always")
def _cell(v, cell_side, cells_per_dim):
    c = int(v / cell_side)
    if c < 0:
        return 0
    if c >= cells_per_dim:
        return cells_per_dim - 1
    return c


@njit(cache=True, inline="always")
def _bucket(c0, c1, c2, c3, n_buckets):
    h = (c0 * 73856093) ^ (c1 * 19349663) ^ (c2 * 83492791) ^ (c3 * 50331653)
    return h % n_buckets


@njit(cache=True)
def grid_insert(head, tail, nxt, i, x, cell_side, cells_per_dim):
    b = _bucket(
        _cell(x[0], cell_side, cells_per_dim),
        _cell(x[1], cell_side, cells_per_dim),
        _cell(x[2], cell_side, cells_per_dim),
        _cell(x[3], cell_side, cells_per_dim),
        head.shape[0],
    )
    nxt[i] = -1
    if head[b] == -1:
        head[b] = i
    else:
        nxt[tail[b]] = i
    tail[b] = i


@njit(cache=True, inline="always")
def partial_d2(points, i, s0, s1, s2):
    """Squared distance over the three state coordinates; the action term is added last."""
    d0 = points[i, 0] - s0
    d1 = points[i, 1] - s1
    d2 = points[i, 2] - s2
    return (d0 * d0 + d1 * d1) + d2 * d2


@njit(cache=True)
def gather_candidates(
    points,
    n,
    s0,
    s1,
    s2,
    a_lo,
    a_hi,
    radius2,
    use_grid,
    head,
    nxt,
    cell_side,
    cells_per_dim,
    n_buckets,
):
    if not use_grid:
        keep = np.empty(n, dtype=np.int64)
        part = np.empty(n, dtype=np.float64)
        m = 0
        for i in range(n):
            p = partial_d2(points, i, s0, s1, s2)
            if p < radius2:
                keep[m] = i
                part[m] = p
                m += 1
        return keep[:m], part[:m]

    radius = math.sqrt(radius2)
    lo = np.empty(4, dtype=np.int64)
    hi = np.empty(4, dtype=np.int64)
    for j, v in enumerate((s0, s1, s2)):
        c = _cell(v, cell_side, cells_per_dim)
        lo[j] = max(c - 1, 0)
        hi[j] = min(c + 1, cells_per_dim - 1)
    lo[3] = _cell(a_lo - radius, cell_side, cells_per_dim)
    hi[3] = _cell(a_hi + radius, cell_side, cells_per_dim)
    n_cells = (hi[0] - lo[0] + 1) * (hi[1] - lo[1] + 1) * (hi[2] - lo[2] + 1) * (hi[3] - lo[3] + 1)
    buckets = np.empty(n_cells, dtype=np.int64)
    k = 0
    for c0 in range(lo[0], hi[0] + 1):
        for c1 in range(lo[1], hi[1] + 1):
            for c2 in range(lo[2], hi[2] + 1):
                for c3 in range(lo[3], hi[3] + 1):
                    buckets[k] = _bucket(c0, c1, c2, c3, n_buckets)
                    k += 1
    buckets.sort()  # several cells may share a bucket: walk each bucket once

    cap = 64
    keep = np.empty(cap, dtype=np.int64)
    part = np.empty(cap, dtype=np.float64)
    m = 0
    for j in range(n_cells):
        b = buckets[j]
        if j > 0 and b == buckets[j - 1]:
            continue
        i = head[b]
        while i != -1:
            if i < n:
                p = partial_d2(points, i, s0, s1, s2)
                if p < radius2:
                    if m == cap:
                        cap *= 2
                        keep2 = np.empty(cap, dtype=np.int64)
                        part2 = np.empty(cap, dtype=np.float64)
                        keep2[:m] = keep[:m]
                        part2[:m] = part[:m]
                        keep = keep2
                        part = part2
                    keep[m] = i
                    part[m] = p
                    m += 1
            i = nxt[i]
    order = np.argsort(keep[:m])
    return keep[:m][order], part[:m][order]
