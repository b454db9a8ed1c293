"""A re-implemented HEDGER for learning-rule experiments (issue #18), numba, with options.

Inputs (`mode`):
  0  the package's x = (d, w, θ, a), a = (i+1)/n                       (4 inputs)
  1  direction of motion: x = (d, w, θ'), θ' = (θ − (i+1)/n) mod 1, the angle to the target
     after the turn (0.5 = heading straight at the target): every (θ, a) that moves the same
     way shares one input, and Q(s, a) depends only on (pose, heading after the turn)   (3 inputs)

Prediction: Algorithm 1 (radius D = h·sqrt(ln 1/κ), k fewest, singular by rcond, hull, LWR,
bounds [r_min, r_max]/(1−γ)); `predictor` 1 = Nadaraya-Watson (kernel averager) on the same
neighbours, weights and hull. Neighbour search: a grid over (d, w) with cells of side D, 3×3
cells per query (exact radius test after).

Learning (Algorithm 2) with options:
  alpha, gamma; nb_update (step 5 on/off);
  cap_target: the target r + γq' is clipped to ≤ goal_reward (upper bound, d);
  lower: at the end of every training episode each of its new points' values is raised to at
         least its observed discounted return G·γ^(T−t−1) (0 if the episode failed) (d);
  replay: sweeps after each training round over every stored transition, in storage order:
         target_i = r_i + γ max_a' Q̂(s'_i, a') (r_i if terminal), clipped to [L_i, G] when
         cap_target/lower are on, then q_i ← q_i + replay_alpha·(target_i − q_i) in place
         (Gauss-Seidel) (c);
  double: van Hasselt's double estimator for the max: points alternate between two sets A/B
         (by index parity); q' = Q_B(s', argmax_a Q_A(s', a)) with A/B chosen at random (b).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from corridor_rl import kernels


class LP(NamedTuple):
    mode: int
    predictor: int
    n_actions: int
    alpha: float
    gamma: float
    h2: float
    radius: float
    radius2: float
    min_points: int
    rcond: float
    use_ivh: bool
    use_bounds: bool
    nb_update: bool
    cap_target: bool
    goal_reward: float
    double: bool
    tval: bool  # learn Q~ = -T, T = steps to go (see module doc)
    t_default: float  # T where HEDGER falls back (tval); bounds are [-t_default, 0]


class LS(NamedTuple):
    pts: np.ndarray  # (cap, 4), only the first `dim` columns used
    vals: np.ndarray
    nxt_state: np.ndarray  # (cap, 3) s'
    rew: np.ndarray
    term: np.ndarray
    lower: np.ndarray  # observed discounted return (lower bound), -1 unknown
    size: np.ndarray  # [n, episode_start]
    rewards: np.ndarray  # r_min, r_max
    head: np.ndarray  # grid heads, cells over (d, w)
    link: np.ndarray  # next point in the same cell
    cells: int
    cell: float


def make_store(cap, radius):
    cells = int(math.ceil(1.0 / radius)) + 1
    return LS(
        np.zeros((cap, 4)),
        np.zeros(cap),
        np.zeros((cap, 3)),
        np.zeros(cap),
        np.zeros(cap, dtype=np.bool_),
        np.full(cap, -1.0),
        np.zeros(2, dtype=np.int64),
        np.zeros(2),
        np.full(cells * cells, -1, dtype=np.int64),
        np.full(cap, -1, dtype=np.int64),
        cells,
        radius,
    )


def make_params(
    mode=0,
    predictor=0,
    n_actions=12,
    alpha=0.2,
    gamma=0.99,
    bandwidth=0.06,
    kappa=0.01,
    min_points=5,
    rcond=1e-10,
    ivh=True,
    bounds=True,
    nb_update=True,
    cap_target=False,
    goal_reward=10.0,
    double=False,
    tval=False,
    t_default=2000.0,
):
    radius = bandwidth * math.sqrt(math.log(1.0 / kappa))
    return LP(
        mode,
        predictor,
        n_actions,
        alpha,
        gamma,
        bandwidth * bandwidth,
        radius,
        radius * radius,
        min_points,
        rcond,
        ivh,
        bounds,
        nb_update,
        cap_target,
        goal_reward,
        double,
        tval,
        t_default,
    )


@njit(cache=True)
def dim_of(p):
    return 4 if p.mode == 0 else 3


@njit(cache=True)
def query_input(state, a, p, out):
    out[0] = state[0]
    out[1] = state[1]
    if p.mode == 0:
        out[2] = state[2]
        out[3] = (a + 1.0) / p.n_actions
    else:
        t = (state[2] - (a + 1.0) / p.n_actions) % 1.0
        out[2] = t
        out[3] = 0.0


@njit(cache=True)
def add_point(st, x, q):
    n = st.size[0]
    for r in range(4):
        st.pts[n, r] = x[r]
    st.vals[n] = q
    cx = min(int(x[0] / st.cell), st.cells - 1)
    cy = min(int(x[1] / st.cell), st.cells - 1)
    c = cx * st.cells + cy
    st.link[n] = st.head[c]
    st.head[c] = n
    st.size[0] = n + 1
    return n


@njit(cache=True)
def gather(st, state, p, parity):
    """Indices of points within D of `state` in (d, w) (a superset of any query's neighbours);
    parity -1: all points, 0/1: only that index parity (double estimator)."""
    cx = min(int(state[0] / st.cell), st.cells - 1)
    cy = min(int(state[1] / st.cell), st.cells - 1)
    out = np.empty(4096, dtype=np.int64)
    m = 0
    for i in range(max(cx - 1, 0), min(cx + 2, st.cells)):
        for j in range(max(cy - 1, 0), min(cy + 2, st.cells)):
            k = st.head[i * st.cells + j]
            while k >= 0:
                if parity < 0 or (k & 1) == parity:
                    dd = st.pts[k, 0] - state[0]
                    dw = st.pts[k, 1] - state[1]
                    if dd * dd + dw * dw < p.radius2:
                        if m == out.shape[0]:
                            bigger = np.empty(2 * m, dtype=np.int64)
                            bigger[:m] = out
                            out = bigger
                        out[m] = k
                        m += 1
                k = st.link[k]
    return out[:m]


@njit(cache=True, inline="always")
def chol(A, Lo, P, rcond):
    """Cholesky A = Lo Lo'; False when a pivot is below rcond × the largest diagonal."""
    dmax = 0.0
    for i in range(P):
        dmax = max(dmax, A[i, i])
    for j in range(P):
        s = A[j, j]
        for k in range(j):
            s -= Lo[j, k] * Lo[j, k]
        if s <= rcond * dmax or s <= 0.0:
            return False
        Lo[j, j] = math.sqrt(s)
        for i in range(j + 1, P):
            t = A[i, j]
            for k in range(j):
                t -= Lo[i, k] * Lo[j, k]
            Lo[i, j] = t / Lo[j, j]
    return True


@njit(cache=True, inline="always")
def fwd_norm2(Lo, v, P, tmp):
    """||Lo^{-1} v||²."""
    s2 = 0.0
    for i in range(P):
        t = v[i]
        for k in range(i):
            t -= Lo[i, k] * tmp[k]
        tmp[i] = t / Lo[i, i]
        s2 += tmp[i] * tmp[i]
    return s2


@njit(cache=True)
def predict(st, cands, x, p, want_nb):
    """Algorithm 1 at x among candidate indices: (q, ok, ids, weights)."""
    dim = dim_of(p)
    P = dim + 1
    ids = np.empty(cands.shape[0], dtype=np.int64)
    w = np.empty(cands.shape[0])
    m = 0
    for j in range(cands.shape[0]):
        k = cands[j]
        d2 = 0.0
        for r in range(dim):
            e = st.pts[k, r] - x[r]
            d2 += e * e
        if d2 < p.radius2:
            ids[m] = k
            w[m] = math.exp(-d2 / p.h2)
            m += 1
    empty_i = np.empty(0, dtype=np.int64)
    empty_w = np.empty(0)
    fb = -p.t_default if p.tval else 0.0
    if m < p.min_points:
        return fb, False, empty_i, empty_w
    xtx = np.zeros((P, P))
    A = np.zeros((P, P))
    b = np.zeros(P)
    row = np.empty(P)
    row[dim] = 1.0
    sw = 0.0
    swq = 0.0
    for j in range(m):
        k = ids[j]
        for r in range(dim):
            row[r] = st.pts[k, r]
        wj = w[j]
        qj = st.vals[k]
        sw += wj
        swq += wj * qj
        for r in range(P):
            b[r] += wj * row[r] * qj
            for c in range(r + 1):
                xtx[r, c] += row[r] * row[c]
                A[r, c] += wj * row[r] * row[c]
    for r in range(P):
        for c in range(r + 1, P):
            xtx[r, c] = xtx[c, r]
            A[r, c] = A[c, r]
    Lo = np.zeros((P, P))
    tmp = np.empty(P)
    if not chol(xtx, Lo, P, p.rcond):
        return fb, False, empty_i, empty_w
    xt = np.empty(P)
    for r in range(dim):
        xt[r] = x[r]
    xt[dim] = 1.0
    if p.use_ivh:
        hq = fwd_norm2(Lo, xt, P, tmp)
        inside = False
        for j in range(m):
            k = ids[j]
            for r in range(dim):
                row[r] = st.pts[k, r]
            if fwd_norm2(Lo, row, P, tmp) >= hq:
                inside = True
                break
        if not inside:
            return fb, False, empty_i, empty_w
    if p.predictor == 1:
        q = swq / sw
    else:
        if not chol(A, Lo, P, 0.0):
            return fb, False, empty_i, empty_w
        # solve Lo Lo' beta = b
        y = np.empty(P)
        for i in range(P):
            t = b[i]
            for k in range(i):
                t -= Lo[i, k] * y[k]
            y[i] = t / Lo[i, i]
        beta = np.empty(P)
        for i in range(P - 1, -1, -1):
            t = y[i]
            for k in range(i + 1, P):
                t -= Lo[k, i] * beta[k]
            beta[i] = t / Lo[i, i]
        q = 0.0
        for r in range(P):
            q += xt[r] * beta[r]
    if not math.isfinite(q):
        return fb, False, empty_i, empty_w
    if p.tval:
        if q < -p.t_default or q > 0.0:
            return fb, False, empty_i, empty_w
    elif p.use_bounds:
        s = 1.0 / (1.0 - p.gamma)
        if q < st.rewards[0] * s or q > st.rewards[1] * s:
            return fb, False, empty_i, empty_w
    if want_nb:
        return q, True, ids[:m].copy(), w[:m].copy()
    return q, True, empty_i, empty_w


@njit(cache=True)
def q_all(st, state, p, parity):
    cands = gather(st, state, p, parity)
    q = np.empty(p.n_actions)
    ok = np.empty(p.n_actions, dtype=np.bool_)
    x = np.empty(4)
    for a in range(p.n_actions):
        query_input(state, a, p, x)
        qa, oka, _, _ = predict(st, cands, x, p, False)
        q[a] = qa
        ok[a] = oka
    return q, ok


@njit(cache=True)
def max_next(st, state, p, rng):
    if not p.double:
        return q_all(st, state, p, -1)[0].max()
    par = 0 if rng.random() < 0.5 else 1
    qa, _ = q_all(st, state, p, par)
    qb, _ = q_all(st, state, p, 1 - par)
    return qb[np.argmax(qa)]


@njit(cache=True)
def learn(st, p, state, a, r, nstate, terminal, rng):
    st.rewards[0] = min(st.rewards[0], r)
    st.rewards[1] = max(st.rewards[1], r)
    qn = 0.0
    if not terminal:
        qn = max_next(st, nstate, p, rng)
    x = np.empty(4)
    query_input(state, a, p, x)
    cands = gather(st, state, p, -1)
    qt, ok, ids, w = predict(st, cands, x, p, True)
    target = r + p.gamma * qn
    if p.tval:
        target = -1.0 if terminal else max(-1.0 + qn, -p.t_default)
    if p.cap_target and target > p.goal_reward:
        target = p.goal_reward
    qnew = qt + p.alpha * (target - qt)
    if p.tval and not ok:
        qnew = target
    if p.nb_update:
        for j in range(ids.shape[0]):
            i = ids[j]
            st.vals[i] += p.alpha * w[j] * (qnew - st.vals[i])
    i = add_point(st, x, qnew)
    st.nxt_state[i, 0], st.nxt_state[i, 1], st.nxt_state[i, 2] = nstate
    st.rew[i] = r
    st.term[i] = terminal


@njit(cache=True)
def train_episode(st, p, task, pose, rng, supplied, epsilon, lower):
    geometry = task.geometry
    obs = kernels.observe3(pose[0], pose[1], pose[2], geometry)
    start = st.size[0]
    steps = 0
    terminated = False
    while True:
        if supplied:
            action = kernels.supplied_action(pose[2], geometry, rng)
        else:
            q, _ = q_all(st, obs, p, -1)
            action = kernels.epsilon_greedy_action(q, epsilon, rng)
        action = kernels.avoid_bump(action, pose, geometry, rng)
        pose, reward, terminated = kernels._step(pose, action, task)
        nobs = kernels.observe3(pose[0], pose[1], pose[2], geometry)
        learn(st, p, obs, action, reward, nobs, terminated, rng)
        steps += 1
        obs = nobs
        if terminated or steps >= task.max_steps:
            break
    end = st.size[0]
    g = task.goal_reward if terminated else 0.0
    for i in range(end - 1, start - 1, -1):  # observed discounted return from each point
        st.lower[i] = g
        g *= p.gamma
        if p.tval:  # -(observed steps to go), or -t_default after a failure
            st.lower[i] = -(end - i) if terminated else -p.t_default
        if lower and st.vals[i] < st.lower[i]:
            st.vals[i] = st.lower[i]
    return steps, terminated


@njit(cache=True)
def replay_sweep(st, p, ralpha, use_lower, rng):
    n = st.size[0]
    change = 0.0
    for i in range(n):
        if st.term[i]:
            target = -1.0 if p.tval else st.rew[i]
        else:
            mx = max_next(st, (st.nxt_state[i, 0], st.nxt_state[i, 1], st.nxt_state[i, 2]), p, rng)
            target = max(-1.0 + mx, -p.t_default) if p.tval else st.rew[i] + p.gamma * mx
        if p.cap_target and target > p.goal_reward:
            target = p.goal_reward
        if use_lower and target < st.lower[i]:
            target = st.lower[i]
        dq = ralpha * (target - st.vals[i])
        st.vals[i] += dq
        change = max(change, abs(dq))
    return change


@njit(cache=True)
def eval_episode(st, p, task, pose, rng, noise):
    geometry = task.geometry
    steps = 0
    terminated = False
    while True:
        if rng.random() < noise:
            action = rng.integers(0, geometry.n_actions)
        else:
            obs = kernels.observe3(pose[0], pose[1], pose[2], geometry)
            q, _ = q_all(st, obs, p, -1)
            action = kernels.greedy_action(q, rng)
        action = kernels.avoid_bump(action, pose, geometry, rng)
        pose, reward, terminated = kernels._step(pose, action, task)
        steps += 1
        if terminated or steps >= task.max_steps:
            return steps, terminated


@njit(cache=True)
def qstar_points(st, p, geometry, goal_reward):
    """Q*_ideal at every stored point, in either input mode (no obstacles; a blocked move is
    scored as if it moved, as the stored moves never are blocked)."""
    n = st.size[0]
    out = np.empty(n)
    goal_y = geometry.length - geometry.reward_depth
    for i in range(n):
        d, w, th = st.pts[i, 0], st.pts[i, 1], st.pts[i, 2]
        y = geometry.length * (1.0 - d)
        x = w * geometry.width
        beta = math.atan2(geometry.length - y, geometry.width / 2.0 - x)
        if p.mode == 0:
            heading = (beta + math.pi - 2.0 * math.pi * th) % (2.0 * math.pi)
            a = int(round(st.pts[i, 3] * p.n_actions)) - 1
            heading = (heading + (a + 1) * 2.0 * math.pi / p.n_actions) % (2.0 * math.pi)
        else:
            heading = (beta + math.pi - 2.0 * math.pi * th) % (2.0 * math.pi)
        ny = y + geometry.speed * math.sin(heading)
        if ny >= goal_y:
            out[i] = goal_reward
        else:
            m = max(1.0, (goal_y - ny) / geometry.speed)
            out[i] = p.gamma * goal_reward * p.gamma ** (m - 1.0)
    return out


@njit(cache=True)
def replay_episode(st, p, start, end, ralpha, use_lower, alg2, rng):
    """Reverse replay of points [start, end) (the episode just run), last first.
    alg2=False: q_i ← q_i + ralpha·(target_i − q_i) on the point itself.
    alg2=True : Algorithm 2 without the append: q_t = predict(x_i) (fallback: q_i),
                q_new = q_t + ralpha·(target_i − q_t); neighbours pulled by ralpha·w (step 5),
                then q_i := q_new.
    target_i = r_i + γ max_a' Q̂(s'_i, a') (r_i if terminal), capped at G (cap_target) and raised
    to the observed return (use_lower)."""
    change = 0.0
    x = np.empty(4)
    for i in range(end - 1, start - 1, -1):
        if st.term[i]:
            target = -1.0 if p.tval else st.rew[i]
        else:
            mx = max_next(st, (st.nxt_state[i, 0], st.nxt_state[i, 1], st.nxt_state[i, 2]), p, rng)
            target = max(-1.0 + mx, -p.t_default) if p.tval else st.rew[i] + p.gamma * mx
        if p.cap_target and target > p.goal_reward:
            target = p.goal_reward
        if use_lower and target < st.lower[i]:
            target = st.lower[i]
        if alg2:
            for r in range(4):
                x[r] = st.pts[i, r]
            cands = gather(st, (x[0], x[1], x[2]), p, -1)
            qt, ok, ids, w = predict(st, cands, x, p, True)
            if not ok:
                qt = st.vals[i]
            qnew = qt + ralpha * (target - qt)
            for j in range(ids.shape[0]):
                k = ids[j]
                if k != i:
                    st.vals[k] += ralpha * w[j] * (qnew - st.vals[k])
            change = max(change, abs(qnew - st.vals[i]))
            st.vals[i] = qnew
        else:
            dq = ralpha * (target - st.vals[i])
            st.vals[i] += dq
            change = max(change, abs(dq))
    return change
