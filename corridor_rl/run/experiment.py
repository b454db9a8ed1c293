"""The two-phase experiment of docs/design.md §4, and what it writes (section 5)."""

from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from corridor_rl.common.schema import EVAL_COLUMNS, PATH_COLUMNS, TRAIN_COLUMNS, final_steps
from corridor_rl.learn.registry import make_agent
from corridor_rl.learn.teachers import make_teacher
from corridor_rl.run.config import TrainConfig
from corridor_rl.run.files import CsvLog, save_agent
from corridor_rl.sim.env import CorridorEnv, optimal_steps

__all__ = ["EVAL_COLUMNS", "PATH_COLUMNS", "TRAIN_COLUMNS", "run_experiment"]


@dataclass
class Streams:
    """Independent random streams from one seed, so evaluating more or less often, or not at
    all, never changes what is learned."""

    train_env_seed: int
    policy: np.random.Generator
    eval_env_seed: int
    evaluation: np.random.Generator
    agent_seed: int  # for what an agent draws outside these generators (a peer's torch)

    @classmethod
    def from_seed(cls, seed: int) -> Streams:
        # The fifth child leaves the first four as they were before it was added.
        train_ss, policy_ss, eval_env_ss, eval_ss, agent_ss = np.random.SeedSequence(seed).spawn(5)
        return cls(
            train_env_seed=int(train_ss.generate_state(1)[0]),
            policy=np.random.default_rng(policy_ss),
            eval_env_seed=int(eval_env_ss.generate_state(1)[0]),
            evaluation=np.random.default_rng(eval_ss),
            agent_seed=int(agent_ss.generate_state(1)[0]),
        )


def round_bar(total: int, show: bool):
    """tqdm's bar over the rounds on a terminal, else None: a run without a bar (a script, a
    sweep's job, a pipe) never imports tqdm, a few hundredths of a second of its start-up."""
    if not (show and sys.stderr.isatty()):
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="train", unit="round")


COMPILING = "compiling the kernels (first run only)"


@contextlib.contextmanager
def compile_notice(bar):
    """While numba compiles a kernel, the bar says so: the first run of a learner on a machine
    would otherwise sit at round 0 for half a minute. numba's event API says when."""
    if bar is None:
        yield
        return
    from numba.core import event

    class Notice(event.Listener):
        def on_start(self, _):
            if bar.postfix != COMPILING:  # nested compiles: once
                bar.set_postfix_str(COMPILING)

        def on_end(self, _):
            pass

    with event.install_listener("numba:compile", Notice()):
        yield


def run_experiment(cfg: TrainConfig, out_dir: Path, progress: bool | None = None) -> dict:
    """Run both phases with evaluations, writing eval.csv, train.csv, paths.csv, then what the
    agent learned (`Agent.save`); returns the summary, which the caller writes last."""
    out_dir = Path(out_dir)
    start, cpu_start = time.perf_counter(), time.process_time()
    streams = Streams.from_seed(cfg.seed)
    train_env, eval_env = CorridorEnv.from_config(cfg.env), CorridorEnv.from_config(cfg.env)
    train_env.reset(seed=streams.train_env_seed)
    eval_env.reset(seed=streams.eval_env_seed)
    agent = make_agent(cfg.agent, cfg.env, streams.agent_seed)
    teacher = make_teacher(cfg)
    schedule = cfg.schedule
    eval_rounds = {0, schedule.total} | set(
        range(cfg.eval.every, schedule.total + 1, cfg.eval.every)
    )
    bar = round_bar(schedule.total, cfg.progress if progress is None else progress)
    eval_rows = []  # (round, steps) of every evaluation episode, for the final steps
    with (
        compile_notice(bar),
        CsvLog(out_dir / "eval.csv", EVAL_COLUMNS) as eval_log,
        CsvLog(out_dir / "train.csv", TRAIN_COLUMNS) as train_log,
        CsvLog(out_dir / "paths.csv", PATH_COLUMNS) as path_log,
    ):
        optimum = optimal_steps(train_env.geometry, cfg.env.start_y, cfg.env.start_x)

        def evaluate(round_: int) -> float:
            """The evaluation of `round_`; returns its mean steps."""
            record = round_ in (0, schedule.total)  # Figure 5's early and late paths
            first = len(eval_rows)
            for episode in range(cfg.eval.episodes):
                ep = agent.eval_episode(eval_env, cfg.eval.noise, streams.evaluation, record)
                phase = schedule.phase(round_)
                eval_log.write(
                    (round_, phase, episode, ep.steps, int(ep.success), ep.ret, env_steps)
                )
                if record:
                    path_log.write_many(
                        (round_, episode, i, x, y, h) for i, (x, y, h) in enumerate(ep.poses)
                    )
                eval_rows.append((round_, ep.steps))
            return float(np.mean([steps for _, steps in eval_rows[first:]]))

        env_steps, rounds = 0, 0  # env_steps: training transitions so far, for eval.csv
        evaluate(0)
        for round_ in range(1, schedule.total + 1):
            phase = schedule.phase(round_)
            reasons_before = agent.reason_counts.copy()
            ep = agent.train_episode(
                train_env,
                teacher if phase == 1 else None,
                cfg.policy.epsilon,
                streams.policy,
                k=round_ - 1,
            )
            reasons = agent.reason_counts - reasons_before
            train_log.write(
                (
                    round_,
                    phase,
                    ep.steps,
                    int(ep.success),
                    ep.ret,
                    agent.n,
                    int(reasons[1:].sum()),
                    *(int(c) for c in reasons[1:]),
                    int(reasons.sum()),
                    round(time.perf_counter() - start, 6),
                    round(time.process_time() - cpu_start, 6),
                )
            )
            env_steps, rounds = env_steps + ep.steps, round_
            if bar is not None:
                bar.set_postfix(phase=phase, steps=ep.steps, points=agent.n)
                bar.update()
            if round_ in eval_rounds:
                mean = evaluate(round_)
                if schedule.stops_early and schedule.stop(round_, mean, env_steps, optimum):
                    break
    if bar is not None:
        bar.close()

    save_agent(agent, out_dir)
    summary = {
        "agent": cfg.agent.name,
        "rounds": rounds,
        "env_steps": env_steps,
        "seed": cfg.seed,
        "final_steps": final_steps(*zip(*eval_rows, strict=True)),
        "optimal_steps": optimum,
        "training_points": agent.n,
        "fallbacks": agent.fallbacks,
        "predictions": int(agent.reason_counts.sum()),
        "q_bounds": list(agent.q_bounds),
        "wall_s": time.perf_counter() - start,
        "cpu_s": time.process_time() - cpu_start,
    }
    return summary
