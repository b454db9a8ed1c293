"""End-to-end benchmark: the default experiment, a 1,000-round run and the 10-seed sweep.

Writes outputs/bench/run.csv. Every ratio compares two things measured in this same run.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from bench_hedger import loaded_hedger
from omegaconf import OmegaConf
from tqdm import tqdm

from corridor_rl import kernels
from corridor_rl.learn.config import HedgerConfig
from corridor_rl.run.config import EvalConfig, ScheduleConfig, TrainConfig, structured
from corridor_rl.run.experiment import run_experiment
from corridor_rl.run.files import load_agent
from corridor_rl.sim.config import EnvConfig

CLI = [sys.executable, "-m", "corridor_rl.cli.main", "train"]
LONG_ROUNDS = 1000


def experiment_config(
    index: str, rounds: int = 80, eval_every: int = 5, actions: str = "discrete"
) -> TrainConfig:
    cfg = TrainConfig(progress=False, env=EnvConfig(actions=actions))
    cfg.agent = HedgerConfig(index=index)
    if rounds != 80:
        cfg.schedule = ScheduleConfig(phase1_rounds=30, phase2_rounds=rounds - 30)
        cfg.eval = EvalConfig(every=eval_every, episodes=1)
    return cfg


def timed_experiment(cfg: TrainConfig, out_dir: Path) -> tuple[float, pd.DataFrame, dict]:
    """Wall time of run_experiment alone (no process start, no config composition), its
    train.csv, and its steps (training and evaluation) and final steps to goal."""
    start, cpu = time.perf_counter(), time.process_time()
    summary = run_experiment(cfg, out_dir)
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu
    train = pd.read_csv(out_dir / "train.csv")
    evals = pd.read_csv(out_dir / "eval.csv")
    steps = int(train["steps"].sum() + evals["steps"].sum())
    return wall, train, {"steps": steps, "final_steps": summary["final_steps"], "cpu_s": cpu}


def whole_process(args: list[str], repeats: int) -> tuple[float, float, float]:
    """Median wall time and CPU time (user + system) of `corridor-rl train ARGS` as a process,
    and the peak RSS (MB) of the largest child so far."""
    times, cpus = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            start = time.perf_counter()
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([*CLI, *args, f"hydra.run.dir={tmp}/{i}",
                            f"hydra.sweep.dir={tmp}/sweep{i}"],
                           check=True, capture_output=True)  # fmt: skip
            times.append(time.perf_counter() - start)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return statistics.median(times), statistics.median(cpus), peak_mb


def per_step_us(train: pd.DataFrame, first: int, last: int) -> float:
    """Training time per step from the end of round `first` to the end of round `last`, from
    train.csv's cumulative wall time (the long run evaluates only at its two ends, so no
    evaluation falls inside)."""
    rows = train.set_index("round")
    wall = rows.loc[last, "wall_s"] - rows.loc[first, "wall_s"]
    points = rows.loc[last, "training_points"] - rows.loc[first, "training_points"]
    return wall / points * 1e6


def replay_learner_cost(points: np.ndarray, values: np.ndarray, r_max: float, sizes, k: int = 40):
    """Learner time per training step (one update plus the policy's q_values) at given
    training-set sizes, for the grid and brute force, on the same k real transitions each."""
    rows = []
    for size in tqdm(sizes, desc="replay at sizes", leave=False):
        costs = {}
        results = {}
        for kind in ("grid", "brute"):
            agent = loaded_hedger(kind, points[:size], values[:size], r_max)
            out = []
            start = time.perf_counter()
            for j in range(size, size + k):
                obs, nxt = points[j, :3], points[j + 1, :3]
                action = int(round(points[j, 3] * 12)) - 1
                out.append(agent.q_values(obs))
                out.append(agent.update(obs, action, 0.0, nxt, False).q)
            costs[kind] = (time.perf_counter() - start) / k
            results[kind] = out
        assert all(np.array_equal(a, b) for a, b in zip(*results.values(), strict=True))
        rows.append({"points": size, "grid_s": costs["grid"], "brute_s": costs["brute"]})
    return pd.DataFrame(rows)


def preset(name: str) -> TrainConfig:
    """conf/experiment/NAME.yaml over the defaults, as `+experiment=NAME` composes it."""
    conf = Path(__file__).resolve().parent.parent / "conf" / "experiment" / f"{name}.yaml"
    cfg = OmegaConf.merge(structured(OmegaConf.create({})), OmegaConf.load(conf))
    cfg.progress = False
    return OmegaConf.to_object(cfg)


def maximiser_cost(run_dir: Path, cfg: TrainConfig, how: str, n_states: int = 300):
    """Seconds per greedy action of the continuous learner left in run_dir, at the states of
    its own training set: the compiled maximiser, or the same lattice with scipy's bounded
    Brent calling one compiled prediction per evaluation (the alternative the issue names)."""
    from scipy.optimize import minimize_scalar

    agent = load_agent(run_dir, cfg)
    states = agent.points[:: max(1, agent.n // n_states), :3][:n_states]
    n = agent.n_actions
    start = time.perf_counter()
    for s in states:
        if how == "compiled":
            agent.best_action(s)
            continue
        preds = [agent.predict([*s, a]) for a in agent.action_inputs]
        ok = [k for k, p in enumerate(preds) if p.reason == "ok"]
        if ok:
            u0 = agent.lattice_u[max(ok, key=lambda k: preds[k].q)]
            minimize_scalar(lambda u, s=s: -agent.predict([*s, kernels.action_input(u)]).q,
                            bounds=(max(u0 - 2 / n, -1.0), min(u0 + 2 / n, 1.0)),
                            method="bounded")  # fmt: skip
    return (time.perf_counter() - start) / len(states)


def compare_continuous(tmp: Path, repeats: int, add, rows) -> None:
    """The default experiment with continuous actions (docs/design.md §6.1, tuned preset) against
    the discrete one, alternating; then the maximiser, compiled against scipy's
    minimize_scalar. (At the report's alpha = 0.2 the continuous learner of seed 0 gets caught
    in reversal loops that run every episode to the cut-off: minutes, not a speed measure.)"""
    settings = {"discrete": experiment_config("grid"),
                "tuned_continuous": preset("tuned_continuous")}  # fmt: skip
    walls = {name: [] for name in settings}
    infos = {}
    for _ in tqdm(range(repeats), desc="discrete vs continuous", leave=False):
        for name, cfg in settings.items():
            (tmp / name).mkdir(exist_ok=True)
            wall, _, infos[name] = timed_experiment(cfg, tmp / name)
            walls[name].append(wall)
    for name, w in walls.items():
        add(f"default (80 rounds), {name}, in process", "grid", statistics.median(w),
            infos[name]["steps"], final_steps=infos[name]["final_steps"])  # fmt: skip
    discrete, continuous = rows[-2], rows[-1]
    continuous["vs_discrete"] = continuous["wall_s"] / discrete["wall_s"]
    continuous["per_step_vs_discrete"] = discrete["steps_per_s"] / continuous["steps_per_s"]
    tuned = (tmp / "tuned_continuous", settings["tuned_continuous"])
    add("maximiser per state (lattice + Brent), compiled", "grid",
        maximiser_cost(*tuned, "compiled"))  # fmt: skip
    add("maximiser per state (lattice + Brent), scipy minimize_scalar", "grid",
        maximiser_cost(*tuned, "scipy"))  # fmt: skip
    rows[-1]["scipy_vs_compiled"] = rows[-1]["wall_s"] / rows[-2]["wall_s"]


def compare_best(tmp: Path, repeats: int, add, rows) -> None:
    """The best learner (conf/experiment/best.yaml: HEDGER over afterstates), the direction input
    and the best with real actions (best_continuous.yaml: afterstates, real u) against the
    default experiment, side by side and alternating, in process (targets: best at most 3x,
    best_continuous 5x)."""
    settings = {"default": experiment_config("grid"), "best": preset("best"),
                "direction": preset("direction"),
                "best_continuous": preset("best_continuous")}  # fmt: skip
    walls = {name: [] for name in settings}
    infos = {}
    for _ in tqdm(range(repeats), desc="default vs best", leave=False):
        for name, cfg in settings.items():
            (tmp / f"cmp_{name}").mkdir(exist_ok=True)
            wall, _, infos[name] = timed_experiment(cfg, tmp / f"cmp_{name}")
            walls[name].append(wall)
    for name, w in walls.items():
        add(f"default (80 rounds), {name} preset, in process", "grid", statistics.median(w),
            infos[name]["steps"], final_steps=infos[name]["final_steps"])  # fmt: skip
    default = rows[-4]
    for row in rows[-3:]:
        row["vs_default"] = row["wall_s"] / default["wall_s"]


def run(out_dir: Path, repeats: int = 3) -> tuple[pd.DataFrame, pd.DataFrame]:
    rows = []

    def add(name, index, wall, steps=None, **extra):
        rows.append({"run": name, "index": index, "wall_s": wall, "steps": steps,
                     "steps_per_s": steps / wall if steps else None, **extra})  # fmt: skip

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # The default experiment, in process, grid and brute force alternating.
        timed_experiment(experiment_config("grid"), tmp)  # warm the kernels' cache
        walls = {"grid": [], "brute": []}
        cpus = {"grid": [], "brute": []}
        for _ in tqdm(range(repeats), desc="default experiment", leave=False):
            for index in walls:
                wall, _, info = timed_experiment(experiment_config(index), tmp)
                walls[index].append(wall)
                cpus[index].append(info["cpu_s"])
        for index, w in walls.items():
            add("default (80 rounds), in process", index, statistics.median(w), info["steps"],
                cpu_s=statistics.median(cpus[index]), final_steps=info["final_steps"])  # fmt: skip
        rows[-2]["speedup_grid_vs_brute"] = rows[-1]["wall_s"] / rows[-2]["wall_s"]
        compare_continuous(tmp, repeats, add, rows)
        compare_best(tmp, repeats, add, rows)
        process_s, process_cpu, peak_mb = whole_process(["progress=false"], repeats)
        add("default (80 rounds), whole process", "grid", process_s, info["steps"],
            cpu_s=process_cpu, peak_rss_mb=peak_mb)  # fmt: skip

        # 1,000 rounds with the grid, in full; brute force replayed at sampled sizes.
        long_cfg = experiment_config("grid", LONG_ROUNDS, LONG_ROUNDS)
        wall, train, info = timed_experiment(long_cfg, tmp)
        first80 = per_step_us(train, 1, 80)
        overall = per_step_us(train, 1, LONG_ROUNDS)
        last100 = per_step_us(train, LONG_ROUNDS - 100, LONG_ROUNDS)
        n_points = int(train["training_points"].iloc[-1])
        add(f"{LONG_ROUNDS} rounds", "grid", wall, info["steps"], training_points=n_points,
            us_per_step_first80=first80, us_per_step_all=overall, us_per_step_last100=last100,
            slowdown_all_vs_first80=overall / first80,
            slowdown_last100_vs_first80=last100 / first80)  # fmt: skip
        data = np.load(tmp / "hedger.npz")
        sizes = np.linspace(n_points * 0.05, n_points - 100, 6).astype(int)
        replay = replay_learner_cost(data["points"], data["values"],
                                     float(data["reward_range"][1]), sizes)  # fmt: skip
    # End to end: the grid run's own time, plus the learner's extra cost under brute force at
    # every training step, interpolated between the sampled sizes.
    extra = np.interp(np.arange(n_points), replay["points"],
                      replay["brute_s"] - replay["grid_s"]).sum()  # fmt: skip
    add(f"{LONG_ROUNDS} rounds (brute replayed at {len(sizes)} sizes)", "brute", wall + extra,
        info["steps"], speedup_grid_vs_brute=(wall + extra) / wall)  # fmt: skip

    # The 10-seed sweep of the default experiment, basic launcher against joblib.
    for launcher in ("basic", "joblib"):
        seconds, _, _ = whole_process(["+sweep", f"hydra/launcher={launcher}", "progress=false"], 1)
        add(f"+sweep (10 seeds), {launcher} launcher", "grid", seconds)
    rows[-1]["joblib_vs_basic"] = rows[-1]["wall_s"] / rows[-2]["wall_s"]

    table = pd.DataFrame(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    table.to_csv(out_dir / "run.csv", index=False)
    replay.to_csv(out_dir / "replay.csv", index=False)
    return table, replay
