"""The `corridor-rl` command: `train` (a Hydra app), `tune`, `plot`, `ladder`, `drive`, `demos`,
`animate`, `completion`; the parser is cli/parser.py.

User mistakes end in one line on stderr and exit code 2, never a traceback; real bugs still show
theirs.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import signal
import sys
import traceback

USER_ERROR = 2
JOB_FAILED = 1  # a job of a sweep ended without its result


def main(argv: list[str] | None = None) -> int:
    """The command's exit code. A reader that leaves the pipe (`corridor-rl tune ... | head`)
    is its choice, not the command's error: the command ends quietly, with its own code if it
    had one, else 0."""
    code = 0
    try:
        code = dispatch(argv)
        sys.stdout.flush()  # here, not at exit: a reader gone is seen below
        return code
    except BrokenPipeError:
        if not silenced_if_reader_left():  # then also the exit's flush goes to /dev/null
            raise
        return code
    except KeyboardInterrupt:  # Ctrl-C outside a command's own handling (its imports, mostly)
        print("corridor-rl: interrupted by SIGINT", file=sys.stderr)
        return 130


def dispatch(argv: list[str] | None) -> int:
    from corridor_rl.cli.args import parse
    from corridor_rl.cli.parser import PASSTHROUGH, RUNNERS, build_parser

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if "_ARGCOMPLETE" in os.environ:  # the shell asks for completions (argcomplete's protocol)
        from corridor_rl.cli.completion import autocomplete

        autocomplete(parser)
    if not argv:
        parser.print_help(sys.stderr)
        return USER_ERROR
    if argv[0] in PASSTHROUGH:  # Hydra's overrides, as they are
        command, rest = argv[0], argv[1:]
        if command == "train":
            return train_command(rest)
        from corridor_rl.cli.tune import tune_command

        return tune_command(rest)
    args = parse(parser, argv)
    if isinstance(args, int):
        return args
    return run_command(args, RUNNERS[args.command])


# What an interrupted command leaves, for the one line it ends with (ladder says it itself,
# after stopping its workers).
AFTER_INTERRUPTION = {
    "plot": "figures already written in --out are complete",
    "drive": "each run was written to --out as it finished; the unfinished one is dropped",
    "demos": "nothing written",
    "animate": "nothing written; --out is as it was",
}


def run_command(args, runner_path: str) -> int:
    """The subcommand's runner, imported and run; Ctrl-C or SIGTERM, from the import on, ends
    it in one line with the shell's code (130, 143), as `train` ends."""
    from corridor_rl.common.signals import EXIT_CODES, interruption, sigterm_raises

    module, _, function = runner_path.partition(":")
    try:
        with sigterm_raises():
            try:
                runner = getattr(importlib.import_module(module), function)
            except ImportError as ex:  # an extra not installed (pygame for drive): say which
                if "pip install" not in str(ex):
                    raise
                return fail(f"{args.command}: {ex}")
            return runner(args)
    except BaseException as ex:
        name = interruption(ex)
        if name is None:
            raise
        kept = AFTER_INTERRUPTION.get(args.command)
        fail(f"{args.command}: interrupted by {name}" + (f"; {kept}" if kept else ""))
        return EXIT_CODES[name]


# Hydra's flags that take a value (`--cfg job`); `--info` takes one of its topics, or none.
VALUE_FLAGS = ("--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name",
               "-cn", "--config-dir", "-cd", "--experimental-rerun")  # fmt: skip
INFO_FLAGS, INFO_TOPICS = ("--info", "-i"), ("all", "config", "defaults", "defaults-tree",
                                             "plugins", "searchpath")  # fmt: skip


def flags_first(args: list[str]) -> list[str]:
    """Hydra's flags (with their values) before its overrides, each kept in its order: Hydra's
    parser takes the overrides as one run of arguments, so a flag after one
    (`train +experiment=smoke -m seed=0,1`) was refused with argparse's usage. An override never
    starts with "-"."""
    flags, overrides, rest = [], [], list(args)
    while rest:
        arg = rest.pop(0)
        if not arg.startswith("-"):
            overrides.append(arg)
            continue
        flags.append(arg)
        takes_value = (
            "=" not in arg
            and rest
            and (arg in VALUE_FLAGS or (arg in INFO_FLAGS and rest[0] in INFO_TOPICS))
        )
        if takes_value:
            flags.append(rest.pop(0))
    return flags + overrides


def expand_sweep_shorthand(overrides: list[str]) -> list[str]:
    """`+sweep` alone means `+sweep=default`; a sweep runs on every core when joblib is there."""
    out = ["+sweep=default" if o == "+sweep" else o for o in overrides]
    sweeps = [i for i, o in enumerate(out) if o.startswith("+sweep=")]
    chose_launcher = any(o.startswith(("hydra/launcher=", "+hydra/launcher=")) for o in out)
    if (
        sweeps
        and not chose_launcher
        and importlib.util.find_spec("hydra_plugins.hydra_joblib_launcher")
    ):
        # Right after the preset, so that no flag before it (--info, --cfg) takes it as its value.
        out.insert(sweeps[0] + 1, "hydra/launcher=joblib")
    return out


def train_command(overrides: list[str]) -> int:
    from corridor_rl.cli.train_help import refuse_hydra_completion, train_help, wants_help

    if wants_help(overrides):
        print(train_help(), end="")
        return 0
    if "--version" in overrides:  # corridor-rl's, not Hydra's (Hydra's own: train --info)
        from importlib.metadata import version

        from corridor_rl import __version__

        print(f"corridor-rl {__version__} (Hydra {version('hydra-core')})")
        return 0
    refused = refuse_hydra_completion(overrides)
    if refused:
        return fail(refused)
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from corridor_rl.common.checks import ConfigError, config_error_from
    from corridor_rl.common.processes import release_folders
    from corridor_rl.run import app as train_app
    from corridor_rl.run.app import Refusal, RunDirError, hydra_main
    from corridor_rl.run.job_failure import failed_job

    overrides = expand_sweep_shorthand(flags_first(overrides))
    os.environ["HYDRA_FULL_ERROR"] = "1"  # let errors reach us, to be told in one line
    sys.argv = ["corridor-rl train", *overrides]
    # A sweep's parent process, too, ends cleanly on SIGTERM (a single run's task has its own).
    previous = signal.signal(signal.SIGTERM, train_app.raise_interrupted)
    try:
        try:
            hydra_main()
        except Refusal as refusal:  # Preflight's, before Hydra wrote anything
            raise refusal.error from None
        except Exception as ex:  # a job of a cluster sweep: name it and its log
            failed = failed_job(ex)
            if failed is None:
                raise
            print(f"corridor-rl: {failed.report()}", file=sys.stderr)
            return USER_ERROR if failed.config_error else JOB_FAILED
    except ConfigError as ex:
        return fail(f"config error: {ex}")
    except RunDirError as ex:
        return fail(str(ex))
    except (HydraException, OmegaConfBaseException) as ex:
        return fail(f"config error: {config_error_from(ex, overrides)}")
    except SystemExit:
        raise  # a job's own end: an interrupted run has said where its results are
    except BaseException as ex:
        name = train_app.interruption(ex)
        if name is not None:
            return interrupted(name, train_app.output_location)
        if isinstance(ex, Exception) and raised_by_hydra_composition(ex):
            return fail(f"config error: {config_error_from(ex, overrides)}")
        raise  # a bug: show its traceback
    finally:
        signal.signal(signal.SIGTERM, previous)
        release_folders()  # the run's or sweep's folder, however it ended (run/app.claim)
    return 0


def stdout_reader_left() -> bool:
    """Whether stdout is a pipe whose reader has closed it (`corridor-rl demos show F | head`):
    then a BrokenPipeError is the reader's choice, not an error of the command's."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poll.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll here, or stdout is no file
        return False


def silenced_if_reader_left() -> bool:
    """Where stdout's reader has left, point stdout at /dev/null, so that the rest of what the
    command writes there goes nowhere quietly, as the reader chose; whether it had left."""
    if not stdout_reader_left():
        return False
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return True


class ConsoleHandler(logging.StreamHandler):
    """Hydra's console handler (conf/config.yaml's hydra.hydra_logging and hydra.job_logging),
    quiet once stdout's reader has left: `corridor-rl train +sweep | head` then finishes its
    sweep, its later log lines going to /dev/null instead of each printing a "--- Logging
    error ---" traceback on stderr. Any other failure to write is reported as logging does."""

    def handleError(self, record) -> None:
        if sys.exc_info()[0] is BrokenPipeError and silenced_if_reader_left():
            return
        super().handleError(record)


def interrupted(name: str, where) -> int:
    from corridor_rl.run.app import EXIT_CODES

    if where is None:
        fail(f"interrupted by {name} before the run started; nothing was written")
    else:
        fail(
            f"interrupted by {name}; partial results in {where} (runs without summary.json "
            "are incomplete; rerun with resume=true to finish a sweep)"
        )
    return EXIT_CODES.get(name, 130)


def fail(message: str) -> int:
    print(f"corridor-rl: {message}", file=sys.stderr)
    return USER_ERROR


def raised_by_hydra_composition(ex: BaseException) -> bool:
    """Hydra raises plain ValueErrors for some bad overrides (`eval=3`): an error raised inside
    Hydra or OmegaConf, before any task ran, is the user's, not a bug."""
    frames = list(traceback.walk_tb(ex.__traceback__))
    if not frames or any(f.f_code.co_name == "train" for f, _ in frames):
        return False
    innermost = frames[-1][0].f_code.co_filename.replace(os.sep, "/")
    return "/hydra/" in innermost or "/omegaconf/" in innermost


if __name__ == "__main__":
    sys.exit(main())
