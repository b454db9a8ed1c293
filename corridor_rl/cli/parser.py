"""The one argument parser of `corridor-rl`: a subparser per command, built without importing
anything heavy, so that `--help`, a mistake and tab completion answer at once.

`train` and `tune` take Hydra overrides (KEY=VALUE, +GROUP=NAME, -m, --cfg job, ...), which go
to Hydra as they are; their subparsers exist for help and completion. The other commands are
parsed here, each value checked (exit 2 and one line on a bad one).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from corridor_rl import __version__
from corridor_rl.cli.args import Parser, int_at_least

PASSTHROUGH = ("train", "tune")  # their arguments are Hydra's
FORMATS = ("png", "pdf", "svg")
X_AXES = ("round", "env_steps")  # Figure 4's x-axis: evaluation round or environment steps
CONTROLLERS = ("scripted", "supplied")
SHELLS = ("bash", "zsh", "fish", "tcsh")

# The module and function that run each command, imported only when it runs.
RUNNERS = {
    "plot": "corridor_rl.cli.plot:run",
    "ladder": "corridor_rl.cli.ladder:run",
    "drive": "corridor_rl.cli.drive:run",
    "demos": "corridor_rl.cli.demos:run",
    "animate": "corridor_rl.cli.animate:run",
    "completion": "corridor_rl.cli.completion:run",
}


def overrides_completer(**kwargs):
    from corridor_rl.cli.completion import complete_overrides

    return complete_overrides(**kwargs)


def build_parser() -> Parser:
    parser = Parser(
        prog="corridor-rl",
        description="HEDGER Q-learning with safe value-function approximation on a simulated "
        "corridor robot: train, tune, plot and inspect runs.",
        epilog="corridor-rl COMMAND --help tells more; docs: README.md, docs/*.md",
    )
    parser.add_argument("--version", action="version", version=f"corridor-rl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    add_train(sub)
    add_tune(sub)
    add_plot(sub)
    add_ladder(sub)
    add_drive(sub)
    add_demos(sub)
    add_animate(sub)
    add_completion(sub)
    return parser


def command_parser(name: str) -> Parser:
    """The subparser of one command (`corridor-rl NAME`)."""
    return build_parser()._subparsers._group_actions[0].choices[name]


def add_train(sub) -> None:
    p = sub.add_parser(
        "train",
        help="run the experiment (a Hydra app; +sweep: the 10-seed sweep, on every core)",
        add_help=False,  # `train --help` is answered by cli/train_help.py, without Hydra
    )
    arg = p.add_argument(
        "overrides", nargs=argparse.REMAINDER, metavar="OVERRIDES", help="Hydra overrides"
    )
    arg.completer = overrides_completer


def add_tune(sub) -> None:
    p = sub.add_parser(
        "tune", help="a hyperparameter search with Optuna (tune=NAME)", add_help=False
    )
    arg = p.add_argument(
        "overrides",
        nargs=argparse.REMAINDER,
        metavar="tune=NAME [tune.KEY=VALUE ...] [OVERRIDES ...]",
        help="the search and the experiment's Hydra overrides",
    )
    arg.completer = overrides_completer


def add_plot(sub) -> None:
    p = sub.add_parser(
        "plot",
        label="plot",
        help="Figure 4, Figure 5, the Q-value map and summary.csv of finished runs",
        description="Plot every completed run (a directory with summary.json) under DIR: runs "
        "whose configs differ only in seed are one group; a folder of several sweeps gets a "
        "set of figures per sweep.",
    )
    p.add_argument("dir", metavar="DIR", type=Path, help="a run, a sweep, or outputs/")
    p.add_argument(
        "--out", type=Path, default=None, help="where the figures go (default: DIR/plots)"
    )
    p.add_argument("--format", choices=FORMATS, default="png", help="figure format")
    p.add_argument(
        "--x",
        choices=X_AXES,
        default="round",
        help="Figure 4's x-axis: evaluation round, or environment steps of training before it",
    )


def add_ladder(sub) -> None:
    p = sub.add_parser(
        "ladder",
        label="ladder",
        help="where the steps are lost: the value ladder of HEDGER runs",
        description="Where the steps are lost: Rungs 0-3 of every completed HEDGER run under "
        "DIR (every kind that has one, with or without obstacles), evaluated as the learner.",
    )
    p.add_argument("dir", metavar="DIR", type=Path, help="a run, a sweep, or outputs/")
    p.add_argument("--episodes", **int_at_least(1), default=30, help="evaluation episodes per rung")
    p.add_argument(
        "--fqi-seeds",
        **int_at_least(0),
        default=None,
        metavar="N",
        help="Rung 2 (fitted Q or V iteration, the slow rung) on the N lowest seeds of each group "
        "only (default: every seed; 0: none)",
    )
    p.add_argument("--fresh", action="store_true", help="remake every run's ladder.csv")
    p.add_argument(
        "--jobs",
        **int_at_least(1, or_value=-1),
        default=-1,
        help="parallel runs (joblib; -1: every core)",
    )


def add_drive(sub) -> None:
    p = sub.add_parser(
        "drive",
        label="drive",
        help="drive the robot yourself, with the keyboard (needs corridor-rl[drive])",
        description="Drive the robot down the corridor with the keyboard; every finished run "
        "is written to --out (left/right arrows or a/d: turn 30 degrees, with shift 60; up, w "
        "or no key: straight; Enter or space: end the run; Esc, q or closing the window: quit). "
        "Needs pygame: pip install 'corridor-rl[drive]'.",
    )
    p.add_argument("--out", type=Path, required=True, help="the file to write, e.g. demos/me.npz")
    p.add_argument("--fps", **int_at_least(1), default=8, help="steps a second")
    p.add_argument("--zoom", type=float, default=1.0, help="window scale")
    p.add_argument(
        "--seed", **int_at_least(0), default=None, help="start headings (default: random)"
    )
    p.add_argument("--wait", action="store_true", help="step only while a key is held")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.add_argument("env", nargs="*", metavar="env.KEY=VALUE", help="corridor settings")


def add_demos(sub) -> None:
    p = sub.add_parser(
        "demos",
        label="demos",
        help="demonstration files from a controller (record), and what is in one (show)",
        description="Demonstration files from a controller, and what is in one.",
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION", parser_class=Parser)
    rec = actions.add_parser("record", label="demos record", help="demonstrations by a controller")
    rec.add_argument(
        "--teacher", choices=CONTROLLERS, required=True, help="the controller that drives"
    )
    rec.add_argument(
        "--episodes", **int_at_least(1), required=True, help="how many runs down the corridor"
    )
    rec.add_argument("--out", type=Path, required=True, help="the file to write (.npz)")
    rec.add_argument(
        "--noise",
        type=float,
        default=0.0,
        help="probability of a uniformly random action at each step",
    )
    rec.add_argument("--seed", **int_at_least(0), default=0, help="start headings and noise")
    rec.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    rec.add_argument("env", nargs="*", metavar="env.KEY=VALUE", help="corridor settings")
    show = actions.add_parser(
        "show", label="demos show", help="the episodes of a demonstration file"
    )
    show.add_argument("file", type=Path, metavar="FILE")


def add_animate(sub) -> None:
    p = sub.add_parser(
        "animate",
        label="animate",
        help="a GIF or MP4 of an evaluation episode or a demonstration",
        description="Animate an evaluation episode of a run (from its paths.csv) or an episode "
        "of a demonstration file, one frame per pose.",
    )
    p.add_argument("source", type=Path, metavar="RUN_DIR_OR_DEMO_FILE")
    p.add_argument(
        "--round", **int_at_least(0), default=None, help="evaluation round (default: the last)"
    )
    p.add_argument("--episode", **int_at_least(0), default=None, help="episode (default: 0)")
    p.add_argument(
        "--out", type=Path, default=None, help="FILE.gif or FILE.mp4 (default: beside the source)"
    )
    p.add_argument("--fps", **int_at_least(1), default=15, help="frames a second")
    p.add_argument(
        "--dpi", **int_at_least(40), default=100, help="pixels per inch: 100 is 290 × 640 pixels"
    )
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")


def add_completion(sub) -> None:
    p = sub.add_parser(
        "completion",
        label="completion",
        help="the shell's tab-completion script for corridor-rl",
        description="Print the tab-completion script of corridor-rl for SHELL (every command, "
        "Hydra's overrides of train and tune included). Install it for bash with: "
        "corridor-rl completion bash >> ~/.bashrc (then open a new shell).",
    )
    p.add_argument("shell", choices=SHELLS, nargs="?", default="bash", help="the shell")
