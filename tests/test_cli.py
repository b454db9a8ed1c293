"""The command line as a user meets it: one parser (--version, --help with defaults, bad values
refused in one line), `python -m corridor_rl`, a cheap start-up, tab completion, output folders
that cannot be made refused before anything runs, and the run files' CSV writer."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import CLI, run_cli

import corridor_rl
from corridor_rl.cli.completion import complete_overrides
from corridor_rl.cli.parser import build_parser
from corridor_rl.run.files import CsvLog

MODULE = [sys.executable, "-m", "corridor_rl"]


def one_line_refusal(proc, *parts: str) -> None:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("corridor-rl: ") and "Traceback" not in proc.stderr
    for part in parts:
        assert part in lines[0], lines[0]


def test_python_m_and_version():
    proc = subprocess.run([*MODULE, "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"corridor-rl {corridor_rl.__version__}"
    proc = subprocess.run([*MODULE, "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    for command in ("train", "tune", "plot", "ladder", "drive", "demos", "animate", "completion"):
        assert command in proc.stdout


def test_train_version_is_corridor_rls():
    """`corridor-rl train --version` printed Hydra's version alone ("Hydra 1.3.8")."""
    proc = run_cli("train", "--version")
    assert proc.stdout.startswith(f"corridor-rl {corridor_rl.__version__} (Hydra 1.3.")


def test_every_help_shows_its_defaults():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    texts = {name: sub.format_help() for name, sub in commands.items()}
    assert "(default: 30)" in texts["ladder"] and "(default: -1)" in texts["ladder"]
    assert "(default: png)" in texts["plot"] and "(default: round)" in texts["plot"]
    assert "(default: 8)" in texts["drive"] and "(default: 15)" in texts["animate"]


@pytest.mark.parametrize(
    ("args", "parts"),
    [
        (["ladder", "x", "--fqi-seeds", "-1"], ["--fqi-seeds=-1", "must be an integer >= 0"]),
        (["ladder", "x", "--jobs", "0"], ["--jobs=0", "an integer >= 1, or -1"]),
        (["ladder", "x", "--episodes", "0"], ["--episodes=0", ">= 1"]),
        (["animate", "x", "--fps", "0"], ["--fps=0"]),
        (["plot", "x", "--x", "time"], ["invalid choice", "env_steps"]),
        (["nope"], ["invalid choice: 'nope'"]),
        (["tune"], ["tune=NAME", "available:"]),
        (["train", "--shell-completion", "install=bash"], ["corridor-rl completion bash"]),
    ],
)
def test_bad_values_are_refused_in_one_line(args, parts):
    one_line_refusal(run_cli(*args, check=False, timeout=120), *parts)


def test_no_command_is_a_mistake():
    proc = run_cli(check=False)
    assert proc.returncode == 2 and "COMMAND" in proc.stderr


def test_import_and_help_load_neither_numba_nor_gymnasium():
    code = (
        "import sys, corridor_rl, corridor_rl.cli.main as m;"
        "from corridor_rl.cli.train_help import train_help; train_help();"
        "m.build_parser() if hasattr(m, 'build_parser') else None;"
        "print(sorted(x for x in ('numba', 'gymnasium', 'hydra', 'pandas') if x in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "[]", proc.stderr


def test_the_env_is_registered_by_importing_it():
    code = (
        "import corridor_rl, gymnasium as gym; import corridor_rl.sim.env;"
        "print(type(gym.make('corridor_rl/Corridor-v0').unwrapped).__name__)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.stdout.strip() == "CorridorEnv", proc.stderr


def test_train_help_lists_the_groups_without_schemas():
    proc = run_cli("train", "--help", timeout=60)
    assert "agent=controller, dqn, [hedger], sac, tabular" in proc.stdout
    assert "+experiment=" in proc.stdout and "+sweep=" in proc.stdout
    assert "base_" not in proc.stdout


def test_ctrl_c_during_the_imports_is_one_line_and_130(monkeypatch, capsys):
    """Before a command takes SIGINT over (its imports: the first ~0.7 s of `train`), Ctrl-C
    printed a KeyboardInterrupt traceback of up to 58 lines."""
    from corridor_rl.cli import main as cli_main

    def importing(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_main, "dispatch", importing)
    assert cli_main.main(["train"]) == 130
    err = capsys.readouterr().err
    assert err == "corridor-rl: interrupted by SIGINT\n"


def test_completion_offers_groups_choices_and_keys():
    assert "agent=" in complete_overrides("ag")
    assert complete_overrides("agent=ta") == ["agent=tabular"]
    assert "+experiment=smoke" in complete_overrides("+experiment=sm")
    assert "agent.alpha=" in complete_overrides("agent.al")  # HEDGER's, the default agent
    parsed = type("Args", (), {"overrides": ["agent=dqn"], "command": "train"})()
    keys = complete_overrides("agent.", parsed_args=parsed)
    assert "agent.learning_rate=" in keys and "agent.bandwidth=" not in keys
    assert not any("base_" in k for k in complete_overrides(""))
    tune = type("Args", (), {"overrides": ["tune=smoke"], "command": "tune"})()
    assert complete_overrides("tune.tr", parsed_args=tune) == ["tune.trials="]
    assert "tune.submit.partition=" in complete_overrides("tune.sub", parsed_args=tune)
    assert not any(k.startswith("tune.") for k in complete_overrides("tu", parsed_args=parsed))


def test_the_completion_script_is_argcompletes():
    proc = run_cli("completion", "bash", timeout=60)
    assert "corridor-rl" in proc.stdout and "_python_argcomplete" in proc.stdout


@pytest.mark.parametrize(
    ("key", "extra"),
    [("hydra.run.dir", []), ("hydra.sweep.dir", ["-m", "seed=0,1"])],
)
def test_an_output_folder_that_cannot_be_made_is_refused_first(tmp_path, key, extra):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for folder in ("/proc/corridor_rl_test/x", str(blocker / "run")):
        proc = run_cli(
            "train", *extra, "+experiment=smoke", f"{key}={folder}", check=False, cwd=tmp_path
        )
        one_line_refusal(proc, f"{key}={folder}", f"choose another {key}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing else written


def test_csv_rows_are_the_reprs_of_their_values(tmp_path):
    path = tmp_path / "t.csv"
    with CsvLog(path, ("a", "b", "c", "d")) as log:
        log.write((1, 0.1, np.float64(1.5), np.int64(7)))
        log.write_many([(2, 1e-10, "x,y", True), (3, np.float32(0.25), 'say "hi"', None)])
    assert path.read_text() == (
        'a,b,c,d\n1,0.1,1.5,7\n2,1e-10,"x,y",True\n3,0.25,"say ""hi""",None\n'
    )


@pytest.mark.parametrize("command", [["train", "--help"], ["tune", "--help"], ["plot", "--help"]])
def test_a_reader_that_leaves_the_pipe_is_no_error(command):
    """`corridor-rl ... | head`, the reader gone before the first line: exit 0 and nothing on
    stderr, for Hydra's commands (train, tune) as for the others (demos show and plot on real
    output: their own tests)."""
    proc = subprocess.Popen(
        [*CLI, *command],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONHASHSEED": "0"},
    )  # fmt: skip
    proc.stdout.close()
    assert proc.wait(timeout=120) == 0
    assert proc.stderr.read() == b""


def test_a_sweep_whose_reader_left_the_pipe_finishes_quietly(tmp_path):
    """`corridor-rl train -m ... | head`: Hydra logs each job's launch to stdout, as the jobs do
    theirs. With the reader gone, the sweep still finishes every job and exits 0, and stderr
    holds no "--- Logging error ---" block per log line."""
    proc = subprocess.Popen(
        [*CLI, "train", "-m", "seed=0,1", "+experiment=smoke", f"hydra.sweep.dir={tmp_path}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONHASHSEED": "0"},
    )  # fmt: skip
    proc.stdout.close()
    assert proc.wait(timeout=300) == 0
    assert proc.stderr.read().decode() == ""
    assert all((tmp_path / job / "summary.json").is_file() for job in ("0", "1"))


def test_a_run_whose_reader_left_the_pipe_ends_quietly(tmp_path):
    """`corridor-rl train ... | true`: the closing line finds the reader gone. Hydra turned the
    BrokenPipeError into a UserWarning on stderr; now the run ends quietly, exit 0."""
    proc = subprocess.Popen(
        [*CLI, "train", "+experiment=smoke", "progress=true", f"hydra.run.dir={tmp_path}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONHASHSEED": "0"},
    )  # fmt: skip
    proc.stdout.close()
    assert proc.wait(timeout=300) == 0
    assert "Warning" not in proc.stderr.read().decode()
    assert (tmp_path / "summary.json").is_file()


@pytest.mark.parametrize(
    ("env", "max_steps", "optimum"), [("default", 40, 71), ("pillar", 300, None)]
)
def test_episodes_too_short_to_reach_the_goal_are_warned_of(tmp_path, env, max_steps, optimum):
    """env.max_steps below the optimum: every episode is cut off, steps to goal are capped below
    the optimum, and the run scored 0.56× it, as if better than optimal. It runs (short
    episodes serve quick checks) with one warning line."""
    proc = run_cli("train", "+experiment=smoke", f"env={env}", f"env.max_steps={max_steps}",
                   f"hydra.run.dir={tmp_path}")  # fmt: skip
    warning = (
        f"corridor-rl: warning: env.max_steps={max_steps} is below this corridor's optimum "
        f"({optimum} steps): no episode can reach the goal, and steps to goal are capped at "
        f"{max_steps}"
    )
    assert proc.stderr.strip().splitlines() == ([warning] if optimum else [])


def test_hydra_flags_after_the_overrides_are_taken_as_before_them(tmp_path):
    """Hydra's parser takes the overrides as one run of arguments: a flag after one was refused
    with argparse's 9-line usage. The flags go first, with their values, each in its order."""
    from corridor_rl.cli.main import flags_first

    assert flags_first(["+experiment=smoke", "-m", "seed=0,1"]) == [
        "-m", "+experiment=smoke", "seed=0,1"
    ]  # fmt: skip
    assert flags_first(["a=1", "--cfg", "job", "-p", "env", "b=2", "--info", "c=3"]) == [
        "--cfg", "job", "-p", "env", "--info", "a=1", "b=2", "c=3"
    ]  # fmt: skip
    assert flags_first(["a=1", "--info", "defaults", "--cfg=hydra"]) == [
        "--info", "defaults", "--cfg=hydra", "a=1"
    ]  # fmt: skip
    run_cli("train", "+experiment=smoke", "-m", "seed=0,1", f"hydra.sweep.dir={tmp_path}")
    assert all((tmp_path / job / "summary.json").is_file() for job in ("0", "1"))
