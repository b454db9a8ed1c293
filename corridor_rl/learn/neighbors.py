"""Fixed-radius neighbour search for HEDGER: a hashed uniform grid, and brute force as reference.

Both give exactly the same neighbour sets in the same (insertion) order, because both test every
candidate with the same arithmetic (`kernels.is_neighbour`: d² = ((dx₀² + dx₁²) + dx₂²) + dx₃² <
D²) and hand the kernels their candidates sorted by index. Brute force tests every point for
every query; the grid only decides which points are looked at.

The grid covers the three state coordinates (d, w, θ) with cells of side ≥ D/SUBDIV; every point
closer than D to a query lies in a cell within D of it, whatever its action, so one gathering
serves all 12 actions of a batched query. Cells are hashed into a bounded table of buckets, so a
tiny bandwidth needs no more memory than a large one. Each bucket keeps its points' coordinates
in a chain of fixed-size chunks, so a query reads memory in runs; an insertion appends to its
bucket's last chunk, O(1). The candidates are put back in insertion order through a bitset over
point indices, in O(candidates + n/64). The kernels themselves live in kernels.py; this class
owns the arrays and hands them over as one `kernels.Index` bundle.
"""

from __future__ import annotations

import math

import numpy as np

from corridor_rl import kernels
from corridor_rl.common.schema import REASONS
from corridor_rl.kernels import CHUNK, SUBDIV

INDEX_KINDS = ("grid", "brute")
MAX_BUCKETS = 1 << 16


class NeighborIndex:
    """Where the training points are, for radius-D queries. One insertion per new point."""

    def __init__(self, kind: str, radius: float, scales=(1.0, 1.0, 1.0, 1.0)):
        if kind not in INDEX_KINDS:
            raise ValueError(f"agent.index={kind!r}: must be one of {', '.join(INDEX_KINDS)}")
        if not radius > 0:
            raise ValueError(f"radius={radius}: must be > 0")
        self.kind = kind
        self.radius = float(radius)
        self.radius2 = self.radius * self.radius
        # Distances scale per coordinate (a bandwidth per input): the neighbours of a query lie
        # within D/sqrt(scale) along each axis, so the cells are sized for the longest.
        self.scales = tuple(float(s) for s in scales)
        longest = self.radius / math.sqrt(min(self.scales[:3]))
        # Cells of side ≥ D/SUBDIV over [0, 1]; the last also holds coordinates equal to 1.
        cells_per_dim = max(1, min(int(math.floor(SUBDIV / longest)), 1 << 20))
        n_buckets = int(min(MAX_BUCKETS, cells_per_dim**3))
        grid = kind == "grid"
        buckets = n_buckets if grid else 1
        chunks = 256 if grid else 1
        self.bundle = kernels.Index(
            use_grid=grid,
            bucket_head=np.full(buckets, -1, dtype=np.int64),
            bucket_tail=np.full(buckets, -1, dtype=np.int64),
            chunk_points=np.empty((chunks, CHUNK, 4), dtype=np.float64),
            chunk_ids=np.empty((chunks, CHUNK), dtype=np.int64),
            chunk_len=np.zeros(chunks, dtype=np.int64),
            chunk_next=np.full(chunks, -1, dtype=np.int64),
            n_chunks=np.zeros(1, dtype=np.int64),
            # Scratch for putting candidates back in order: a bitset and a distance per point.
            marks=np.zeros(16 if grid else 1, dtype=np.uint64),
            scratch=np.empty(1024 if grid else 1, dtype=np.float64),
            cell_side=1.0 / cells_per_dim,
            cells_per_dim=cells_per_dim,
            n_buckets=n_buckets,
        )

    @property
    def use_grid(self) -> bool:
        return self.kind == "grid"

    def reserve(self, n_points: int, new_points: int) -> None:
        """Room for `new_points` insertions after the first n_points (each opens at most one
        chunk); replaces the bundle when an array grows."""
        b = self.bundle
        if not self.use_grid:
            return
        chunks = len(b.chunk_len)
        if b.n_chunks[0] + new_points > chunks:
            grow = max(chunks, b.n_chunks[0] + new_points - chunks)
            b = b._replace(
                chunk_points=np.concatenate([b.chunk_points, np.empty((grow, CHUNK, 4))]),
                chunk_ids=np.concatenate([b.chunk_ids, np.empty((grow, CHUNK), np.int64)]),
                chunk_len=np.concatenate([b.chunk_len, np.zeros(grow, dtype=np.int64)]),
                chunk_next=np.concatenate([b.chunk_next, np.full(grow, -1, np.int64)]),
            )
        if n_points + new_points > len(b.scratch):
            size = 2 * (n_points + new_points)
            b = b._replace(scratch=np.empty(size), marks=np.zeros(size // 64 + 1, np.uint64))
        self.bundle = b

    def insert(self, i: int, x: np.ndarray) -> None:
        """Register point number i (points go in as 0, 1, 2, ...). HEDGER inserts through
        `kernels.append_point`; this is for using the index on its own."""
        self.reserve(i, 1)
        if self.use_grid:
            kernels.grid_insert(self.bundle, i, np.asarray(x, dtype=np.float64))

    def query(self, points: np.ndarray, n: int, x) -> np.ndarray:
        """Indices of the first n points strictly closer than D to x, in insertion order."""
        x = np.asarray(x, dtype=np.float64)
        points = np.ascontiguousarray(points, dtype=np.float64)
        counts = np.zeros(len(REASONS), dtype=np.int64)
        store = kernels.Store(points, np.zeros(len(points)), np.array([n]), np.zeros(2), counts)
        state = (float(x[0]), float(x[1]), float(x[2]))
        r2, scales = self.radius2, self.scales
        if not self.use_grid:
            return kernels.brute_candidates(store, state, float(x[3]), r2, scales).ids
        cands = kernels.state_candidates(store, self.bundle, state, r2, scales)
        return kernels.neighbour_ids(cands, float(x[3]), r2, scales)
