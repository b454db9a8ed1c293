"""Fixed-radius neighbour search for HEDGER: a hashed uniform grid, and brute force as reference.

Both give exactly the same neighbour sets in the same (insertion) order, because both test every
candidate with the same arithmetic, d² = ((dx₀² + dx₁²) + dx₂²) + dx₃² < D², and hand the kernels
their candidates sorted by index. Brute force tests every point for every query; the grid only
decides which points are looked at.

The grid covers the three state coordinates (d, w, θ) with cells of side ≥ D/SUBDIV; every point
closer than D to a query lies in a cell within D of it, whatever its action, so one gathering
serves all 12 actions of a batched query. Cells are hashed into a bounded table of buckets, so a
tiny bandwidth needs no more memory than a large one. Each bucket keeps its points' coordinates
in a chain of fixed-size chunks, so a query reads memory in runs; an insertion appends to its
bucket's last chunk, O(1). The candidates are put back in insertion order through a bitset over
point indices, in O(candidates + n/64). The kernels themselves live in kernels.py.
"""

from __future__ import annotations

import math

import numpy as np

from corridor_rl.kernels import CHUNK, SUBDIV, brute_candidates, gather_candidates, grid_insert

INDEX_KINDS = ("grid", "brute")
MAX_BUCKETS = 1 << 16


class NeighborIndex:
    """Where the training points are, for radius-D queries. One `insert` per new point."""

    def __init__(self, kind: str, radius: float):
        if kind not in INDEX_KINDS:
            raise ValueError(f"agent.index={kind!r}: must be one of {', '.join(INDEX_KINDS)}")
        if not radius > 0:
            raise ValueError(f"radius={radius}: must be > 0")
        self.kind = kind
        self.radius = float(radius)
        self.radius2 = self.radius * self.radius
        # Cells of side ≥ D/SUBDIV over [0, 1]; the last also holds coordinates equal to 1.
        self.cells_per_dim = max(1, min(int(math.floor(SUBDIV / self.radius)), 1 << 20))
        self.cell_side = 1.0 / self.cells_per_dim
        self.n_buckets = int(min(MAX_BUCKETS, self.cells_per_dim**3))
        grid = kind == "grid"
        self.bucket_head = np.full(self.n_buckets if grid else 1, -1, dtype=np.int64)
        self.bucket_tail = np.full(self.n_buckets if grid else 1, -1, dtype=np.int64)
        chunks = 256 if grid else 1
        self.chunk_points = np.empty((chunks, CHUNK, 4), dtype=np.float64)
        self.chunk_ids = np.empty((chunks, CHUNK), dtype=np.int64)
        self.chunk_len = np.zeros(chunks, dtype=np.int64)
        self.chunk_next = np.full(chunks, -1, dtype=np.int64)
        self.n_chunks = np.zeros(1, dtype=np.int64)  # an array, so kernels can advance it
        # Scratch for putting candidates back in order: a bitset and a dense distance array.
        self.marks = np.zeros(1 if not grid else 16, dtype=np.uint64)
        self.scratch = np.empty(1 if not grid else 1024, dtype=np.float64)
        self.size = 0

    @property
    def use_grid(self) -> bool:
        return self.kind == "grid"

    def insert(self, i: int, x: np.ndarray) -> None:
        """Register point number i; points are inserted in order 0, 1, 2, ..."""
        if i != self.size:
            raise ValueError(f"points must be inserted in order: expected {self.size}, got {i}")
        self.size += 1
        if not self.use_grid:
            return
        self._reserve(i + 1)
        grid_insert(
            self.bucket_head, self.bucket_tail, self.chunk_points, self.chunk_ids,
            self.chunk_len, self.chunk_next, self.n_chunks, i, x, self.cell_side,
            self.cells_per_dim, self.n_buckets,
        )  # fmt: skip

    def _reserve(self, n_points: int) -> None:
        if self.n_chunks[0] + 1 > len(self.chunk_len):  # an insertion opens at most one chunk
            grow = len(self.chunk_len)
            self.chunk_points = np.concatenate(
                [self.chunk_points, np.empty_like(self.chunk_points)]
            )
            self.chunk_ids = np.concatenate([self.chunk_ids, np.empty_like(self.chunk_ids)])
            self.chunk_len = np.concatenate([self.chunk_len, np.zeros(grow, dtype=np.int64)])
            self.chunk_next = np.concatenate([self.chunk_next, np.full(grow, -1, np.int64)])
        if n_points > len(self.scratch):
            self.scratch = np.empty(2 * n_points, dtype=np.float64)
            self.marks = np.zeros(len(self.scratch) // 64 + 1, dtype=np.uint64)

    def arrays(self) -> tuple:
        """What the kernels need of the index, in `gather_candidates`' order."""
        return (
            self.bucket_head, self.chunk_points, self.chunk_ids, self.chunk_len,
            self.chunk_next, self.marks, self.scratch, self.cell_side, self.cells_per_dim,
            self.n_buckets,
        )  # fmt: skip

    def query(self, points: np.ndarray, n: int, x: np.ndarray) -> np.ndarray:
        """Indices of the first n points strictly closer than D to x, in insertion order."""
        if not self.use_grid:
            return brute_candidates(points, n, x[0], x[1], x[2], x[3], self.radius2)[0]
        idx, partial = gather_candidates(points, n, x[0], x[1], x[2], self.radius2,
                                         *self.arrays())  # fmt: skip
        da = points[idx, 3] - x[3]
        return idx[partial + da * da < self.radius2]
