"""Experiment driver for lab_hedger (issue #18): run_experiment's protocol (Streams.from_seed,
the same train/eval environments and seeds, evaluations at 0, 5, ..., total, final steps over the
last three), with the lab learner and its options.

usage: python scripts/lab/lab_run.py SEEDS key=value ...   e.g. 0-9 mode=1 alpha=0.5 replay=2
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import lab_hedger as L  # noqa: E402

from corridor_rl.common.schema import final_steps
from corridor_rl.run.experiment import Streams
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv, optimal_steps

PARAM_KEYS = {
    "mode",
    "predictor",
    "alpha",
    "gamma",
    "bandwidth",
    "kappa",
    "min_points",
    "ivh",
    "bounds",
    "nb_update",
    "cap_target",
    "double",
    "tval",
    "t_default",
}
DEFAULTS = dict(
    phase1=30,
    phase2=50,
    epsilon=0.1,
    replay=0,
    replay_alpha=None,
    lower=False,
    replay_lower=None,
    env="default",
    ep_replay=0,
    ep_alg2=False,
    ep_window=1,
)
ENVS = {"default": {}, "pillar": {"obstacles": [[150.0, 400.0, 50.0]]}}


def run(seed, **opts):
    o = {**DEFAULTS, **opts}
    pk = {k: v for k, v in o.items() if k in PARAM_KEYS}
    env_cfg = EnvConfig(**ENVS[o["env"]])
    p = L.make_params(n_actions=env_cfg.n_actions, goal_reward=env_cfg.goal_reward, **pk)
    t0 = time.perf_counter()
    streams = Streams.from_seed(seed)
    train_env, eval_env = CorridorEnv.from_config(env_cfg), CorridorEnv.from_config(env_cfg)
    train_env.reset(seed=streams.train_env_seed)
    eval_env.reset(seed=streams.eval_env_seed)
    total = o["phase1"] + o["phase2"]
    st = L.make_store(total * env_cfg.max_steps + 16, p.radius)
    eval_rounds = {0, total} | set(range(5, total + 1, 5))
    ralpha = p.alpha if o["replay_alpha"] is None else o["replay_alpha"]
    rlower = o["lower"] if o["replay_lower"] is None else o["replay_lower"]
    rows = []
    train_steps = []
    starts = []

    def evaluate(r):
        for _ in range(5):
            _, info = eval_env.reset()
            n, ok = L.eval_episode(st, p, eval_env.task, info["pose"], streams.evaluation, 0.05)
            rows.append((r, int(n), bool(ok)))

    evaluate(0)
    for r in range(1, total + 1):
        _, info = train_env.reset()
        sup = r <= o["phase1"]
        n, ok = L.train_episode(
            st,
            p,
            train_env.task,
            info["pose"],
            streams.policy,
            sup,
            float(o["epsilon"]),
            bool(o["lower"]),
        )
        train_steps.append(int(n))
        # reverse replay over the last ep_window episodes' points (ep_replay passes)
        starts.append(int(st.size[0]) - int(n))
        for _ in range(int(o["ep_replay"])):
            L.replay_episode(
                st,
                p,
                starts[-int(o["ep_window"]) :][0],
                int(st.size[0]),
                ralpha,
                bool(rlower),
                bool(o["ep_alg2"]),
                streams.policy,
            )
        for _ in range(int(o["replay"])):
            L.replay_sweep(st, p, ralpha, bool(rlower), streams.policy)
        if r in eval_rounds:
            evaluate(r)
    wall = time.perf_counter() - t0
    rr, ss, succ = zip(*rows, strict=True)
    opt = optimal_steps(train_env.geometry, env_cfg.start_y, env_cfg.start_x)
    late_fail = sum(1 for r_, s_, k in rows if r_ > 40 and not k)
    out = dict(
        seed=seed,
        ratio=final_steps(rr, ss) / opt,
        late_fail=late_fail,
        n=int(st.size[0]),
        wall=wall,
        st=st,
        p=p,
    )
    if o.get("rung1") and o["env"] == "default":
        n = int(st.size[0])
        qs = L.qstar_points(st, p, train_env.geometry, env_cfg.goal_reward)
        if p.tval:  # Q~*_ideal = -T*, T* = 1 + m(p') (fractional steps)
            qs = -(1.0 + np.log(qs / env_cfg.goal_reward) / np.log(p.gamma))
        ratio = st.vals[:n] / qs
        out["val_med"] = float(np.median(ratio))
        out["val_med_last"] = float(np.median(ratio[-2000:]))
        learned = st.vals[:n].copy()
        st.vals[:n] = qs  # Rung 1 in this representation: values := Q*_ideal
        k0 = len(rows)
        for r in (total + 5, total + 10, total + 15):
            evaluate(r)
        out["r1"] = float(np.mean([s_ for _, s_, _ in rows[k0:]])) / opt
        st.vals[:n] = learned
    return out


def parse_seeds(s):
    out = []
    for part in s.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def parse_val(v):
    if v in ("true", "false"):
        return v == "true"
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def sweep(seeds, **opts):
    res = [run(s, **opts) for s in seeds]
    ratios = np.array([r["ratio"] for r in res])
    return dict(
        opts=opts,
        seeds=f"{seeds[0]}-{seeds[-1]}",
        median=float(np.median(ratios)),
        lo=float(ratios.min()),
        hi=float(ratios.max()),
        late_fail=int(sum(r["late_fail"] for r in res)),
        wall=float(np.median([r["wall"] for r in res])),
        ratios=[round(float(x), 3) for x in ratios],
        **(
            {k: float(np.median([r[k] for r in res])) for k in ("val_med", "val_med_last", "r1")}
            if "r1" in res[0]
            else {}
        ),
    )


if __name__ == "__main__":
    seeds = parse_seeds(sys.argv[1])
    opts = dict(kv.split("=", 1) for kv in sys.argv[2:])
    opts = {k: parse_val(v) for k, v in opts.items()}
    out = sweep(seeds, **opts)
    print(json.dumps(out))
    with open(__file__.rsplit("/", 1)[0] + "/results.jsonl", "a") as f:
        f.write(json.dumps(out) + "\n")
