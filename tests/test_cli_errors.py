"""Every config mistake ends before any work: one line on stderr naming the key, the value and
what is allowed, exit code 2, no traceback, and no results written.

Each case runs the command's entry point (tests/helpers.py's run_cli, in process) in its own
directory, in single runs and in sweeps, with the basic and the joblib launcher.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import assert_refused, run_cli, train_refusals

# id -> (overrides, substrings the message must hold: the key, the value, what is allowed)
CASES = {
    "unknown key": (["agent.foo=1"], ["agent.foo=1", "unknown key", "alpha, gamma"]),
    "unknown key appended": (["+agent.foo=1"], ["agent.foo=1", "unknown key"]),
    "unknown top-level key": (["+foo=bar"], ["foo='bar'", "unknown key", "seed"]),
    "wrong type float": (["agent.alpha=abc"], ["agent.alpha='abc'", "must be a number"]),
    "wrong type int": (["seed=1.5"], ["seed=1.5", "must be an integer"]),
    "wrong type bool": (["progress=maybe"], ["progress='maybe'", "true or false"]),
    "null value": (["agent.alpha=null"], ["agent.alpha=None", "must not be null"]),
    "alpha": (["agent.alpha=0"], ["agent.alpha=0", "(0, 1]"]),
    "gamma": (["agent.gamma=1"], ["agent.gamma=1", "[0, 1)"]),
    "bandwidth": (["agent.bandwidth=0"], ["agent.bandwidth=0", "> 0"]),
    "kappa": (["agent.kappa=1"], ["agent.kappa=1", "(0, 1)"]),
    "min_points": (["agent.min_points=4"], ["agent.min_points=4", ">= 5"]),
    "rcond": (["agent.rcond=-1e-3"], ["agent.rcond=-0.001", "> 0"]),
    "index": (["agent.index=kd"], ["agent.index='kd'", "grid, brute"]),
    "epsilon": (["policy.epsilon=1.5"], ["policy.epsilon=1.5", "[0, 1]"]),
    "eval noise": (["eval.noise=-0.1"], ["eval.noise=-0.1", "[0, 1]"]),
    "eval every": (["eval.every=0"], ["eval.every=0", ">= 1"]),
    "eval episodes": (["eval.episodes=0"], ["eval.episodes=0", ">= 1"]),
    "phase length": (["schedule.phase1_rounds=-1"], ["schedule.phase1_rounds=-1", ">= 0"]),
    "no rounds": (
        ["schedule.phase1_rounds=0", "schedule.phase2_rounds=0"],
        ["schedule.phase2_rounds=0", "at least one training round"],
    ),
    "env width": (["env.width=15"], ["env.width=15", "robot_radius"]),
    "env start": (["env.start_y=790"], ["env.start_y=790", "reward area"]),
    "env actions": (["env.n_actions=1"], ["env.n_actions=1", ">= 2"]),
    "env max steps": (["env.max_steps=0"], ["env.max_steps=0", ">= 1"]),
    "seed": (["seed=-1"], ["seed=-1", ">= 0"]),
    "sac on discrete actions": (["agent=sac"], ["env.actions='discrete'", "agent=sac needs"]),
    "dqn on continuous actions": (
        ["agent=dqn", "env.actions=continuous"],
        ["env.actions='continuous'", "agent=hedger or agent=sac"],
    ),
    "peer learning rate": (["agent=dqn", "agent.learning_rate=0"], ["agent.learning_rate=0"]),
    "unknown preset": (["+experiment=nope"], ["experiment='nope'", "report, smoke"]),
    "unknown launcher": (["hydra/launcher=nope"], ["hydra/launcher='nope'", "basic"]),
    "bad syntax": (["seed=[1"], ["seed=[1", "override syntax"]),
    "no equals sign": (["seed"], ["'seed'", "key=value"]),
    "~ not expanded": (["hydra.run.dir=~/x"], ["hydra.run.dir=~/x", "expand ~", "$HOME/"]),
    "preset given twice": (
        ["+experiment=smoke", "+experiment=report"],
        ["+experiment", "given 2 times (smoke, report)", "choose one"],
    ),
    "sweep value without -m": (["seed=0,1"], ["seed=0,1", "--multirun", "seed=[0,1]"]),
    "sweep with one bad value": (["-m", "seed=0,1,-1"], ["seed=-1", ">= 0"]),
    "sweep with one bad type": (["-m", "agent.alpha=0.1,abc"], ["agent.alpha='abc'", "number"]),
    "sweep with one unknown key": (["-m", "agent.foo=1,2"], ["agent.foo=1", "unknown key"]),
    "joblib sweep with one bad value": (
        ["-m", "hydra/launcher=joblib", "agent.alpha=0.5,2"],
        ["agent.alpha=2", "(0, 1]"],
    ),
    "+sweep with a bad value": (["+sweep", "eval.noise=2"], ["eval.noise=2", "[0, 1]"]),
}


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict:
    """Every case run once: (process, its directory)."""
    cases = {
        name: [*overrides, "+experiment=smoke" if "preset" not in name else "progress=false"]
        for name, (overrides, _) in CASES.items()
    }
    return train_refusals(tmp_path_factory.mktemp("cli_errors"), cases)


@pytest.mark.parametrize("name", list(CASES))
def test_config_mistake_is_one_line_and_exit_2(outcomes, name):
    proc, where = outcomes[name]
    assert_refused(proc, where, "corridor-rl: config error: ", CASES[name][1])
    # Stronger than required: Preflight refuses before Hydra creates any directory.
    assert not Path(where).exists(), sorted(Path(where).rglob("*"))


def test_usage_errors_exit_2():
    assert run_cli(check=False).returncode == 2
    proc = run_cli("trian", check=False)
    assert proc.returncode == 2 and "invalid choice: 'trian'" in proc.stderr
