"""Everything that runs compiled: the simulator's step, the action module, HEDGER's Algorithms 1
and 2, the neighbour index and the episode loops, as numba kernels.

Read it in this order: the bundles (what travels between Python and the kernels), the simulator
and the action module (docs/design.md §1-2), HEDGER (§3: `_lwr` is Algorithm 1 over (s, a),
`predict_low` over two or three inputs, sharing steps 2, 4 and 5 (`_factor`, `_fit`);
`predict_actions` batches it over the actions; `learn` is Algorithm 2, each step numbered as in
the design), continuous actions (§6.1: the maximiser with Brent's method,
`learn_u`), afterstates (§6.4) and directions of motion (§6.5), then the episode loops, one
body for every value model (`TURN`, `REAL`, `AFTERSTATE`, `DIRECTION`), then the machinery
behind them (the neighbour index, the binned sums, the small linear algebra).

Every compiled function lives in this one file, on purpose: numba's on-disk cache checks only
the file that holds a function, so a kernel that called into another module would keep running
its stale compiled copy after that module changed. With one file, any edit here recompiles
everything, and nothing compiled depends on code outside it.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload


def lock_cache_saves() -> None:
    """numba's on-disk cache kept sound when several processes fill it at once.

    numba saves a newly compiled signature of a function by reading the function's index file,
    taking the first free data-file name, then writing the index and the data, with no lock
    (numba issue #4807, open). Two processes that save two signatures of one kernel at the same
    time can both take the same name: a sweep's workers that each compile their own learner on
    a machine where nothing is cached yet, or the study's two sweeps at a time. The index can
    then point one signature at the other's code, which crashes or computes garbage whenever it
    is loaded. Each save here holds an exclusive file lock beside the index (`flock`, honoured
    by the processes of one machine), so the second save reads the first one's index and takes
    the next name. Installed once per process, as this module is imported."""
    try:
        import fcntl
    except ImportError:  # not POSIX: numba's own behaviour
        return
    from numba.core import caching

    save = caching.IndexDataCacheFile.save
    if getattr(save, "locked_by_corridor_rl", False):
        return

    @functools.wraps(save)
    def locked_save(self, key, data):
        with open(f"{self._index_path}.lock", "a") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            except OSError:  # a file system without locks (some NFS): numba's own behaviour
                pass
            return save(self, key, data)

    locked_save.locked_by_corridor_rl = True
    caching.IndexDataCacheFile.save = locked_save


lock_cache_saves()

TWO_PI = 2.0 * math.pi
FORWARD_TOL = 1e-12  # far above sin's rounding error near 0 and π, far below any real heading
OK, TOO_FEW, SINGULAR, OUTSIDE_HULL, OUT_OF_BOUNDS = range(5)  # names: schema.REASONS
ZERO_FIT, NEEDS_WEIGHTS = -1, -2  # `_lwr_factored`'s answers on bins without weights, never seen
N_INPUTS = 4  # Q over (s, a) or (s, u): x = (d, w, θ, a)
P = N_INPUTS + 1  # regression parameters: 4 inputs + intercept
NS = 35  # sums per bin: X'X's upper triangle (14) and count, X'EX's (14) and Σe, X'Eq (5)
CHUNK = 16  # points per chunk of a grid bucket's chain
SUBDIV = 2  # grid cells per radius D along each coordinate (the cost, not the result: design.md §3)
JIT = {"cache": True, "error_model": "numpy"}  # every kernel's options


# == The bundles ================================================================================
# Named tuples, which numba passes as typed records: a kernel takes a handful of them instead of
# dozens of loose arrays. Arrays inside are shared with Python, so a kernel can write to them.


def frozen_discs(discs) -> np.ndarray:
    """Obstacle discs as the read-only (n, 3) float64 array (x, y, radius) a Geometry holds: one
    array type for every geometry (so one compiled version of each kernel), and never written."""
    out = np.array(discs, dtype=np.float64).reshape(-1, 3)
    out.flags.writeable = False
    return out


class Geometry(NamedTuple):
    """The corridor and the robot (docs/design.md §1, and 6.3's obstacle discs): everything a
    move needs. Build `obstacles` with `frozen_discs` (or `obstacles.as_array`)."""

    width: float  # every value comes from EnvConfig, where the defaults live
    length: float
    robot_radius: float
    speed: float
    reward_depth: float
    n_actions: int
    obstacles: np.ndarray  # (n, 3): x, y, radius

    @property
    def goal_y(self) -> float:
        return self.length - self.reward_depth


class Task(NamedTuple):
    """What an episode needs beyond the geometry: its reward and its time limit."""

    geometry: Geometry
    goal_reward: float
    max_steps: int


class Store(NamedTuple):
    """HEDGER's training set S and its running statistics. Rows [0, size[0]) are in use."""

    points: np.ndarray  # (capacity, 4): x = (d, w, θ, a)
    values: np.ndarray  # (capacity,): q
    size: np.ndarray  # [n], an array so kernels can advance it
    rewards: np.ndarray  # [r_min, r_max] seen so far (Algorithm 2, step 1)
    reason_counts: np.ndarray  # per reason code, over the predictions that training made


class Index(NamedTuple):
    """The grid over the state coordinates (see neighbors.py); brute force uses none of it."""

    use_grid: bool
    bucket_head: np.ndarray
    bucket_tail: np.ndarray
    chunk_points: np.ndarray
    chunk_ids: np.ndarray
    chunk_len: np.ndarray
    chunk_next: np.ndarray
    n_chunks: np.ndarray  # [chunks in use]
    marks: np.ndarray  # bitset over point indices, all zero between queries
    scratch: np.ndarray  # a partial distance per point index
    cell_side: float
    cells_per_dim: int
    n_buckets: int


class Params(NamedTuple):
    """HEDGER's settings as the kernels use them (HedgerConfig, derived once)."""

    action_inputs: np.ndarray  # a = (i+1)/n_actions for each discrete action i; continuous:
    # the lattice's a = (u+1)/2, ascending (the binning needs them evenly spaced and sorted)
    lattice_u: np.ndarray  # continuous: the lattice u of each action_inputs entry; else empty
    inv_spacing: float  # 1 / the spacing of action_inputs
    reach: int  # how many actions apart a neighbour can be (`action_reach`)
    radius2: float  # D²: of the distance scaled by `scales`
    h2: float  # h²: h the smallest of the inputs' bandwidths (the only one, by default)
    scales: tuple  # (h/h_k)² per input coordinate k: 1.0 each with one bandwidth
    min_points: int
    rcond: float
    use_ivh: bool
    use_bounds: bool
    q_default: float
    alpha: float
    gamma: float


class Model(NamedTuple):
    store: Store
    index: Index
    params: Params


class Candidates(NamedTuple):
    """Training points that may be neighbours of a query at one state, in index order, with
    their inputs and values copied side by side and their squared distance over the state
    coordinates (the action term is added per query)."""

    ids: np.ndarray
    x: np.ndarray
    q: np.ndarray
    part: np.ndarray


class Stamp(NamedTuple):
    """What a prediction was made on: the training-set size, the Q bounds and the state, so a
    later step can tell whether it still holds (`_holds`)."""

    n: int
    q_min: float
    q_max: float
    state: tuple[float, float, float]


NEVER = Stamp(-1, 0.0, 0.0, (math.nan, math.nan, math.nan))  # holds for no prediction


class Batch(NamedTuple):
    """Predictions at one state for a set of action inputs, with the candidates they were made
    from (to list any query's neighbours) and their stamp."""

    q: np.ndarray
    reasons: np.ndarray
    cands: Candidates
    made: Stamp


class Bins(NamedTuple):
    """Candidates sorted into bins by the range of actions they serve (see `_binned`)."""

    sums: np.ndarray
    first: np.ndarray
    nxt: np.ndarray
    off: np.ndarray
    reach: int
    weighted: bool  # False: every candidate holds +0.0 and no weight was computed (`_lwr`)


class Scope(NamedTuple):
    """Continuous actions: one state's candidates and bins, to predict any action there, with
    their stamp (so `learn_u` can tell whether they still hold)."""

    cands: Candidates
    bins: Bins
    made: Stamp


class Best(NamedTuple):
    """What the maximiser (docs/design.md §6.1) found at a state: u and its Q (reason OK), or no ok
    lattice point (reason: the best lattice point's). `brent_*`: Brent's own result, kept or
    not, for tests against scipy; `lattice_q` and `lattice_reasons` in ascending u."""

    u: float
    q: float
    reason: int
    scope: Scope
    lattice_q: np.ndarray
    lattice_reasons: np.ndarray
    brent_u: float
    brent_q: float
    brent_reason: int
    brent_nfev: int


# == The simulator (docs/design.md §1) ======================================================


@njit(cache=True, error_model="numpy")
def turn(heading, action, n_actions):
    """Heading after `action`: a counterclockwise turn of (action+1)·360/n_actions degrees."""
    return (heading + (action + 1) * TWO_PI / n_actions) % TWO_PI


@njit(cache=True, error_model="numpy")
def hits_obstacle(x, y, robot_radius, obstacles):
    """Whether the robot's disc at (x, y) overlaps an obstacle: ‖p − c‖ < r + R (touching, at
    exactly r + R, is allowed). The compiled twin of obstacles.hits_obstacle (tested equal)."""
    for i in range(obstacles.shape[0]):
        dx = x - obstacles[i, 0]
        dy = y - obstacles[i, 1]
        reach = robot_radius + obstacles[i, 2]
        if dx * dx + dy * dy < reach * reach:  # squared: no sqrt on the hot path
            return True
    return False


@njit(cache=True, error_model="numpy")
def move(x, y, heading, action, geometry):
    """One step of the dynamics: (x', y', heading', bumped). A blocked robot only turns."""
    return advance(x, y, turn(heading, action, geometry.n_actions), geometry)


@njit(cache=True, error_model="numpy")
def advance(x, y, new_heading, geometry):
    """Move `speed` px along the new heading, unless the disc would cross a wall."""
    nx = x + geometry.speed * math.cos(new_heading)
    ny = y + geometry.speed * math.sin(new_heading)
    r = geometry.robot_radius
    if nx < r or nx > geometry.width - r or ny < r:  # the disc would cross a wall
        return x, y, new_heading, True
    if hits_obstacle(nx, ny, r, geometry.obstacles):  # no discs: the loop runs zero times
        return x, y, new_heading, True
    return nx, ny, new_heading, False


@njit(cache=True, error_model="numpy")
def observe3(x, y, heading, geometry):
    """The observation (d, w, θ), each clipped to [0, 1]."""
    d = (geometry.length - y) / geometry.length
    w = x / geometry.width
    bearing = math.atan2(geometry.length - y, geometry.width / 2.0 - x)
    theta = ((bearing - heading + math.pi) % TWO_PI) / TWO_PI
    return min(max(d, 0.0), 1.0), min(max(w, 0.0), 1.0), min(max(theta, 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def blocked_actions(x, y, heading, geometry):
    """Boolean mask over all actions: which would bump into a wall or obstacle from this pose."""
    out = np.empty(geometry.n_actions, dtype=np.bool_)
    for a in range(geometry.n_actions):
        out[a] = move(x, y, heading, a, geometry)[3]
    return out


# == The action module (docs/design.md §2) ==================================================


@njit(cache=True, error_model="numpy")
def supplied_action(heading, geometry, rng):
    """Phase one's controller: uniform among the actions whose new heading points forward."""
    n = geometry.n_actions
    forward = np.empty(n, dtype=np.int64)
    m = 0
    for a in range(n):
        # sin(π) is 1.2e-16, not 0: a heading along the wall must not count as forward.
        if math.sin(turn(heading, a, n)) > FORWARD_TOL:
            forward[m] = a
            m += 1
    if m == 0:  # possible only with n_actions = 2 and a sideways heading
        return rng.integers(0, n)
    return forward[rng.integers(0, m)]


@njit(cache=True, error_model="numpy")
def greedy_action(q, rng):
    """argmax of q, ties between equal best actions broken uniformly at random."""
    top = q.max()
    best = np.flatnonzero(q == top)
    if best.shape[0] == 1:
        return best[0]
    return best[rng.integers(0, best.shape[0])]


@njit(cache=True, error_model="numpy")
def epsilon_greedy_action(q, epsilon, rng):
    """With probability epsilon a uniformly random action, else greedy."""
    if rng.random() < epsilon:
        return rng.integers(0, q.shape[0])
    return greedy_action(q, rng)


@njit(cache=True, error_model="numpy")
def avoid_bump(action, pose, geometry, rng):
    """Replace a blocked action by one drawn uniformly from the unblocked ones; when every
    move is blocked, keep the action (the robot turns in place)."""
    x, y, heading = pose
    if not move(x, y, heading, action, geometry)[3]:
        return action
    free = np.flatnonzero(~blocked_actions(x, y, heading, geometry))
    if free.shape[0] == 0:
        return action
    return free[rng.integers(0, free.shape[0])]


# == HEDGER (docs/design.md §3) =============================================================


@njit(cache=True, error_model="numpy")
def q_bounds(store, params):
    """HEDGER's [q_min, q_max], from the rewards its store has seen."""
    return reward_bounds(store.rewards[0], store.rewards[1], params.gamma)


@njit(cache=True, error_model="numpy")
def reward_bounds(r_min, r_max, gamma):
    """[q_min, q_max] = [r_min, r_max] / (1 - γ): no discounted sum of rewards lies outside."""
    scale = 1.0 / (1.0 - gamma)
    return r_min * scale, r_max * scale


@njit(cache=True, error_model="numpy")
def predict_actions(model, state, xs):
    """Algorithm 1 at one state for every action input in xs, behind `predict` (one input),
    `q_values` (every action) and `learn` (q' and q_t); `predict_in` is its twin for real
    actions, predicting any u within a state's scope.

    The grid gathers the candidates once for all of xs (step 1's search by state) and sorts
    them into bins once; brute force, the reference, scans every point for every query."""
    store, index, params = model
    n = store.size[0]
    q_min, q_max = q_bounds(store, params)
    cands = state_candidates(store, index, state, params.radius2, params.scales)
    if xs.shape[0] == 1:  # one query: only its own neighbours matter (the same sums, less work)
        cands = _neighbours_only(cands, xs[0], params.radius2, params.scales)
    q = np.empty(xs.shape[0])
    reasons = np.empty(xs.shape[0], dtype=np.int64)
    work = _scratch()
    bounds = (q_min, q_max)
    if index.use_grid:
        bins = _binned(cands, params)
        for j in range(xs.shape[0]):
            a = _group(xs[j], params)  # -1 off the action grid
            q[j], reasons[j] = _lwr(cands, bins, state, a, xs[j], params, bounds, work)
    else:
        for j in range(xs.shape[0]):
            a = _group(xs[j], params)
            own = brute_candidates(store, state, xs[j], params.radius2, params.scales)
            q[j], reasons[j] = _lwr(own, _binned(own, params), state, a, xs[j], params, bounds,
                                    work)  # fmt: skip
    return Batch(q, reasons, cands, Stamp(n, q_min, q_max, state))


@njit(cache=True, error_model="numpy")
def _lwr(cands, bins, state, a, xa, params, bounds, work):
    """Algorithm 1, steps 1-5, for one query (state, xa) over (s, a) or (s, u) on its
    candidates: (q, reason). Steps 1 and 3 are its own (the sums binned by action, the hull
    walked bin by bin); steps 2, 4 and 5 are every value model's (`_factor`, then `_fit`'s
    Cholesky and `_solved`)."""
    for _ in range(2):
        reason = _lwr_factored(cands, bins, state, a, xa, params, work)
        if reason != NEEDS_WEIGHTS:
            break
        # X'X too near singular to skip the weights: bin them (`not bins.weighted` is True here,
        # passed as a bool so that numba compiles one signature, not a second for Literal[True])
        bins = _binned_as(cands, params, not bins.weighted)
    if reason == ZERO_FIT:  # every candidate holds +0.0: X'Wq = 0, so the fit is +0.0
        return 0.0, OK
    if reason != OK:
        return params.q_default, reason
    mats, rows = work
    z = (state[0], state[1], state[2], xa)
    return _solved(mats[2], rows[0][30:35], z, N_INPUTS, mats[4, 0], params, bounds)


@njit(cache=True, error_model="numpy", inline="always")
def _lwr_factored(cands, bins, state, a, xa, params, work):
    """`_lwr` up to step 4's factorisation: OK with X'WX's Cholesky factor in work's third
    matrix and X'Wq in the sums' last five (work's first row), or the fallback's reason. No
    value enters but X'Wq, so fitted Q iteration keeps the factor (`fqi_plan`)."""
    mats, rows = work
    total = _query_sums(cands, bins, a, xa, params, rows[0], rows[1])
    # Step 1: fewer than k neighbours strictly closer than D.
    if int(total[14]) < params.min_points:
        return TOO_FEW
    xtx, xtwx, low, inv = mats[0], mats[1], mats[2], mats[3]
    _fill_symmetric(xtx, total, 0)
    _fill_symmetric(xtwx, total, 15)
    # Step 2: M = (X'X)⁻¹; singular when badly conditioned.
    if not _factor(xtx, low, inv, params):
        return SINGULAR
    # Step 3: the independent variable hull, x̃'Mx̃ <= max_i of the hat matrix's diagonal.
    if params.use_ivh and not _inside_hull(cands, bins, state, a, xa, params, inv):
        return OUTSIDE_HULL
    if not bins.weighted:  # every candidate holds +0.0 (see `zero_fit_holds`)
        if zero_fit_holds(xtx, low, inv, params, int(total[14])):
            return ZERO_FIT
        return NEEDS_WEIGHTS
    # Step 4's factorisation: X'WX = LL'.
    if not _cholesky(xtwx, low):
        return SINGULAR
    return OK


@njit(cache=True, error_model="numpy", inline="always")
def _factor(xtx, low, inv, params):
    """Algorithm 1, step 2, for every value model: X'X = LL' by Cholesky and inv = L⁻¹, so
    M = (X'X)⁻¹ = inv'·inv; False (singular) when Cholesky fails or the reciprocal condition
    number is below rcond."""
    if not _cholesky(xtx, low):
        return False
    _invert_lower(low, inv)
    return reciprocal_condition(xtx, low, inv) >= params.rcond


@njit(cache=True, error_model="numpy", inline="always")
def _fit(xtwx, rhs, z, n, low, beta, params, bounds):
    """Algorithm 1, steps 4 and 5, for every value model: β by Cholesky of X'WX, the prediction
    x̃'β at the first n coordinates of z, then the Q bounds: (q, reason)."""
    if not _cholesky(xtwx, low):
        return params.q_default, SINGULAR
    return _solved(low, rhs, z, n, beta, params, bounds)


@njit(cache=True, error_model="numpy", inline="always")
def _solved(low, rhs, z, n, beta, params, bounds):
    """Steps 4 and 5 once X'WX = low·low': β, the prediction x̃'β, the finite check and the Q
    bounds: (q, reason)."""
    beta = _solve_cholesky(low, rhs, beta)
    q = beta[n]
    for r in range(n):
        q += beta[r] * z[r]
    if not math.isfinite(q):  # never let NaN or inf reach the training set
        return params.q_default, SINGULAR
    # Step 5: the Q bounds.
    q_min, q_max = bounds
    if params.use_bounds and (q < q_min or q > q_max):
        return params.q_default, OUT_OF_BOUNDS
    return q, OK


# While a prediction's neighbours all hold +0.0 (a sparse reward not yet propagated to them, as
# for most of a run from scratch), X'Wq = 0 and its fit x̃'β is exactly +0.0 whatever the
# weights: they can change only whether X'WX's Cholesky fails. It cannot when X'X is far from
# singular: every weight lies in (κ, 1], so cond₂(X'WX) ≤ cond₂(X'X)/κ ≤ 1/(κ·rc), rc the
# 1-norm reciprocal condition of X'X (cond₂ ≤ cond₁ for a symmetric matrix), and Cholesky in
# floating point completes when 20·p^{5/2}·cond₂·u < 1 (Demmel's bound with van der Sluis'
# scaling, u = 2⁻⁵³). With κ·rc ≥ 1e-9 (the sums' rounding, N·p·u, far below it), cond₂ ≤ 1e9
# and the bound is 1e-4: the prediction is (+0.0, OK) without one exp (docs/design.md §3).
ZERO_FIT_MARGIN = 1e-9


@njit(cache=True, error_model="numpy")
def all_zero(values):
    """Whether every value is +0.0 (a −0.0 counts as not: a pull would turn it into +0.0)."""
    for v in values:
        if v != 0.0 or math.copysign(1.0, v) < 0.0:
            return False
    return True


@njit(cache=True, error_model="numpy")
def zero_fit_holds(xtx, low, inv, params, count):
    """Whether X'WX's Cholesky is sure to succeed for any weights in (κ, 1], once X'X passed
    step 2 (low, inv its factor and that factor's inverse): then a fit to +0.0 values is
    (+0.0, OK) without the weights."""
    kappa = math.exp(-params.radius2 / params.h2) * (1.0 - 1e-9)  # the smallest weight
    rc = reciprocal_condition(xtx, low, inv)
    return kappa * rc >= ZERO_FIT_MARGIN + 1e-14 * count


@njit(cache=True, error_model="numpy")
def learn(model, transition, batch):
    """Algorithm 2 on one transition (s, action, r, s', terminal); returns (q_t, reason,
    neighbours, weights) of step 3 and appends the new point to the set and the index.

    `batch` is what the caller already predicted at s for every action (the policy's choice),
    or `no_batch()`: when it was made on this very set and these bounds, it gives q_t and its
    neighbours bit for bit, and saves a query."""
    store, index, params = model
    state, action, reward, next_state, terminal = transition
    xa = params.action_inputs[action]
    # Step 1: the reward range, before any prediction (it sets the bounds of steps 2 and 3).
    _see_reward(store, reward)
    # Step 2: q' = max_a' Q(s', a'), or 0 at a terminal state.
    q_next = 0.0
    if not terminal:
        after = predict_actions(model, next_state, params.action_inputs)
        q_next = after.q.max()
        for r in after.reasons:
            store.reason_counts[r] += 1
    # Step 3: (q_t, K, w) = predict(s, a).
    if _batch_holds(batch, model, state):
        q_t, reason, ids, w = _one_of(batch, action, xa, params)
    else:
        own = predict_actions(model, state, params.action_inputs[action : action + 1])
        q_t, reason, ids, w = _one_of(own, 0, xa, params)
    store.reason_counts[reason] += 1
    _update(model, (state[0], state[1], state[2], xa), reward + params.gamma * q_next, q_t, ids, w)
    return q_t, reason, ids, w


@njit(cache=True, error_model="numpy")
def _see_reward(store, reward):
    """Step 1 of Algorithm 2: the reward range seen so far (both ends start at 0)."""
    store.rewards[0] = min(store.rewards[0], reward)
    store.rewards[1] = max(store.rewards[1], reward)


@njit(cache=True, error_model="numpy")
def _update(model, x, target, q_t, ids, w):
    """Steps 4 and 5 of Algorithm 2 at x = (s, a), after the target r + γq' and (q_t, K, w)."""
    store, _, params = model
    # Step 4: q_new = q_t + α(r + γq' − q_t); (x, q_new) joins S below, after step 5.
    q_new = q_t + params.alpha * (target - q_t)
    # Step 5: pull each neighbour towards q_new by its own weight (none if q_t fell back).
    for j in range(ids.shape[0]):
        i = ids[j]
        store.values[i] += params.alpha * w[j] * (q_new - store.values[i])
    append_point(model, x, q_new)


@njit(cache=True, error_model="numpy")
def _holds(made, model, state):
    """Whether a prediction stamped `made` was made at `state` on the current set and bounds."""
    store, _, params = model
    q_min, q_max = q_bounds(store, params)
    return (made.n == store.size[0] and made.q_min == q_min and made.q_max == q_max
            and made.state[0] == state[0] and made.state[1] == state[1]
            and made.state[2] == state[2])  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _scratch():
    """`_lwr`'s scratch space: five P×P matrices and two rows of bin sums."""
    return _scratch_low(P)


@njit(cache=True, error_model="numpy", inline="always")
def _scratch_low(p):
    """Algorithm 1's scratch space for p = n + 1 regression parameters: five p×p matrices and
    two rows of NS sums."""
    return np.empty((5, p, p)), np.empty((2, NS))


@njit(cache=True, error_model="numpy")
def backups(model, states, rewards, terminal, gamma):
    """One sweep of fitted Q iteration (the value ladder's Rung 2, docs/design.md §7): for each
    stored transition r_i + γ·max_a' Q̂(s'_i, a'), or r_i at a terminal. Nothing is counted."""
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = rewards[i]
        if not terminal[i]:
            s = (states[i, 0], states[i, 1], states[i, 2])
            out[i] += gamma * predict_actions(model, s, model.params.action_inputs).q.max()
    return out


@njit(cache=True, error_model="numpy")
def _one_of(batch, j, xa, params):
    """Query j of a batch (action input xa): q, reason, and its neighbours and weights when it
    used them."""
    if batch.reasons[j] != OK:
        return batch.q[j], batch.reasons[j], np.empty(0, dtype=np.int64), np.empty(0)
    ids, w = neighbours_and_weights(batch.cands, xa, params)
    return batch.q[j], batch.reasons[j], ids, w


@njit(cache=True, error_model="numpy")
def _batch_holds(batch, model, state):
    """Whether `batch` was made at `state`, for every action, on the current set and bounds."""
    params = model.params
    return batch.q.shape[0] == params.action_inputs.shape[0] and _holds(batch.made, model, state)


@njit(cache=True, error_model="numpy")
def no_batch():
    """A batch that never holds: `learn` then predicts q_t itself."""
    empty = Candidates(np.empty(0, dtype=np.int64), np.empty((0, 4)), np.empty(0), np.empty(0))
    return Batch(np.empty(0), np.empty(0, dtype=np.int64), empty, NEVER)


@njit(cache=True, error_model="numpy")
def append_point(model, x, q):
    """Row n of the set becomes (x, q), and the index learns of it. The caller made room."""
    store, index, _ = model
    i = store.size[0]
    if i >= store.values.shape[0] or (
        index.use_grid
        and (index.n_chunks[0] >= index.chunk_len.shape[0] or i >= index.scratch.shape[0])
    ):
        raise RuntimeError("no room for a training point: reserve first")  # fmt: skip
    for r in range(4):
        store.points[i, r] = x[r]
    store.values[i] = q
    if index.use_grid:
        grid_insert(index, i, x)
    store.size[0] = i + 1


@njit(cache=True, error_model="numpy")
def append_points(model, points, values):
    """Rows n.. of the set become (points, values), in order, as `append_point` one by one."""
    for i in range(points.shape[0]):
        p = points[i]
        append_point(model, (p[0], p[1], p[2], p[3]), values[i])


@njit(cache=True, error_model="numpy")
def neighbours_and_weights(cands, xa, params):
    """The neighbours of the query with action input xa among the candidates, in index order,
    with the weights the fit gave them (for Algorithm 2's step 5)."""
    m = 0
    ids = np.empty(cands.ids.shape[0], dtype=np.int64)
    w = np.empty(cands.ids.shape[0])
    for j in range(cands.ids.shape[0]):
        da = cands.x[j, 3] - xa
        if is_neighbour(cands.part[j], da, params.radius2, params.scales):
            ids[m] = cands.ids[j]
            w[m] = weight(cands.part[j], da, params.h2, params.scales)
            m += 1
    return ids[:m], w[:m]


@njit(cache=True, error_model="numpy")
def _neighbours_only(cands, xa, radius2, scales):
    keep = np.flatnonzero(neighbour_mask(cands, xa, radius2, scales))
    return Candidates(cands.ids[keep], cands.x[keep], cands.q[keep], cands.part[keep])


@njit(cache=True, error_model="numpy")
def neighbour_mask(cands, xa, radius2, scales):
    keep = np.empty(cands.ids.shape[0], dtype=np.bool_)
    for j in range(cands.ids.shape[0]):
        keep[j] = is_neighbour(cands.part[j], cands.x[j, 3] - xa, radius2, scales)
    return keep


@njit(cache=True, error_model="numpy")
def neighbour_ids(cands, xa, radius2, scales):
    """The candidates that are neighbours of the query with action input xa, in index order."""
    return cands.ids[neighbour_mask(cands, xa, radius2, scales)]


@njit(cache=True, error_model="numpy", inline="always")
def is_neighbour(part, da, radius2, scales):
    """Step 1's test, ‖x_i − x‖² < D², as state part + action part: the one place it is
    written, so every index and every path tests a point with the same arithmetic. Distances
    are scaled per input (`scales`, 1.0 with one bandwidth: the same bits as unscaled)."""
    return part + da * da * scales[3] < radius2


@njit(cache=True, error_model="numpy", inline="always")
def state_factor(part, h2):
    return math.exp(-part / h2)


@njit(cache=True, error_model="numpy", inline="always")
def action_factor(da, h2, scales):
    return math.exp(-(da * da * scales[3]) / h2)


@njit(cache=True, error_model="numpy", inline="always")
def weight(part, da, h2, scales):
    """Step 4's weight exp(−‖x_i − x‖²/h²), factored as exp(−part/h²)·exp(−da²/h²) so that
    points sharing a state part share its factor across actions (see `_binned`). With a
    bandwidth per input, ‖·‖²/h² is Σ_k Δ_k²/h_k² (`scales`)."""
    return state_factor(part, h2) * action_factor(da, h2, scales)


# == Continuous actions (docs/design.md §6.1) ===============================================
# The action is u in [-1, 1]: turn by π·u, then move. HEDGER's input is a = (u + 1)/2. The
# maximiser predicts the n_actions lattice points, then refines around the best `ok` one with
# Brent's bounded method, a line-by-line port of scipy.optimize.minimize_scalar(method="bounded")
# (scipy's `_minimize_scalar_bounded`, the same float operations in the same order, so it visits
# the same points; tests check it against scipy on the same functions). Compiled because it runs
# at every step inside the compiled episode loops, where a call into scipy per step would cost
# more than the whole discrete step (see `make bench`).

MAX_REDRAWS = 64  # bump avoidance: uniform redraws of u before the fine-lattice fallback
FALLBACK_POINTS = 720  # that fallback's lattice: every half degree of turn
BRENT_XATOL = 1e-5  # scipy's default absolute tolerance in u
BRENT_MAXITER = 500  # scipy's default
# The lookahead's tolerance (afterstates with real actions, docs/design.md §6.6): 1e-3 in u is a
# heading within 0.18° (u·π is the turn), and each evaluation costs a lookahead prediction
LOOKAHEAD_XATOL = 1e-3
_SQRT_EPS = math.sqrt(2.2e-16)  # scipy's constants, written as scipy writes them
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))


@njit(cache=True, error_model="numpy", inline="always")
def lattice_u(i, n_actions):
    """Discrete action i as a real action: u_i = ((i+1)·2/n + 1) mod 2 − 1 (the 360° turn is 0)."""
    return ((i + 1) * 2.0 / n_actions + 1.0) % 2.0 - 1.0


@njit(cache=True, error_model="numpy", inline="always")
def action_input(u):
    """HEDGER's action input a = (u + 1)/2 in [0, 1]."""
    return (u + 1.0) * 0.5


@njit(cache=True, error_model="numpy")
def move_u(x, y, heading, u, geometry):
    """One step with real action u: turn by π·u (counterclockwise for u > 0), then move."""
    return advance(x, y, (heading + math.pi * u) % TWO_PI, geometry)


@njit(cache=True, error_model="numpy", inline="always")
def random_u(rng):
    """u uniform on [-1, 1): ε-exploration and evaluation noise."""
    return -1.0 + 2.0 * rng.random()


@njit(cache=True, error_model="numpy")
def supplied_u(heading, rng):
    """Phase one's controller: the new heading uniform on (0, π), as the turn u that gets there,
    wrapped into [-π, π) and divided by π. A draw at 0 or π (not forward) is drawn again."""
    while True:
        new = math.pi * rng.random()
        if math.sin(new) > FORWARD_TOL:
            break
    return (((new - heading) + math.pi) % TWO_PI - math.pi) / math.pi


@njit(cache=True, error_model="numpy")
def avoid_bump_u(u, pose, geometry, rng):
    """A blocked u is replaced by a uniform draw from the unblocked ones: rejection sampling,
    at most MAX_REDRAWS uniform draws on [-1, 1); should all be blocked (the free arc is at
    least a quarter of the circle, so this happens with odds below 1e-8), one uniformly among
    the unblocked points of a lattice of FALLBACK_POINTS; when every move is blocked, u stays
    (the robot turns in place)."""
    x, y, heading = pose
    if not move_u(x, y, heading, u, geometry)[3]:
        return u
    for _ in range(MAX_REDRAWS):
        v = random_u(rng)
        if not move_u(x, y, heading, v, geometry)[3]:
            return v
    free = np.empty(FALLBACK_POINTS)
    m = 0
    for k in range(FALLBACK_POINTS):
        v = -1.0 + 2.0 * k / FALLBACK_POINTS
        if not move_u(x, y, heading, v, geometry)[3]:
            free[m] = v
            m += 1
    if m == 0:
        return u
    return free[rng.integers(0, m)]


@njit(cache=True, error_model="numpy")
def make_scope(model, state):
    """The candidates of `state` and their bins, made once for every prediction there."""
    store, index, params = model
    q_min, q_max = q_bounds(store, params)
    cands = state_candidates(store, index, state, params.radius2, params.scales)
    bins = _binned(cands, params)
    return Scope(cands, bins, Stamp(store.size[0], q_min, q_max, state))


@njit(cache=True, error_model="numpy")
def no_scope():
    """A scope that never holds: `learn_u` then predicts q_t itself."""
    b = no_batch()
    bins = Bins(np.empty((0, NS)), np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64),
                np.empty(0, dtype=np.int64), 0, True)  # fmt: skip
    return Scope(b.cands, bins, NEVER)


@njit(cache=True, error_model="numpy")
def predict_in(model, scope, xa, work):
    """Algorithm 1 at (scope's state, action input xa): (q, reason). The grid reuses the
    scope's candidates and bins; brute force scans every point for this query, as
    `predict_actions` does, so both give the same bits."""
    store, index, params = model
    bounds = (scope.made.q_min, scope.made.q_max)
    a = _group(xa, params)
    if index.use_grid:
        return _lwr(scope.cands, scope.bins, scope.made.state, a, xa, params, bounds, work)
    own = brute_candidates(store, scope.made.state, xa, params.radius2, params.scales)
    return _lwr(own, _binned(own, params), scope.made.state, a, xa, params, bounds, work)


@njit(cache=True, error_model="numpy")
def maximise(model, state):
    """The greedy action (docs/design.md §6.1), its value: the lattice, then Brent's bounded method
    on [u* − 2/n, u* + 2/n] ∩ [−1, 1] around the best `ok` lattice point u* (ties: the lowest
    u), kept only if `ok` and at least the lattice best. No `ok` lattice point: reason is not
    OK and q is the best lattice prediction (q_default), for q' as the discrete learner has it;
    the policy then draws a random action."""
    params = model.params
    lattice, n = params.lattice_u, params.lattice_u.shape[0]
    scope = make_scope(model, state)
    work = _scratch()
    lq = np.empty(n)
    lr = np.empty(n, dtype=np.int64)
    best = -1
    for k in range(n):
        lq[k], lr[k] = predict_in(model, scope, params.action_inputs[k], work)
        if lr[k] == OK and (best < 0 or lq[k] > lq[best]):
            best = k
    if best < 0:
        return Best(lattice[0], lq.max(), lr[0], scope, lq, lr, math.nan, math.nan, -1, 0)
    u0, q0 = lattice[best], lq[best]
    lo, hi = max(u0 - 2.0 / n, -1.0), min(u0 + 2.0 / n, 1.0)
    bu, bq, br, nfev = _brent_max(model, scope, lo, hi, work, BRENT_XATOL)
    if br == OK and bq >= q0:
        return Best(bu, bq, OK, scope, lq, lr, bu, bq, br, nfev)
    return Best(u0, q0, OK, scope, lq, lr, bu, bq, br, nfev)


@njit(cache=True, error_model="numpy")
def _brent_max(model, scope, lo, hi, work, xatol):
    """Maximise Q(state, u) over (lo, hi) by minimising −Q with scipy's bounded Brent method
    (absolute tolerance `xatol` in u, maxiter BRENT_MAXITER); refusals count as q_default, as
    predicted.
    `scope` is what is maximised (`_value_at`): a state's Scope (Q), or a `Lookahead`
    (afterstates with real actions). Returns (u, q, reason, evaluations) of the best point."""
    a, b = lo, hi
    fulc = a + _GOLDEN * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    x = xf
    q, rx = _value_at(model, scope, x, work)
    fx = -q
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # try a parabolic fit
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if (abs(p) < abs(0.5 * q * r)) and (p > q * (a - xf)) and (p < q * (b - xf)):
                rat = (p + 0.0) / q
                x = xf + rat
                if ((x - a) < tol2) or ((b - x) < tol2):
                    si = _sign(xm - xf) + (1.0 if (xm - xf) == 0 else 0.0)
                    rat = tol1 * si
            else:
                golden = True
        if golden:  # a golden-section step
            e = (a - xf) if xf >= xm else (b - xf)
            rat = _GOLDEN * e
        si = _sign(rat) + (1.0 if rat == 0 else 0.0)
        x = xf + si * max(abs(rat), tol1)
        qu, ru = _value_at(model, scope, x, work)
        fu = -qu
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx, rx = x, fu, ru
        else:
            if x < xf:
                a = x
            else:
                b = x
            if (fu <= fnfc) or (nfc == xf):
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif (fu <= ffulc) or (fulc == xf) or (fulc == nfc):
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= BRENT_MAXITER:
            break
    return xf, -fx, rx, num


@njit(cache=True, error_model="numpy", inline="always")
def _sign(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, error_model="numpy")
def learn_u(model, transition, scope):
    """Algorithm 2 with a real action u (docs/design.md §6.1): q' from the maximiser at s'; q_t from
    `scope` (the policy's maximiser at s) when it holds, bit for bit, else predicted afresh.
    Counts the reasons of the lattice predictions at s' and of q_t."""
    store, index, params = model
    state, u, reward, next_state, terminal = transition
    xa = action_input(u)
    # Step 1: the reward range, before any prediction.
    _see_reward(store, reward)
    # Step 2: q' from the maximiser at s', or 0 at a terminal state.
    q_next = 0.0
    if not terminal:
        after = maximise(model, next_state)
        q_next = after.q
        for r in after.lattice_reasons:
            store.reason_counts[r] += 1
    # Step 3: (q_t, K, w) = predict(s, a), reusing the policy's scope when it still holds.
    if not _holds(scope.made, model, state):
        scope = make_scope(model, state)
    work = _scratch()
    q_t, reason = predict_in(model, scope, xa, work)
    store.reason_counts[reason] += 1
    ids, w = np.empty(0, dtype=np.int64), np.empty(0)
    if reason == OK:
        ids, w = neighbours_and_weights(scope.cands, xa, params)
    _update(model, (state[0], state[1], state[2], xa), reward + params.gamma * q_next, q_t, ids, w)
    return q_t, reason, ids, w


@njit(cache=True, error_model="numpy")
def greedy_u(model, obs, rng):
    """The maximiser's u, or a uniformly random u when no lattice point is `ok`; with the
    scope it predicted in (for q_t)."""
    best = maximise(model, obs)
    if best.reason == OK:
        return best.u, best.scope
    return random_u(rng), best.scope


# == Afterstates (docs/design.md §6.4) ===========================================================
# The robot knows its own motion: an action turns it, then it moves `speed` px. So Q(s, a) is
# r + γ·V(p'), p' the pose after the move, and HEDGER can learn V over positions alone, (d, w),
# choosing by one-step lookahead (Sutton and Barto's afterstates). The twelve candidate positions
# of one choice lie within one step of each other, far inside the neighbour radius, so their
# predictions share almost all neighbours and the errors that would reorder them cancel; over
# (s, a) each action's prediction has neighbours of its own. Points live in the same store and
# index as HEDGER's, as (d, w, 0, 0), so the index's state test is the exact distance in (d, w);
# Algorithm 1 is the same (radius, k, hull, LWR, bounds) with X = (d, w, 1), and Algorithm 2 the
# same with the target max_a [r(s, a) + γ·V̂(p'(s, a))].

NOTHING_MADE = (np.empty(0), np.empty(0, dtype=np.int64))  # no lookahead to reuse


@njit(cache=True, error_model="numpy")
def predict_low(model, z, n_in, work):
    """Algorithm 1 at the first n_in coordinates of z = (z0, z1, z2): two inputs for
    afterstates, (d, w, 0), three for directions, (d, w, θ′); the points are stored as (z, 0).
    Returns (q, reason, candidates); every candidate is a neighbour (the index tests the exact
    distance over z), with weight exp(−‖·‖²/h²). Steps 1 and 3 are its own (the sums point by
    point, the hull over every candidate); steps 2, 4 and 5 are `_lwr`'s (`_factor`, `_fit`)."""
    store, index, params = model
    cands = state_candidates(store, index, z, params.radius2, params.scales)
    return _predict_low_on(model, cands, z, n_in, work)


@njit(cache=True, error_model="numpy")
def _predict_low_on(model, cands, z, n_in, work):
    """`predict_low` on the neighbours of z that `state_candidates` found."""
    store, _, params = model
    p = n_in + 1
    mats, rows = work
    # Step 1: fewer than k neighbours.
    if cands.ids.shape[0] < params.min_points:
        return params.q_default, TOO_FEW, cands
    xtx, xtwx, low, inv = mats[0], mats[1], mats[2], mats[3]
    rhs, row = rows[0, :p], rows[1, :p]
    zero = all_zero(cands.q)
    _direct_sums(cands, n_in, params.h2, xtx, xtwx, rhs, row, not zero)
    # Step 2: M = (X'X)⁻¹; singular when badly conditioned.
    if not _factor(xtx, low, inv, params):
        return params.q_default, SINGULAR, cands
    # Step 3: the hull, x̃'Mx̃ <= max_i of the hat matrix's diagonal.
    if params.use_ivh and not _inside_hull_low(cands, z, n_in, inv, row):
        return params.q_default, OUTSIDE_HULL, cands
    # Steps 4 and 5: the weighted fit and the Q bounds.
    if zero:
        if zero_fit_holds(xtx, low, inv, params, cands.ids.shape[0]):
            return 0.0, OK, cands
        _direct_sums(cands, n_in, params.h2, xtx, xtwx, rhs, row, zero)  # weighted: zero is True
    q, reason = _fit(xtwx, rhs, z, n_in, low, mats[4, 0], params, q_bounds(store, params))
    return q, reason, cands


@njit(cache=True, error_model="numpy")
def _direct_sums(cands, n, h2, xtx, xtwx, rhs, row, weighted):
    """X'X, and unless not `weighted` X'WX and X'Wq, over every candidate, in index order, with
    rows (x_1..x_n, 1). Only the lower triangles are summed (Cholesky reads no more), then
    mirrored: X'X's upper triangle holds the same products (x_r·x_c = x_c·x_r exactly)."""
    p = n + 1
    rhs[:] = 0.0
    xtx[:] = 0.0
    xtwx[:] = 0.0
    row[:] = 1.0
    for j in range(cands.ids.shape[0]):
        for r in range(n):
            row[r] = cands.x[j, r]
        if weighted:
            wj = state_factor(cands.part[j], h2)
            for r in range(p):
                rhs[r] += wj * row[r] * cands.q[j]
                for c in range(r + 1):
                    xtx[r, c] += row[r] * row[c]
                    xtwx[r, c] += wj * row[r] * row[c]
        else:
            for r in range(p):
                for c in range(r + 1):
                    xtx[r, c] += row[r] * row[c]
    for r in range(p):
        for c in range(r):
            xtx[c, r] = xtx[r, c]
            xtwx[c, r] = xtwx[r, c]


@njit(cache=True, error_model="numpy")
def _inside_hull_low(cands, z, n, inv, row):
    """Step 3 over every candidate: some leverage reaches the query's, x̃'Mx̃."""
    row[:] = 1.0
    for r in range(n):
        row[r] = z[r]
    lev = _lower_norm2_low(inv, row)
    for j in range(cands.ids.shape[0]):
        for r in range(n):
            row[r] = cands.x[j, r]
        if _lower_norm2_low(inv, row) >= lev:
            return True
    return False


@njit(cache=True, error_model="numpy")
def _low_neighbours(cands, reason, h2):
    """Step 3's neighbours and weights of a `predict_low` prediction (for step 5): every
    candidate, each weighted exp(−‖·‖²/h²); none when the prediction fell back."""
    if reason != OK:
        return np.empty(0, dtype=np.int64), np.empty(0)
    wts = np.empty(cands.ids.shape[0])
    for j in range(wts.shape[0]):
        wts[j] = state_factor(cands.part[j], h2)
    return cands.ids, wts


@njit(cache=True, error_model="numpy")
def _pulls(cands, reason, params, target, q_t):
    """Step 5's neighbours and weights for an update whose q_t came from `predict_low`: none
    when q_t fell back, or when every neighbour holds +0.0 and q_new is 0 (each pull would
    leave +0.0 as it is, so no weight is needed)."""
    if reason == OK and all_zero(cands.q) and q_t + params.alpha * (target - q_t) == 0.0:
        return np.empty(0, dtype=np.int64), np.empty(0)
    return _low_neighbours(cands, reason, params.h2)


@njit(cache=True, error_model="numpy", inline="always")
def _lower_norm2_low(inv, row):
    """‖inv·row‖² with row = (z, 1): x̃'Mx̃ when M = inv'inv."""
    total = 0.0
    for r in range(row.shape[0]):
        s = 0.0
        for c in range(row.shape[0]):
            s += inv[r, c] * row[c]
        total += s * s
    return total


@njit(cache=True, error_model="numpy")
def lookahead(model, pose, task, reasons):
    """r(s, a) + γ·V̂(p'(s, a)) for every action at `pose`: G for a move into the reward area,
    else γ times V̂ at the position after the move (blocked: where the robot stands). Each
    prediction's reason goes to `reasons`."""
    geometry, params = task.geometry, model.params
    n = geometry.n_actions
    out = np.empty(n)
    work = _scratch_low(3)
    sup = _superset(model, pose, task)
    for a in range(n):
        x, y, _, bumped = move(pose[0], pose[1], pose[2], a, geometry)
        if not bumped and y >= geometry.length - geometry.reward_depth:
            out[a] = task.goal_reward
            reasons[a] = OK
            continue
        d, w, _ = observe3(x, y, 0.0, geometry)
        z = (d, w, 0.0)
        v, reasons[a] = _predict_within(model, sup, z, work)
        out[a] = params.gamma * v
    return out


@njit(cache=True, error_model="numpy")
def _superset(model, pose, task):
    """Every stored afterstate that can be a neighbour of a position one move from `pose`: the
    neighbours within D + δ of where the robot stands, δ the longest move in (d, w) (scaled as
    the distance is): gathered once for all of a choice's predictions."""
    store, index, params = model
    g = task.geometry
    d, w, _ = observe3(pose[0], pose[1], 0.0, g)
    sc = params.scales
    step = g.speed * math.sqrt(sc[0] / (g.length * g.length) + sc[1] / (g.width * g.width))
    reach = math.sqrt(params.radius2) + step * (1.0 + 1e-6) + 1e-12
    return state_candidates(store, index, (d, w, 0.0), reach * reach, sc)


@njit(cache=True, error_model="numpy")
def _predict_within(model, sup, z, work):
    """`predict_low` over afterstates at z = (d, w, 0) on the points of `sup` (in index order)
    closer than D to z: exactly the neighbours `state_candidates` finds at z (the same test on
    the same numbers), read in place, with the same sums in the same order as `_direct_sums`
    and the same hull test. Returns (v, reason). A choice asks this a dozen times of one
    superset, so nothing is copied: the test is repeated for the hull instead."""
    store, _, params = model
    mats, rows = work
    xtx, xtwx, low, inv = mats[0], mats[1], mats[2], mats[3]
    rhs, row = rows[0, :3], rows[1, :3]
    zero = all_zero(sup.q)
    count = _within_sums(sup, z, params, not zero, xtx, xtwx, rhs)
    # Step 1: fewer than k neighbours.
    if count < params.min_points:
        return params.q_default, TOO_FEW
    # Step 2: M = (X'X)⁻¹; singular when badly conditioned.
    if not _factor(xtx, low, inv, params):
        return params.q_default, SINGULAR
    # Step 3: the hull, as `_inside_hull_low` over the same neighbours.
    if params.use_ivh:
        row[0], row[1], row[2] = z[0], z[1], 1.0
        lev = _lower_norm2_low(inv, row)
        inside = False
        for j in range(sup.ids.shape[0]):
            part = _partial_d2(
                sup.x[j, 0], sup.x[j, 1], sup.x[j, 2], z[0], z[1], z[2], params.scales
            )
            if not part < params.radius2:
                continue
            row[0] = sup.x[j, 0]
            row[1] = sup.x[j, 1]
            if _lower_norm2_low(inv, row) >= lev:
                inside = True
                break
        if not inside:
            return params.q_default, OUTSIDE_HULL
    # Steps 4 and 5: the weighted fit and the Q bounds.
    if zero:
        if zero_fit_holds(xtx, low, inv, params, count):
            return 0.0, OK
        _within_sums(sup, z, params, zero, xtx, xtwx, rhs)  # weighted: zero is True here
    return _fit(xtwx, rhs, z, 2, low, mats[4, 0], params, q_bounds(store, params))


@njit(cache=True, error_model="numpy")
def _within_sums(sup, z, params, weighted, xtx, xtwx, rhs):
    """`_predict_within`'s sums over the points of `sup` closer than D to z: X'X, and unless
    not `weighted` X'WX and X'Wq; returns how many points there are."""
    # `_direct_sums` with rows (x0, x1, 1), written out: a product with the row's 1 is exact,
    # so x0 stands for 1·x0 and wj for (wj·1)·1, and each sum adds the same terms in the same
    # order. Only the lower triangles are summed: Cholesky reads no more of either, and X'X's
    # upper triangle holds the same products (x0·x1 = x1·x0 exactly).
    a00 = a10 = a11 = a20 = a21 = a22 = 0.0
    b00 = b10 = b11 = b20 = b21 = b22 = 0.0
    r0 = r1 = r2 = 0.0
    count = 0
    for j in range(sup.ids.shape[0]):
        part = _partial_d2(sup.x[j, 0], sup.x[j, 1], sup.x[j, 2], z[0], z[1], z[2], params.scales)
        if not part < params.radius2:
            continue
        count += 1
        x0, x1, qj = sup.x[j, 0], sup.x[j, 1], sup.q[j]
        a00 += x0 * x0
        a10 += x1 * x0
        a11 += x1 * x1
        a20 += x0
        a21 += x1
        a22 += 1.0
        if weighted:
            wj = state_factor(part, params.h2)
            t0, t1 = wj * x0, wj * x1
            r0 += t0 * qj
            r1 += t1 * qj
            r2 += wj * qj
            b00 += t0 * x0
            b10 += t1 * x0
            b11 += t1 * x1
            b20 += t0
            b21 += t1
            b22 += wj
    xtx[0, 0], xtx[1, 1], xtx[2, 2] = a00, a11, a22
    xtx[1, 0] = xtx[0, 1] = a10
    xtx[2, 0] = xtx[0, 2] = a20
    xtx[2, 1] = xtx[1, 2] = a21
    xtwx[0, 0], xtwx[1, 1], xtwx[2, 2] = b00, b11, b22
    xtwx[1, 0] = xtwx[0, 1] = b10
    xtwx[2, 0] = xtwx[0, 2] = b20
    xtwx[2, 1] = xtwx[1, 2] = b21
    rhs[0], rhs[1], rhs[2] = r0, r1, r2
    return count


@njit(cache=True, error_model="numpy")
def _learn_v_at(model, pose, target, reasons, geometry):
    """Steps 4 and 5 of an afterstate update, for either action space: count the target's
    lookahead reasons, then move V̂ at the afterstate (d, w) of `pose` toward `target`."""
    store, _, params = model
    for r in reasons:
        store.reason_counts[r] += 1
    d, w, _ = observe3(pose[0], pose[1], 0.0, geometry)
    q_t, reason, cands = predict_low(model, (d, w, 0.0), 2, _scratch_low(3))
    store.reason_counts[reason] += 1
    ids, wts = _pulls(cands, reason, params, target, q_t)
    _update(model, (d, w, 0.0, 0.0), target, q_t, ids, wts)
    return q_t, reason


@njit(cache=True, error_model="numpy")
def learn_v(model, pose, reward, task, made):
    """Algorithm 2 over afterstates at the pose a transition started from: step 1 as HEDGER's;
    the target is max_a of the lookahead (step 2); q_t = V̂(s) with its neighbours (step 3);
    steps 4 and 5 as HEDGER's, at x = (d, w, 0, 0). `made` is the policy's lookahead at this
    pose (or empty): nothing has joined the set since, so it stands in, bit for bit, when the
    bounds did not move either. Returns (q_t, reason)."""
    store, _, params = model
    before = q_bounds(store, params)
    _see_reward(store, reward)
    reasons = np.empty(task.geometry.n_actions, dtype=np.int64)
    if made[0].shape[0] == task.geometry.n_actions and q_bounds(store, params) == before:
        target = made[0].max()
        reasons[:] = made[1]
    else:
        target = lookahead(model, pose, task, reasons).max()
    return _learn_v_at(model, pose, target, reasons, task.geometry)


# == Directions of motion (docs/design.md §6.5) ===================================================
# Q(s, a) depends on the pose and the heading after the turn, not on (θ, a) apart: every (θ, a)
# that leaves in the same direction makes the same move. With (d, w, θ′), θ′ = (θ − (i+1)/n) mod 1
# the angle to the target after the turn (0.5: heading straight at it), in place of (θ, a), the
# twelve pairs that move alike share their data, and the actions at one state are ranked by one
# smooth function of θ′. Algorithms 1 and 2 are HEDGER's with three inputs (X = (d, w, θ′, 1)).


@njit(cache=True, error_model="numpy", inline="always")
def direction(state, a, n_actions):
    """θ′: the angle to the target after turning by action a, as a fraction of a turn."""
    return (state[2] - (a + 1.0) / n_actions) % 1.0


@njit(cache=True, error_model="numpy")
def predict_directions(model, state, n_actions):
    """Q of every action at `state` over (d, w, θ′): (q, reasons)."""
    q = np.empty(n_actions)
    reasons = np.empty(n_actions, dtype=np.int64)
    work = _scratch_low(4)
    for a in range(n_actions):
        z = (state[0], state[1], direction(state, a, n_actions))
        q[a], reasons[a], _ = predict_low(model, z, 3, work)
    return q, reasons


@njit(cache=True, error_model="numpy")
def learn_direction(model, transition, n_actions):
    """Algorithm 2 over (d, w, θ′): steps 1, 4 and 5 as HEDGER's; q' the max over the actions at
    s' (step 2); q_t with its neighbours at (s, θ′ of a) (step 3). Returns (q_t, reason)."""
    store, _, params = model
    state, action, reward, next_state, terminal = transition
    _see_reward(store, reward)  # step 1
    q_next = 0.0
    if not terminal:  # step 2
        after, reasons = predict_directions(model, next_state, n_actions)
        q_next = after.max()
        for r in reasons:
            store.reason_counts[r] += 1
    z = (state[0], state[1], direction(state, action, n_actions))
    q_t, reason, cands = predict_low(model, z, 3, _scratch_low(4))  # step 3
    store.reason_counts[reason] += 1
    target = reward + params.gamma * q_next
    ids, wts = _pulls(cands, reason, params, target, q_t)
    _update(model, (z[0], z[1], z[2], 0.0), target, q_t, ids, wts)
    return q_t, reason


# == Afterstates with real actions (docs/design.md §6.6) ========================================
# V over the position after the move, as above, with u in [-1, 1]: the choice maximises
# r + γ·V̂(p'(s, u)) over u by the maximiser of §6.1 (the lattice, then Brent's bounded method
# around the best `ok` lattice point) on the lookahead instead of on Q; Algorithm 2's target is
# the same maximum.


class Lookahead(NamedTuple):
    """What the maximiser evaluates for afterstates with real actions: r + γ·V̂(p'(pose, u)),
    with the stored afterstates that can be neighbours (`_superset`)."""

    pose: tuple[float, float, float]
    task: Task
    cands: Candidates


@njit(cache=True, error_model="numpy")
def lookahead_u(model, sup, pose, task, u, work):
    """r(s, u) + γ·V̂(p'(s, u)) and its reason: G for a move into the reward area, else γ times
    V̂ at the position after the move (blocked: where the robot stands); `sup` is
    `_superset(model, pose, task)`."""
    geometry = task.geometry
    x, y, _, bumped = move_u(pose[0], pose[1], pose[2], u, geometry)
    if not bumped and y >= geometry.length - geometry.reward_depth:
        return task.goal_reward, OK
    d, w, _ = observe3(x, y, 0.0, geometry)
    z = (d, w, 0.0)
    v, reason = _predict_within(model, sup, z, work)
    return model.params.gamma * v, reason


def _value_at(model, target, u, work):
    """The maximiser's objective at real action u: (value, reason)."""


@overload(_value_at, jit_options=JIT)
def _value_at_of(model, target, u, work):
    if isinstance(target, types.BaseNamedTuple) and target.instance_class is Lookahead:
        return lambda model, target, u, work: lookahead_u(
            model, target.cands, target.pose, target.task, u, work
        )
    return lambda model, target, u, work: predict_in(model, target, action_input(u), work)


@njit(cache=True, error_model="numpy")
def maximise_v(model, pose, task):
    """The greedy u at `pose` and its lookahead value: the lattice, then Brent's bounded method
    on [u* − 2/n, u* + 2/n] ∩ [−1, 1] around the best `ok` lattice point u* (ties: the lowest
    u), kept only if `ok` and at least the lattice best (the maximiser of `maximise`, on
    r + γ·V̂(p'(s, u))). No `ok` lattice point: reason is not OK and the value is the best
    lattice one. Returns (u, value, reason, lattice values, lattice reasons)."""
    params = model.params
    lattice, n = params.lattice_u, params.lattice_u.shape[0]
    work = _scratch_low(3)
    sup = _superset(model, pose, task)
    lq = np.empty(n)
    lr = np.empty(n, dtype=np.int64)
    best = -1
    for k in range(n):
        lq[k], lr[k] = lookahead_u(model, sup, pose, task, lattice[k], work)
        if lr[k] == OK and (best < 0 or lq[k] > lq[best]):
            best = k
    if best < 0:
        return lattice[0], lq.max(), lr[0], lq, lr
    u0, q0 = lattice[best], lq[best]
    lo, hi = max(u0 - 2.0 / n, -1.0), min(u0 + 2.0 / n, 1.0)
    bu, bq, br, _ = _brent_max(model, Lookahead(pose, task, sup), lo, hi, work, LOOKAHEAD_XATOL)
    if br == OK and bq >= q0:
        return bu, bq, OK, lq, lr
    return u0, q0, OK, lq, lr


@njit(cache=True, error_model="numpy")
def greedy_v_u(model, pose, task, rng):
    """The maximiser's u at `pose`, or a uniformly random u when no lattice point is `ok`; with
    what it found (for Algorithm 2's target)."""
    u, q, reason, _, lr = maximise_v(model, pose, task)
    made = (np.array([q]), lr)
    if reason == OK:
        return u, made
    return random_u(rng), made


@njit(cache=True, error_model="numpy")
def learn_v_u(model, pose, reward, task, made):
    """Algorithm 2 over afterstates with real actions, at the pose the transition started from:
    step 1 as HEDGER's; the target is the maximiser's value (step 2); q_t = V̂(s) with its
    neighbours (step 3); steps 4 and 5 as HEDGER's, at x = (d, w, 0, 0). `made` is the
    policy's maximiser at this pose (its value and lattice reasons, or empty): it stands in, bit
    for bit, when the bounds did not move. Counts the lattice's reasons and q_t's."""
    store, _, params = model
    before = q_bounds(store, params)
    _see_reward(store, reward)
    if made[0].shape[0] == 1 and q_bounds(store, params) == before:
        target = made[0][0]
        reasons = made[1]
    else:
        _, target, _, _, reasons = maximise_v(model, pose, task)
    return _learn_v_at(model, pose, target, reasons, task.geometry)


# == The episode loops ==========================================================================
# One training or evaluation episode of the experiment (docs/design.md §2 and §4) for HEDGER, one
# body each for every value model. What differs between the models is chosen when numba
# compiles the loop, by the type of its last argument `kind`: one of the markers below, each an
# instance of its own class (so no two compare equal, in Python or in numba). Each `_`-helper
# below is overloaded per kind, so the loop reads once and runs as fast as one written for the
# kind at hand. The agents' Python loop (learn/agent.py) draws the same random numbers in the
# same order, so both give the same bytes. The caller resets the environment (which draws the
# start heading) and, for training, reserves room for task.max_steps points.


class TurnKind(NamedTuple):
    """Q over (s, a) on the lattice of turns: actions are indices 0..n_actions-1."""

    code: int = 1


class RealKind(NamedTuple):
    """Q over (s, u): actions are real u in [-1, 1] (docs/design.md §6.1)."""

    code: int = 2


class AfterstateKind(NamedTuple):
    """V over the position after the move, actions indices chosen by lookahead (§6.4)."""

    code: int = 3


class DirectionKind(NamedTuple):
    """Q over the direction of motion (d, w, θ′), actions indices (§6.5)."""

    code: int = 4


class RealAfterstateKind(NamedTuple):
    """V over the position after the move, real u chosen by the lookahead's maximiser (§6.6)."""

    code: int = 5


class TabularKind(NamedTuple):
    """Not HEDGER: tabular Q-learning (learn/tabular.py), its model a `Table`; actions are
    indices. Its episodes run here too: a run that fails takes 2,000 steps a round, and the
    Python loop costs a hundred microseconds a step."""

    code: int = 6


TURN, REAL, AFTERSTATE, DIRECTION = TurnKind(), RealKind(), AfterstateKind(), DirectionKind()
REAL_AFTERSTATE = RealAfterstateKind()
KINDS = (TURN, REAL, AFTERSTATE, DIRECTION, REAL_AFTERSTATE)  # HEDGER's value models
TABULAR = TabularKind()


class Table(NamedTuple):
    """Tabular Q-learning's state for the compiled episodes: Q[d bin, w bin, θ bin, action],
    the reward range seen (r_min, r_max) and the transitions learned from (one entry)."""

    q: np.ndarray
    rewards: np.ndarray
    size: np.ndarray
    alpha: float
    gamma: float


@njit(cache=True, error_model="numpy")
def table_cell(q, obs):
    """The cell of Q[d bin, w bin, θ bin, action] an observation falls in: 1.0 falls in the
    last bin."""
    nd, nw, nt = q.shape[0], q.shape[1], q.shape[2]
    i = min(int(obs[0] * nd), nd - 1)
    return i, min(int(obs[1] * nw), nw - 1), min(int(obs[2] * nt), nt - 1)


@njit(cache=True, error_model="numpy")
def table_learn(table, transition):
    """Tabular Q-learning's rule, for the compiled episodes and `TabularQ.update`:
    Q(s, a) += α (r + γ max_a' Q(s', a') − Q(s, a)), max_a' Q = 0 past a terminal."""
    obs, action, reward, next_obs, terminal = transition
    q_next = 0.0
    if not terminal:
        i, j, k = table_cell(table.q, next_obs)
        q_next = table.q[i, j, k].max()
    i, j, k = table_cell(table.q, obs)
    q = table.q[i, j, k, action]
    table.q[i, j, k, action] = q + table.alpha * (reward + table.gamma * q_next - q)
    table.rewards[0] = min(table.rewards[0], reward)
    table.rewards[1] = max(table.rewards[1], reward)
    table.size[0] += 1


@njit(cache=True, error_model="numpy")
def train_episode(model, task, pose, rng, supplied, epsilon, kind):
    """One training round from `pose`: supplied or ε-greedy control with bump avoidance; HEDGER
    learns from every transition. Returns (steps, terminated, return)."""
    geometry = task.geometry
    obs = observe3(pose[0], pose[1], pose[2], geometry)
    ret = 0.0
    steps = 0
    while True:
        # `made`: what the choice predicted at obs (a batch or a scope), reused for q_t.
        action, made = _choose(kind, model, obs, pose, task, rng, supplied, epsilon)
        action = _avoid(kind, action, pose, geometry, rng)  # the action actually taken
        before = pose
        pose, reward, terminated = _step(kind, before, action, task)
        next_obs = observe3(pose[0], pose[1], pose[2], geometry)
        _learn(kind, model, (obs, action, reward, next_obs, terminated), made, (before, task))
        ret += reward
        steps += 1
        obs = next_obs
        if terminated or steps >= task.max_steps:
            return steps, terminated, ret


@njit(cache=True, error_model="numpy")
def eval_episode(model, task, pose, rng, noise, poses, kind):
    """One evaluation episode from `pose`: greedy with action noise, bump avoidance, nothing
    learned. Fills poses[0..steps] (an empty buffer keeps no path) and returns (steps,
    terminated, return)."""
    geometry = task.geometry
    _record(poses, 0, pose)
    ret = 0.0
    steps = 0
    while True:
        if rng.random() < noise:
            action = _random(kind, geometry, rng)
        else:
            action = _greedy(kind, model, observe3(pose[0], pose[1], pose[2], geometry), pose,
                             task, rng)  # fmt: skip
        action = _avoid(kind, action, pose, geometry, rng)
        pose, reward, terminated = _step(kind, pose, action, task)
        ret += reward
        steps += 1
        _record(poses, steps, pose)
        if terminated or steps >= task.max_steps:
            return steps, terminated, ret


@njit(cache=True, error_model="numpy", inline="always")
def _record(poses, i, pose):
    if poses.shape[0] > 0:
        poses[i, 0] = pose[0]
        poses[i, 1] = pose[1]
        poses[i, 2] = pose[2]


@njit(cache=True, error_model="numpy", inline="always")
def _outcome(moved, task):
    """A move's result as the environment reports it: (pose', reward, terminated)."""
    x, y, heading, bumped = moved
    terminated = (not bumped) and y >= task.geometry.length - task.geometry.reward_depth
    reward = task.goal_reward if terminated else 0.0
    return (x, y, heading), reward, terminated


# The steps that differ by kind. Each stub is what Python would see; numba compiles the
# overload's implementation for the kind at hand.
def _choose(kind, model, obs, pose, task, rng, supplied, epsilon):
    """(action, what was predicted at obs): supplied control, or ε-greedy on HEDGER."""


def _random(kind, geometry, rng):
    """A uniformly random action (evaluation noise)."""


def _greedy(kind, model, obs, pose, task, rng):
    """HEDGER's greedy action at obs."""


def _avoid(kind, action, pose, geometry, rng):
    """Bump avoidance."""


def _step(kind, pose, action, task):
    """The environment's step: (pose', reward, terminated)."""


def _learn(kind, model, transition, made, where):
    """Algorithm 2 on the transition, reusing `made` for q_t when it holds; `where` is the pose
    it started from and the task (afterstates look ahead from there)."""


def _is(kind, marker) -> bool:
    """Whether numba's type `kind` is the type of the marker `marker` (TURN, REAL, ...)."""
    return isinstance(kind, types.BaseNamedTuple) and kind.instance_class is type(marker)


def _real(kind) -> bool:
    """Whether actions are real u (REAL, REAL_AFTERSTATE) or indices (TURN, AFTERSTATE,
    DIRECTION, TABULAR)."""
    if _is(kind, REAL) or _is(kind, REAL_AFTERSTATE):
        return True
    if any(_is(kind, k) for k in (*KINDS, TABULAR)):
        return False
    raise TypeError(f"episode kind must be one of kernels.KINDS or TABULAR, not {kind}")


@overload(_choose, jit_options=JIT)
def _choose_kind(kind, model, obs, pose, task, rng, supplied, epsilon):
    if _is(kind, TABULAR):

        def tabular(kind, model, obs, pose, task, rng, supplied, epsilon):
            if supplied:
                return supplied_action(pose[2], task.geometry, rng), 0
            i, j, k = table_cell(model.q, obs)
            return epsilon_greedy_action(model.q[i, j, k], epsilon, rng), 0

        return tabular
    if _is(kind, REAL_AFTERSTATE):

        def real_afterstate(kind, model, obs, pose, task, rng, supplied, epsilon):
            if supplied:
                return supplied_u(pose[2], rng), NOTHING_MADE
            if rng.random() < epsilon:
                return random_u(rng), NOTHING_MADE
            return greedy_v_u(model, pose, task, rng)

        return real_afterstate
    if _is(kind, AFTERSTATE):

        def afterstate(kind, model, obs, pose, task, rng, supplied, epsilon):
            if supplied:
                return supplied_action(pose[2], task.geometry, rng), NOTHING_MADE
            reasons = np.empty(task.geometry.n_actions, dtype=np.int64)
            q = lookahead(model, pose, task, reasons)
            return epsilon_greedy_action(q, epsilon, rng), (q, reasons)

        return afterstate
    if _is(kind, DIRECTION):

        def directions(kind, model, obs, pose, task, rng, supplied, epsilon):
            if supplied:
                return supplied_action(pose[2], task.geometry, rng), 0
            q, _ = predict_directions(model, obs, task.geometry.n_actions)
            return epsilon_greedy_action(q, epsilon, rng), 0

        return directions
    if not _real(kind):

        def discrete(kind, model, obs, pose, task, rng, supplied, epsilon):
            if supplied:
                return supplied_action(pose[2], task.geometry, rng), no_batch()
            batch = predict_actions(model, obs, model.params.action_inputs)
            return epsilon_greedy_action(batch.q, epsilon, rng), batch

        return discrete

    def continuous(kind, model, obs, pose, task, rng, supplied, epsilon):
        if supplied:
            return supplied_u(pose[2], rng), no_scope()
        if rng.random() < epsilon:
            return random_u(rng), no_scope()
        return greedy_u(model, obs, rng)

    return continuous


@overload(_random, jit_options=JIT)
def _random_kind(kind, geometry, rng):
    if not _real(kind):
        return lambda kind, geometry, rng: rng.integers(0, geometry.n_actions)
    return lambda kind, geometry, rng: random_u(rng)


@overload(_greedy, jit_options=JIT)
def _greedy_kind(kind, model, obs, pose, task, rng):
    if _is(kind, TABULAR):

        def tabular(kind, model, obs, pose, task, rng):
            i, j, k = table_cell(model.q, obs)
            return greedy_action(model.q[i, j, k], rng)

        return tabular
    if _is(kind, REAL_AFTERSTATE):
        return lambda kind, model, obs, pose, task, rng: greedy_v_u(model, pose, task, rng)[0]
    if _is(kind, AFTERSTATE):

        def afterstate(kind, model, obs, pose, task, rng):
            reasons = np.empty(task.geometry.n_actions, dtype=np.int64)
            return greedy_action(lookahead(model, pose, task, reasons), rng)

        return afterstate
    if _is(kind, DIRECTION):
        return lambda kind, model, obs, pose, task, rng: greedy_action(
            predict_directions(model, obs, task.geometry.n_actions)[0], rng
        )
    if not _real(kind):
        return lambda kind, model, obs, pose, task, rng: greedy_action(
            predict_actions(model, obs, model.params.action_inputs).q, rng
        )
    return lambda kind, model, obs, pose, task, rng: greedy_u(model, obs, rng)[0]


@overload(_avoid, jit_options=JIT)
def _avoid_kind(kind, action, pose, geometry, rng):
    if not _real(kind):
        return lambda kind, action, pose, geometry, rng: avoid_bump(action, pose, geometry, rng)
    return lambda kind, action, pose, geometry, rng: avoid_bump_u(action, pose, geometry, rng)


@overload(_step, jit_options=JIT)
def _step_kind(kind, pose, action, task):
    if not _real(kind):
        return lambda kind, pose, action, task: _outcome(
            move(pose[0], pose[1], pose[2], action, task.geometry), task
        )
    return lambda kind, pose, action, task: _outcome(
        move_u(pose[0], pose[1], pose[2], action, task.geometry), task
    )


@overload(_learn, jit_options=JIT)
def _learn_kind(kind, model, transition, made, where):
    if _is(kind, TABULAR):
        return lambda kind, model, transition, made, where: table_learn(model, transition)
    if _is(kind, REAL_AFTERSTATE):
        return lambda kind, model, transition, made, where: learn_v_u(
            model, where[0], transition[2], where[1], made
        )
    if _is(kind, AFTERSTATE):
        return lambda kind, model, transition, made, where: learn_v(
            model, where[0], transition[2], where[1], made
        )
    if _is(kind, DIRECTION):
        return lambda kind, model, transition, made, where: learn_direction(
            model, transition, where[1].geometry.n_actions
        )
    if not _real(kind):
        return lambda kind, model, transition, made, where: learn(model, transition, made)
    return lambda kind, model, transition, made, where: learn_u(model, transition, made)


# == The neighbour index (see neighbors.py) =====================================================


@njit(cache=True, error_model="numpy", inline="always")
def _cell(v, cell_side, cells_per_dim):
    c = int(v / cell_side)
    if c < 0:
        return 0
    if c >= cells_per_dim:
        return cells_per_dim - 1
    return c


@njit(cache=True, error_model="numpy", inline="always")
def _gap(v, cell, cell_side):
    """Distance from v to the nearest point of cell number `cell` along one coordinate."""
    lo = cell * cell_side
    if v < lo:
        return lo - v
    hi = lo + cell_side
    return v - hi if v > hi else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _bucket(c0, c1, c2, cells_per_dim, n_buckets):
    if cells_per_dim * cells_per_dim * cells_per_dim <= n_buckets:  # one bucket per cell
        return (c0 * cells_per_dim + c1) * cells_per_dim + c2
    return ((c0 * 73856093) ^ (c1 * 19349663) ^ (c2 * 83492791)) % n_buckets


@njit(cache=True, error_model="numpy")
def grid_insert(index, i, x):
    """Append point number i (input x) to its bucket's last chunk, opening one when full."""
    cs, cpd = index.cell_side, index.cells_per_dim
    b = _bucket(_cell(x[0], cs, cpd), _cell(x[1], cs, cpd), _cell(x[2], cs, cpd), cpd,
                index.n_buckets)  # fmt: skip
    c = index.bucket_tail[b]
    if c == -1 or index.chunk_len[c] == CHUNK:
        new = index.n_chunks[0]
        index.n_chunks[0] += 1
        index.chunk_len[new] = 0
        index.chunk_next[new] = -1
        if c == -1:
            index.bucket_head[b] = new
        else:
            index.chunk_next[c] = new
        index.bucket_tail[b] = new
        c = new
    k = index.chunk_len[c]
    for r in range(4):
        index.chunk_points[c, k, r] = x[r]
    index.chunk_ids[c, k] = i
    index.chunk_len[c] = k + 1


@njit(cache=True, error_model="numpy", inline="always")
def _partial_d2(p0, p1, p2, s0, s1, s2, scales):
    """Squared distance over the three state coordinates, each scaled (`scales`); the action
    term is added last."""
    d0 = p0 - s0
    d1 = p1 - s1
    d2 = p2 - s2
    return (d0 * d0 * scales[0] + d1 * d1 * scales[1]) + d2 * d2 * scales[2]


@njit(cache=True, error_model="numpy")
def _copy_candidates(store, ids, part):
    """The candidates' inputs and values, copied side by side for the per-query passes."""
    c = ids.shape[0]
    cx = np.empty((c, 4))
    cq = np.empty(c)
    for j in range(c):
        i = ids[j]
        for r in range(4):
            cx[j, r] = store.points[i, r]
        cq[j] = store.values[i]
    return Candidates(ids, cx, cq, part)


@njit(cache=True, error_model="numpy")
def brute_candidates(store, state, xa, radius2, scales):
    """Brute force, the reference: every point tested against the one query (state, xa)."""
    n = store.size[0]
    points = store.points
    s0, s1, s2 = state
    keep = np.empty(n, dtype=np.int64)
    part = np.empty(n, dtype=np.float64)
    m = 0
    for i in range(n):
        p = _partial_d2(points[i, 0], points[i, 1], points[i, 2], s0, s1, s2, scales)
        if is_neighbour(p, points[i, 3] - xa, radius2, scales):
            keep[m] = i
            part[m] = p
            m += 1
    return _copy_candidates(store, keep[:m], part[:m])


@njit(cache=True, error_model="numpy")
def state_candidates(store, index, state, radius2, scales):
    """Every point whose partial squared distance to `state` is below D², in index order: the
    only points that can be neighbours of a query at this state, whatever its action."""
    if index.use_grid:
        ids, part = gather_candidates(store, index, state, radius2, scales)
        return _copy_candidates(store, ids, part)
    n = store.size[0]
    s0, s1, s2 = state
    ids = np.empty(n, dtype=np.int64)
    part = np.empty(n)
    m = 0
    for i in range(n):
        p = _partial_d2(store.points[i, 0], store.points[i, 1], store.points[i, 2], s0, s1, s2,
                        scales)  # fmt: skip
        if p < radius2:
            ids[m] = i
            part[m] = p
            m += 1
    return _copy_candidates(store, ids[:m], part[:m])


# ctz for 64-bit words by de Bruijn multiplication (numba has no count-trailing-zeros).
_DEBRUIJN_INT = 0x03F79D71B4CB0A89
_DEBRUIJN = np.uint64(_DEBRUIJN_INT)
_DEBRUIJN_TABLE = np.zeros(64, dtype=np.int64)
for _k in range(64):
    _DEBRUIJN_TABLE[(((1 << _k) * _DEBRUIJN_INT) & 0xFFFFFFFFFFFFFFFF) >> 58] = _k


@njit(cache=True, error_model="numpy")
def gather_candidates(store, index, state, radius2, scales):
    """Grid: indices (ascending) of the first n points with partial d² < D², and those d²."""
    n = store.size[0]
    s0, s1, s2 = state
    cell_side, cpd, n_buckets = index.cell_side, index.cells_per_dim, index.n_buckets
    marks, scratch = index.marks, index.scratch
    # The cells within SUBDIV of the query's cell in each coordinate, less those whose nearest
    # point is already D or more away. A small margin keeps points at exactly D (up to
    # rounding) among the cells looked at; the exact test below decides.
    # With a bandwidth per input the region is an ellipsoid: D/sqrt(scale) along each axis (the
    # index's cells are sized for the longest, see neighbors.py).
    reach = math.sqrt(radius2) * (1.0 + 1e-9) + 1e-12
    r0 = math.sqrt(radius2 / scales[0]) * (1.0 + 1e-9) + 1e-12
    r1 = math.sqrt(radius2 / scales[1]) * (1.0 + 1e-9) + 1e-12
    r2 = math.sqrt(radius2 / scales[2]) * (1.0 + 1e-9) + 1e-12
    hashed = cpd * cpd * cpd > n_buckets
    spans = (
        (_cell(s0 + r0, cell_side, cpd) - _cell(s0 - r0, cell_side, cpd) + 1)
        * (_cell(s1 + r1, cell_side, cpd) - _cell(s1 - r1, cell_side, cpd) + 1)
        * (_cell(s2 + r2, cell_side, cpd) - _cell(s2 - r2, cell_side, cpd) + 1)
    )
    buckets = np.empty(spans, dtype=np.int64)  # the cells looked at (a wider radius: more)
    nb = 0
    for k0 in range(_cell(s0 - r0, cell_side, cpd), _cell(s0 + r0, cell_side, cpd) + 1):
        g0 = _gap(s0, k0, cell_side)
        for k1 in range(_cell(s1 - r1, cell_side, cpd), _cell(s1 + r1, cell_side, cpd) + 1):
            g1 = _gap(s1, k1, cell_side)
            for k2 in range(_cell(s2 - r2, cell_side, cpd),
                            _cell(s2 + r2, cell_side, cpd) + 1):  # fmt: skip
                g2 = _gap(s2, k2, cell_side)
                if g0 * g0 * scales[0] + g1 * g1 * scales[1] + g2 * g2 * scales[2] >= reach * reach:
                    continue
                if nb == buckets.shape[0]:  # numba checks no bounds: never write past the end
                    raise RuntimeError("grid query spans more cells than SUBDIV allows")
                buckets[nb] = _bucket(k0, k1, k2, cpd, n_buckets)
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
        c = index.bucket_head[buckets[j]]
        while c != -1:
            for k in range(index.chunk_len[c]):
                i = index.chunk_ids[c, k]
                if i >= n:
                    continue
                cp = index.chunk_points
                p = _partial_d2(cp[c, k, 0], cp[c, k, 1], cp[c, k, 2], s0, s1, s2, scales)
                if p < radius2:
                    marks[i >> 6] |= np.uint64(1) << np.uint64(i & 63)
                    scratch[i] = p
                    m += 1
                    lowest = min(lowest, i)
                    highest = max(highest, i)
            c = index.chunk_next[c]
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


# == Sums over neighbour sets ===================================================================
# A prediction needs 35 running sums over its neighbours: X'X (for the hull), X'WX and X'Wq (for
# the fit). The queries of a batch share their state, so a point's weight factors (`weight`).
# A point whose action input is one of the actions (its group g) is a neighbour of a contiguous
# range [lo, hi] of actions around g; points with the same (g, lo, hi) form a bin, whose sums of
# exp(-p/h²)-weighted terms are made once and shared by every action in the range, each scaling
# them by exp(-(a_g - a)²/h²). Every query combines its bins in one fixed order, then adds the
# points off the action grid one by one, so a single query gives bit for bit what a batch gives,
# with either index. A query off the action grid (a = -1) sums each neighbour on its own.


@njit(cache=True, error_model="numpy", inline="always")
def _add_point(s, p0, p1, p2, p3, q, e):
    _add_plain(s, p0, p1, p2, p3)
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


@njit(cache=True, error_model="numpy", inline="always")
def _add_plain(s, p0, p1, p2, p3):
    """`_add_point`'s first 15 sums (X'X and the count), the same operations in the same order."""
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


@njit(cache=True, error_model="numpy")
def action_reach(action_inputs, radius2):
    """(1 / spacing, reach): the actions' even spacing inverted, and how many actions apart a
    point and a query can be and still be neighbours. Computed once, into Params."""
    n_act = action_inputs.shape[0]
    spacing = (action_inputs[n_act - 1] - action_inputs[0]) / (n_act - 1)
    return (n_act - 1) / (action_inputs[n_act - 1] - action_inputs[0]), min(
        int(math.sqrt(radius2) / spacing) + 1, n_act - 1
    )


@njit(cache=True, error_model="numpy", inline="always")
def _group(aj, params):
    """The action whose input is exactly aj, or -1 for an input off the action grid."""
    action_inputs = params.action_inputs
    k = int(math.floor((aj - action_inputs[0]) * params.inv_spacing + 0.5))  # the nearest
    if 0 <= k < action_inputs.shape[0] and action_inputs[k] == aj:
        return k
    return -1


@njit(cache=True, error_model="numpy", inline="always")
def _bin_of(p, g, action_inputs, radius2, scales, reach):
    """The bin of an on-grid point: the range of actions it is a neighbour of, found with
    `is_neighbour` itself; |a_g - a| only grows away from g, so the range ends at the first
    failure on each side."""
    n_act = action_inputs.shape[0]
    ag = action_inputs[g]
    lo = g
    while lo > 0 and is_neighbour(p, ag - action_inputs[lo - 1], radius2, scales):
        lo -= 1
    hi = g
    while hi < n_act - 1 and is_neighbour(p, ag - action_inputs[hi + 1], radius2, scales):
        hi += 1
    if g - lo > reach or hi - g > reach:  # numba checks no bounds: never index past the end
        raise RuntimeError("a neighbour's action range exceeds the reach")
    return (g * (reach + 1) + (g - lo)) * (reach + 1) + (hi - g)


@njit(cache=True, error_model="numpy")
def _binned(cands, params):
    """`_binned_as`, without the weights where every candidate holds +0.0 (see `_lwr`)."""
    return _binned_as(cands, params, not all_zero(cands.q))


@njit(cache=True, error_model="numpy")
def _binned_as(cands, params, weighted):
    """Sort the candidates into bins (sums, first member, next member) and list the off-grid
    ones; all in index order. Not `weighted`: the weighted sums are left at 0."""
    action_inputs, radius2 = params.action_inputs, params.radius2
    n_act = action_inputs.shape[0]
    reach = params.reach
    n_bins = n_act * (reach + 1) * (reach + 1)
    c = cands.ids.shape[0]
    sums = np.empty((n_bins, NS))  # a bin's row is zeroed when its first member arrives
    first = np.full(n_bins, -1, dtype=np.int64)
    last = np.empty(n_bins, dtype=np.int64)
    nxt = np.empty(c, dtype=np.int64)
    off = np.empty(c, dtype=np.int64)
    n_off = 0
    cx, cp = cands.x, cands.part
    for j in range(c):
        g = _group(cx[j, 3], params)
        if g < 0:
            off[n_off] = j
            n_off += 1
            continue
        b = _bin_of(cp[j], g, action_inputs, radius2, params.scales, reach)
        if first[b] == -1:
            sums[b, :] = 0.0
        if weighted:
            _add_point(sums[b], cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3], cands.q[j],
                       state_factor(cp[j], params.h2))  # fmt: skip
        else:
            _add_plain(sums[b], cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3])
        nxt[j] = -1
        if first[b] == -1:
            first[b] = j
        else:
            nxt[last[b]] = j
        last[b] = j
    return Bins(sums, first, nxt, off[:n_off], reach, weighted)


@njit(cache=True, error_model="numpy")
def _query_sums(cands, bins, a, xa, params, total, extra):
    """The 35 sums over the neighbours of the query with action input xa (action a, or -1 off
    the grid): its bins in a fixed order, each scaled by its action factor, then the off-grid
    neighbours, each with its own weight, into `total` (`extra`: scratch of NS entries)."""
    total[:] = 0.0
    h2, radius2 = params.h2, params.radius2
    cx, cp = cands.x, cands.part
    if a >= 0:
        n_act = params.action_inputs.shape[0]
        reach = bins.reach
        for g in range(max(a - reach, 0), min(a + reach, n_act - 1) + 1):
            f = action_factor(params.action_inputs[g] - xa, h2, params.scales)
            for dl in range(max(g - a, 0), reach + 1):
                for dh in range(max(a - g, 0), reach + 1):
                    b = (g * (reach + 1) + dl) * (reach + 1) + dh
                    if bins.first[b] == -1:
                        continue
                    s = bins.sums[b]
                    for k in range(15):
                        total[k] += s[k]
                    for k in range(15, NS):
                        total[k] += f * s[k]
        singles = bins.off
    else:
        singles = np.arange(cands.ids.shape[0])
    if singles.shape[0] > 0:
        extra[:] = 0.0
        for j in singles:
            da = cx[j, 3] - xa
            if is_neighbour(cp[j], da, radius2, params.scales):
                e = weight(cp[j], da, h2, params.scales) if bins.weighted else 0.0
                _add_point(extra, cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3], cands.q[j], e)
        for k in range(NS):
            total[k] += extra[k]
    return total


@njit(cache=True, error_model="numpy")
def _inside_hull(cands, bins, state, a, xa, params, inv):
    """Step 3: x̃'Mx̃ <= max_i of the hat matrix's diagonal, so the first neighbour whose
    leverage reaches x̃'Mx̃ settles it, in whatever order they are visited."""
    cx = cands.x
    lev = _lower_norm2(inv, state[0], state[1], state[2], xa)
    if a >= 0:
        n_act = params.action_inputs.shape[0]
        reach = bins.reach
        for g in range(max(a - reach, 0), min(a + reach, n_act - 1) + 1):
            for dl in range(max(g - a, 0), reach + 1):
                for dh in range(max(a - g, 0), reach + 1):
                    j = bins.first[(g * (reach + 1) + dl) * (reach + 1) + dh]
                    while j != -1:
                        if _lower_norm2(inv, cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3]) >= lev:
                            return True
                        j = bins.nxt[j]
        singles = bins.off
    else:
        singles = np.arange(cands.ids.shape[0])
    for j in singles:
        if is_neighbour(cands.part[j], cx[j, 3] - xa, params.radius2, params.scales):
            if _lower_norm2(inv, cx[j, 0], cx[j, 1], cx[j, 2], cx[j, 3]) >= lev:
                return True
    return False


# == 5×5 linear algebra, written out (LAPACK's call overhead dominates systems this small) ======


@njit(cache=True, error_model="numpy", inline="always")
def _fill_symmetric(a, t, o):
    """a = the symmetric 5×5 matrix whose upper triangle, row by row, is t[o:o+15]."""
    k = o
    for r in range(P):
        for c in range(r, P):
            a[r, c] = t[k]
            a[c, r] = t[k]
            k += 1


@njit(cache=True, error_model="numpy", inline="always")
def _cholesky(a, low):
    """Lower Cholesky factor of the symmetric matrix a (p×p: 5 for Q over (s, a), 4 for
    directions, 3 for afterstates) into low; False if not positive definite."""
    for i in range(a.shape[0]):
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


@njit(cache=True, error_model="numpy", inline="always")
def _solve_cholesky(low, rhs, beta):
    """beta = (low·low')⁻¹·rhs, by forward then back substitution."""
    n = low.shape[0]
    for r in range(n):
        s = rhs[r]
        for k in range(r):
            s -= low[r, k] * beta[k]
        beta[r] = s / low[r, r]
    for r in range(n - 1, -1, -1):
        s = beta[r]
        for k in range(r + 1, n):
            s -= low[k, r] * beta[k]
        beta[r] = s / low[r, r]
    return beta


@njit(cache=True, error_model="numpy", inline="always")
def _invert_lower(low, inv):
    """inv = low⁻¹ for a lower-triangular matrix."""
    n = low.shape[0]
    for j in range(n):
        inv[j, j] = 1.0 / low[j, j]
        for i in range(j + 1, n):
            s = 0.0
            for k in range(j, i):
                s -= low[i, k] * inv[k, j]
            inv[i, j] = s / low[i, i]
        for i in range(j):
            inv[i, j] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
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


@njit(cache=True, error_model="numpy")
def reciprocal_condition(a, low, inv):
    """1-norm reciprocal condition number of SPD a, 1 / (‖a‖₁ ‖a⁻¹‖₁) as LAPACK defines it,
    from its Cholesky factor (low) and that factor's inverse (inv); a⁻¹ = inv'·inv."""
    n = a.shape[0]
    norm_a = 0.0
    norm_inv = 0.0
    for c in range(n):
        col_a = 0.0
        col_inv = 0.0
        for r in range(n):
            col_a += abs(a[r, c])
            s = 0.0
            for k in range(n):
                s += inv[k, r] * inv[k, c]
            col_inv += abs(s)
        norm_a = max(norm_a, col_a)
        norm_inv = max(norm_inv, col_inv)
    return 1.0 / (norm_a * norm_inv)


# == The value ladder's backups (docs/design.md §7) ===============================================
# Rung 2 of the ladder for the kinds beyond Q over (s, a) (whose sweep is `backups`, above): one
# sweep of fitted iteration over a run's stored transitions, every target from the current set,
# nothing counted. Each is the kind's own greedy value at s' (or, over afterstates, at s itself).


@njit(cache=True, error_model="numpy")
def backups_u(model, states, rewards, terminal, gamma):
    """Real actions: r_i + γ·max_u Q̂(s'_i, u) by the maximiser (§6.1), or r_i at a terminal."""
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = rewards[i]
        if not terminal[i]:
            s = (states[i, 0], states[i, 1], states[i, 2])
            out[i] += gamma * maximise(model, s).q
    return out


@njit(cache=True, error_model="numpy")
def backups_directions(model, states, rewards, terminal, gamma, n_actions):
    """Directions of motion: r_i + γ·max over the actions at s'_i of Q̂(d, w, θ′), or r_i."""
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = rewards[i]
        if not terminal[i]:
            s = (states[i, 0], states[i, 1], states[i, 2])
            out[i] += gamma * predict_directions(model, s, n_actions)[0].max()
    return out


@njit(cache=True, error_model="numpy")
def backups_v(model, poses, task):
    """Afterstates: max_a [r(s_i, a) + γ·V̂(p'(s_i, a))] at each pose, Algorithm 2's target."""
    out = np.empty(poses.shape[0])
    reasons = np.empty(task.geometry.n_actions, dtype=np.int64)
    for i in range(poses.shape[0]):
        out[i] = lookahead(model, (poses[i, 0], poses[i, 1], poses[i, 2]), task, reasons).max()
    return out


@njit(cache=True, error_model="numpy")
def backups_v_u(model, poses, task):
    """Afterstates with real actions: max over u of r(s_i, u) + γ·V̂(p'(s_i, u)) at each pose by
    the policy's maximiser (`maximise_v`), Algorithm 2's target."""
    out = np.empty(poses.shape[0])
    for i in range(poses.shape[0]):
        out[i] = maximise_v(model, (poses[i, 0], poses[i, 1], poses[i, 2]), task)[1]
    return out


# == Fitted Q iteration over (s, a), planned once (the value ladder's Rung 2, docs/design.md §7) ==
# A sweep of `backups` predicts Q̂(s'_i, a') for every stored transition i and action a', and a
# ladder runs up to a hundred sweeps over the same points. Only the values change between sweeps:
# each query's neighbours, weights, X'X, hull test and the Cholesky factor of X'WX are the same
# every time. So `fqi_plan` does those once (`_lwr_factored`), and `fqi_sweep` redoes only what
# the values enter, the right-hand side X'Wq, with the same terms added in the same order as
# `_binned` and `_query_sums`, and solves with the kept factor as `_lwr` does (`_solved`): every
# target is bit for bit `backups`'s (tests/test_ladder.py). A state whose candidates include a
# point off the action grid, or a set too large to keep (`FQI_MAX_CANDIDATES`), is predicted as
# before.

FQI_MAX_CANDIDATES = 40_000_000  # about 0.6 GB kept; a larger set is swept as before
FQI_SOLVE = -1  # a query whose fit is solved each sweep (else its fallback reason)
FQI_UNPLANNED = -2  # a state predicted by `predict_actions` each sweep


class FqiPlan(NamedTuple):
    """What every sweep shares. Per state i: its candidates cand_ids/cand_e/cand_bin between
    starts[i] and starts[i+1] (index order; e their state factor), which bins hold any
    (filled), and per action its status (FQI_SOLVE, a reason, or FQI_UNPLANNED for the whole state)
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
def fqi_candidate_count(model, states, terminal):
    """How many candidates a plan would keep (the grid's search alone, no sums)."""
    store, index, params = model
    total = 0
    for i in range(states.shape[0]):
        if not terminal[i]:
            s = (states[i, 0], states[i, 1], states[i, 2])
            total += gather_candidates(store, index, s, params.radius2, params.scales)[0].shape[0]
    return total


@njit(cache=True, error_model="numpy")
def fqi_plan(model, states, terminal, total):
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
    status = np.full((n, n_act), FQI_UNPLANNED, dtype=np.int64)
    lows = np.zeros((n, n_act, P, P))
    factors = np.empty((n_act, n_act))
    for a in range(n_act):
        for g in range(n_act):
            factors[a, g] = action_factor(xs[g] - xs[a], params.h2, params.scales)
    work = _scratch()
    k = 0
    for i in range(n):
        starts[i] = k
        if terminal[i] or n_act < 2 or not index.use_grid:
            starts[i + 1] = k
            continue
        s = (states[i, 0], states[i, 1], states[i, 2])
        cands = state_candidates(store, index, s, params.radius2, params.scales)
        # weighted (use_grid is True here, a bool like `_binned`'s): the factors are kept
        bins = _binned_as(cands, params, index.use_grid)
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
            reason = _lwr_factored(cands, bins, s, j, xs[j], params, work)
            status[i, j] = FQI_SOLVE if reason == OK else reason
            if reason == OK:
                lows[i, j, :, :] = work[0][2]
    return FqiPlan(starts, cand_ids, cand_e, cand_bin, filled, status, lows, factors)


@njit(cache=True, error_model="numpy")
def fqi_sweep(model, plan, states, rewards, terminal, gamma):
    """One sweep of fitted Q iteration on the current values: `kernels.backups`'s targets."""
    store, _, params = model
    xs, reach = params.action_inputs, params.reach
    n_act = xs.shape[0]
    bounds = q_bounds(store, params)
    acc = np.zeros((plan.filled.shape[1], 5))
    rhs = np.empty(P)
    beta = np.empty(P)
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = rewards[i]
        if terminal[i]:
            continue
        s = (states[i, 0], states[i, 1], states[i, 2])
        if plan.status[i, 0] == FQI_UNPLANNED:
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
            if plan.status[i, a] == FQI_SOLVE:
                rhs[:] = 0.0  # `_query_sums`'s bins in its order, each scaled by its factor
                for g in range(max(a - reach, 0), min(a + reach, n_act - 1) + 1):
                    f = plan.factors[a, g]
                    for dl in range(max(g - a, 0), reach + 1):
                        for dh in range(max(a - g, 0), reach + 1):
                            b = (g * (reach + 1) + dl) * (reach + 1) + dh
                            if plan.filled[i, b]:
                                for r in range(5):
                                    rhs[r] += f * acc[b, r]
                z = (s[0], s[1], s[2], xs[a])
                q = _solved(plan.lows[i, a], rhs, z, N_INPUTS, beta, params, bounds)[0]
            best = max(best, q)
        out[i] += gamma * best
    return out
