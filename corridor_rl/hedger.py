"""HEDGER: Q-learning with locally weighted regression that refuses to extrapolate.

Smart and Kaelbling, "Practical reinforcement learning in continuous spaces" (ICML 2000) and
"Effective reinforcement learning for mobile robots" (ICRA 2002); the independent variable hull
is Boyan and Moore's "Generalization in reinforcement learning: safely approximating the value
function" (NIPS 1994). SPEC.md section 3 states the rules this file follows: Algorithm 1
(`predict`) and Algorithm 2 (`update`).

The arithmetic lives in numba kernels because it runs 13 times per training step; the Python
class keeps the training set, the Q bounds and the counters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from corridor_rl.checks import is_int, is_number, require
from corridor_rl.neighbors import INDEX_KINDS, NeighborIndex, gather_candidates

REASONS = ("ok", "too_few", "singular", "outside_hull", "out_of_bounds")
OK, TOO_FEW, SINGULAR, OUTSIDE_HULL, OUT_OF_BOUNDS = range(5)
N_INPUTS = 4  # (d, w, θ, a)


@dataclass
class HedgerConfig:
    """The `agent` config group: HEDGER's settings (SPEC.md section 3), checked on creation."""

    alpha: float = 0.2
    gamma: float = 0.99
    bandwidth: float = 0.06
    kappa: float = 0.01
    min_points: int = 5
    q_default: float = 0.0
    rcond: float = 1e-10
    ivh: bool = True
    q_bounds: bool = True
    index: str = "grid"

    def __post_init__(self):
        require(
            is_number(self.alpha) and 0 < self.alpha <= 1,
            "agent.alpha",
            self.alpha,
            "must be in (0, 1]",
        )
        require(
            is_number(self.gamma) and 0 <= self.gamma < 1,
            "agent.gamma",
            self.gamma,
            "must be in [0, 1)",
        )
        require(
            is_number(self.bandwidth) and self.bandwidth > 0,
            "agent.bandwidth",
            self.bandwidth,
            "must be > 0",
        )
        require(
            is_number(self.kappa) and 0 < self.kappa < 1,
            "agent.kappa",
            self.kappa,
            "must be in (0, 1)",
        )
        require(
            is_int(self.min_points) and self.min_points >= N_INPUTS + 1,
            "agent.min_points",
            self.min_points,
            f"must be an integer >= {N_INPUTS + 1} (4 inputs + intercept)",
        )
        require(
            is_number(self.q_default), "agent.q_default", self.q_default, "must be a finite number"
        )
        require(is_number(self.rcond) and self.rcond > 0, "agent.rcond", self.rcond, "must be > 0")
        require(
            self.index in INDEX_KINDS,
            "agent.index",
            self.index,
            f"must be one of {', '.join(INDEX_KINDS)}",
        )

    @property
    def radius(self) -> float:
        """D = h·sqrt(ln(1/κ)): beyond it a neighbour's weight would fall below κ."""
        return self.bandwidth * math.sqrt(math.log(1.0 / self.kappa))


class Prediction(NamedTuple):
    q: float
    neighbors: np.ndarray  # indices into the training set; empty when HEDGER fell back
    weights: np.ndarray
    reason: str


class Hedger:
    """The HEDGER Q-function over (observation, action) with its training set."""

    def __init__(self, config: HedgerConfig, n_actions: int):
        require(
            is_int(n_actions) and n_actions >= 2, "n_actions", n_actions, "must be an integer >= 2"
        )
        self.config = config
        self.n_actions = n_actions
        self.action_inputs = (np.arange(n_actions, dtype=np.float64) + 1.0) / n_actions
        self.index = NeighborIndex(config.index, config.radius)
        self._points = np.empty((1024, N_INPUTS), dtype=np.float64)
        self._values = np.empty(1024, dtype=np.float64)
        self.n = 0
        self.r_min = 0.0
        self.r_max = 0.0
        self.reason_counts = np.zeros(len(REASONS), dtype=np.int64)  # over update()'s predictions

    # -- the training set ---------------------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        return self._points[: self.n]

    @property
    def values(self) -> np.ndarray:
        return self._values[: self.n]

    @property
    def q_bounds(self) -> tuple[float, float]:
        scale = 1.0 / (1.0 - self.config.gamma)
        return self.r_min * scale, self.r_max * scale

    @property
    def fallbacks(self) -> dict[str, int]:
        """How often each refusal happened among the predictions that training made."""
        return {name: int(c) for name, c in zip(REASONS[1:], self.reason_counts[1:], strict=True)}

    def add(self, x, q: float) -> None:
        """Append one raw training point; x = (d, w, θ, a), each in [0, 1]."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (N_INPUTS,) or not np.all(np.isfinite(x)) or x.min() < 0 or x.max() > 1:
            raise ValueError(f"x={x.tolist()}: must be 4 finite numbers in [0, 1]")
        if not math.isfinite(q):
            raise ValueError(f"q={q}: must be finite")
        self._reserve(self.n + 1)
        self._points[self.n] = x
        self._values[self.n] = q
        self._commit_point()

    def query_input(self, obs, action: int) -> np.ndarray:
        return np.array([obs[0], obs[1], obs[2], self.action_inputs[action]], dtype=np.float64)

    # -- Algorithm 1 --------------------------------------------------------------------------
    def predict(self, x) -> Prediction:
        """The safe Q-value at x = (d, w, θ, a), with the neighbours and weights it used."""
        x = np.asarray(x, dtype=np.float64)
        cand, part = self.index.candidates(self._points, self.n, x[:3], x[3], x[3])
        q, reason, idx, w = lwr_predict(
            self._points, self._values, cand, part, x, *self._predict_args()
        )
        return Prediction(float(q), idx, w, REASONS[reason])

    def q_values(self, obs) -> np.ndarray:
        """Predicted Q of every action at one state, as one batched query."""
        q, _ = self._q_values_with_reasons(obs)
        return q

    def _q_values_with_reasons(self, obs):
        return q_values_kernel(
            self._points,
            self._values,
            self.n,
            float(obs[0]),
            float(obs[1]),
            float(obs[2]),
            self.action_inputs,
            *self._index_args(),
            *self._predict_args(),
        )

    # -- Algorithm 2 --------------------------------------------------------------------------
    def update(self, obs, action: int, reward: float, next_obs, terminal: bool) -> Prediction:
        """Learn from one transition; returns the prediction used for q_t."""
        if not math.isfinite(reward):
            raise ValueError(f"reward={reward}: must be finite")
        self.r_min = min(self.r_min, float(reward))  # step 1, before any prediction
        self.r_max = max(self.r_max, float(reward))
        self._reserve(self.n + 1)
        x = self.query_input(obs, action)
        nx = np.asarray(next_obs, dtype=np.float64)
        q_t, reason, idx, w = train_step_kernel(
            self._points,
            self._values,
            self.n,
            x,
            float(nx[0]),
            float(nx[1]),
            float(nx[2]),
            bool(terminal),
            float(reward),
            self.config.alpha,
            self.config.gamma,
            self.action_inputs,
            self.reason_counts,
            *self._index_args(),
            *self._predict_args(),
        )
        self._commit_point()
        return Prediction(float(q_t), idx, w, REASONS[reason])

    # -- plumbing -----------------------------------------------------------------------------
    def _predict_args(self):
        c = self.config
        q_min, q_max = self.q_bounds
        return (
            self.index.radius2,
            c.bandwidth * c.bandwidth,
            c.min_points,
            c.rcond,
            q_min,
            q_max,
            c.ivh,
            c.q_bounds,
            c.q_default,
        )

    def _index_args(self):
        ix = self.index
        return (ix.use_grid, ix.head, ix.next, ix.cell_side, ix.cells_per_dim, ix.n_buckets)

    def _reserve(self, size: int) -> None:
        if size <= len(self._values):
            return
        cap = max(size, 2 * len(self._values))
        points = np.empty((cap, N_INPUTS), dtype=np.float64)
        values = np.empty(cap, dtype=np.float64)
        points[: self.n] = self._points[: self.n]
        values[: self.n] = self._values[: self.n]
        self._points, self._values = points, values

    def _commit_point(self) -> None:
        """The row at index n is written: make it part of the set and of the index."""
        self.index.insert(self.n, self._points[self.n])
        self.n += 1


# ---------------------------------------------------------------------------------------------
# Kernels. Small dense linear algebra written out by hand: 5×5 systems, solved thousands of times
# a second, where a LAPACK call's overhead would dominate.


@njit(cache=True)
def symmetric_eig(a_in):
    """Eigenvalues and eigenvectors of a small symmetric matrix by cyclic Jacobi rotations."""
    n = a_in.shape[0]
    a = a_in.copy()
    v = np.eye(n)
    total = 0.0
    for p in range(n):
        for q in range(n):
            total += a[p, q] * a[p, q]
    for _sweep in range(64):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += a[p, q] * a[p, q]
        if off <= 1e-34 * total:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp = v[k, p]
                    vkq = v[k, q]
                    v[k, p] = c * vkp - s * vkq
                    v[k, q] = s * vkp + c * vkq
    lam = np.empty(n)
    for i in range(n):
        lam[i] = a[i, i]
    return lam, v


@njit(cache=True)
def cholesky_solve(a, b):
    """Solve a·x = b for symmetric positive definite a; ok=False if a is not numerically PD."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if not s > 0.0:
                    return b, False
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i, k] * y[k]
        y[i] = s / low[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= low[k, i] * x[k]
        x[i] = s / low[i, i]
    return x, True


@njit(cache=True)
def lwr_predict(
    points,
    values,
    cand,
    part,
    x,
    radius2,
    h2,
    min_points,
    rcond,
    q_min,
    q_max,
    use_ivh,
    use_bounds,
    q_default,
):
    """Algorithm 1 on candidates (sorted indices with their partial squared distances)."""
    no_idx = np.empty(0, dtype=np.int64)
    no_w = np.empty(0, dtype=np.float64)
    # Step 1: K = points strictly closer than D, in insertion order.
    m = 0
    idx = np.empty(cand.shape[0], dtype=np.int64)
    d2s = np.empty(cand.shape[0], dtype=np.float64)
    a = x[3]
    for j in range(cand.shape[0]):
        i = cand[j]
        da = points[i, 3] - a
        d2 = part[j] + da * da
        if d2 < radius2:
            idx[m] = i
            d2s[m] = d2
            m += 1
    if m < min_points:
        return q_default, TOO_FEW, no_idx, no_w
    idx = idx[:m]
    # Step 2: M = (X'X)^-1 with X = [inputs, 1]; singular when its reciprocal condition is small.
    xtx = np.zeros((5, 5))
    for j in range(m):
        i = idx[j]
        for r in range(5):
            xr = points[i, r] if r < 4 else 1.0
            for c in range(r, 5):
                xc = points[i, c] if c < 4 else 1.0
                xtx[r, c] += xr * xc
    for r in range(5):
        for c in range(r):
            xtx[r, c] = xtx[c, r]
    lam, vec = symmetric_eig(xtx)
    lam_max = lam.max()
    lam_min = lam.min()
    if not (lam_max > 0.0 and lam_min / lam_max >= rcond):
        return q_default, SINGULAR, no_idx, no_w
    xq = np.empty(5)
    for r in range(4):
        xq[r] = x[r]
    xq[4] = 1.0
    # Step 3: the independent variable hull, x̃'Mx̃ <= max_i of the hat matrix's diagonal.
    if use_ivh:
        # With M = V diag(1/λ) V', z'Mz = Σ_k (V_k·z)² / λ_k.
        t = 0.0
        for k in range(5):
            proj = 0.0
            for r in range(5):
                proj += vec[r, k] * xq[r]
            t += proj * proj / lam[k]
        h_max = -1.0
        for j in range(m):
            i = idx[j]
            hii = 0.0
            for k in range(5):
                proj = vec[4, k]
                for r in range(4):
                    proj += vec[r, k] * points[i, r]
                hii += proj * proj / lam[k]
            if hii > h_max:
                h_max = hii
        if t > h_max:
            return q_default, OUTSIDE_HULL, no_idx, no_w
    # Step 4: LWR, weights exp(-d²/h²), weighted least squares of q on X.
    w = np.empty(m)
    xtwx = np.zeros((5, 5))
    xtwq = np.zeros(5)
    for j in range(m):
        i = idx[j]
        wj = math.exp(-d2s[j] / h2)
        w[j] = wj
        qi = values[i]
        for r in range(5):
            xr = points[i, r] if r < 4 else 1.0
            xtwq[r] += wj * xr * qi
            for c in range(r, 5):
                xc = points[i, c] if c < 4 else 1.0
                xtwx[r, c] += wj * xr * xc
    for r in range(5):
        for c in range(r):
            xtwx[r, c] = xtwx[c, r]
    beta, ok = cholesky_solve(xtwx, xtwq)
    if not ok:
        return q_default, SINGULAR, no_idx, no_w
    q = 0.0
    for r in range(5):
        q += xq[r] * beta[r]
    if not math.isfinite(q):  # never let NaN or inf reach the training set
        return q_default, SINGULAR, no_idx, no_w
    # Step 5: the Q bounds.
    if use_bounds and (q < q_min or q > q_max):
        return q_default, OUT_OF_BOUNDS, no_idx, no_w
    return q, OK, idx, w


@njit(cache=True)
def q_values_kernel(
    points,
    values,
    n,
    s0,
    s1,
    s2,
    action_inputs,
    use_grid,
    head,
    nxt,
    cell_side,
    cells_per_dim,
    n_buckets,
    radius2,
    h2,
    min_points,
    rcond,
    q_min,
    q_max,
    use_ivh,
    use_bounds,
    q_default,
):
    """Q at one state for every action: one neighbour gathering shared by all the queries."""
    n_act = action_inputs.shape[0]
    cand, part = gather_candidates(
        points,
        n,
        s0,
        s1,
        s2,
        action_inputs.min(),
        action_inputs.max(),
        radius2,
        use_grid,
        head,
        nxt,
        cell_side,
        cells_per_dim,
        n_buckets,
    )
    q = np.empty(n_act)
    reasons = np.empty(n_act, dtype=np.int64)
    x = np.empty(4)
    x[0] = s0
    x[1] = s1
    x[2] = s2
    for a in range(n_act):
        x[3] = action_inputs[a]
        qa, ra, _, _ = lwr_predict(
            points,
            values,
            cand,
            part,
            x,
            radius2,
            h2,
            min_points,
            rcond,
            q_min,
            q_max,
            use_ivh,
            use_bounds,
            q_default,
        )
        q[a] = qa
        reasons[a] = ra
    return q, reasons


@njit(cache=True)
def train_step_kernel(
    points,
    values,
    n,
    x,
    t0,
    t1,
    t2,
    terminal,
    reward,
    alpha,
    gamma,
    action_inputs,
    reason_counts,
    use_grid,
    head,
    nxt,
    cell_side,
    cells_per_dim,
    n_buckets,
    radius2,
    h2,
    min_points,
    rcond,
    q_min,
    q_max,
    use_ivh,
    use_bounds,
    q_default,
):
    """Algorithm 2 steps 2-5; writes the new point at row n (the caller makes room first)."""
    # Step 2: q' = max_a' Q(s', a'), or 0 at a terminal state.
    q_next = 0.0
    if not terminal:
        qs, rs = q_values_kernel(
            points,
            values,
            n,
            t0,
            t1,
            t2,
            action_inputs,
            use_grid,
            head,
            nxt,
            cell_side,
            cells_per_dim,
            n_buckets,
            radius2,
            h2,
            min_points,
            rcond,
            q_min,
            q_max,
            use_ivh,
            use_bounds,
            q_default,
        )
        q_next = qs.max()
        for r in rs:
            reason_counts[r] += 1
    # Step 3: q_t with the neighbours and weights it used.
    cand, part = gather_candidates(
        points,
        n,
        x[0],
        x[1],
        x[2],
        x[3],
        x[3],
        radius2,
        use_grid,
        head,
        nxt,
        cell_side,
        cells_per_dim,
        n_buckets,
    )
    q_t, reason, idx, w = lwr_predict(
        points,
        values,
        cand,
        part,
        x,
        radius2,
        h2,
        min_points,
        rcond,
        q_min,
        q_max,
        use_ivh,
        use_bounds,
        q_default,
    )
    reason_counts[reason] += 1
    # Step 4: the new point.
    q_new = q_t + alpha * (reward + gamma * q_next - q_t)
    for r in range(4):
        points[n, r] = x[r]
    values[n] = q_new
    # Step 5: pull the neighbours towards q_new, each by its own weight.
    for j in range(idx.shape[0]):
        i = idx[j]
        values[i] += alpha * w[j] * (q_new - values[i])
    return q_t, reason, idx, w
