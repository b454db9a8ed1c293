"""The `corridor-rl` command: `train` (a Hydra app), `tune`, `plot`, `drive`, `demos`, `animate`.

User mistakes end in one line on stderr and exit code 2, never a traceback; real bugs still show
theirs.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import sys
import traceback

USAGE = """usage: corridor-rl train [OVERRIDES ...]      run the experiment (--help: Hydra's help)
       corridor-rl train +sweep [OVERRIDES ...]    the 10-seed sweep, on every core
       corridor-rl tune tune=NAME [tune.KEY=VALUE ...] [OVERRIDES ...]   a search with Optuna
       corridor-rl plot DIR [--out OUT] [--format png|pdf|svg]
       corridor-rl drive --out demos/NAME.npz      drive the robot yourself, with the keyboard
       corridor-rl demos record --teacher scripted|supplied --episodes N --out FILE
       corridor-rl demos show FILE
       corridor-rl animate RUN_DIR_OR_DEMO_FILE [--round R] [--episode E] [--out FILE.gif]
       corridor-rl ladder DIR [--episodes N] [--fqi-seeds N]  where the steps are lost
"""

USER_ERROR = 2
JOB_FAILED = 1  # a job of a sweep ended without its result


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, end="")
        return 0 if argv else USER_ERROR
    command, rest = argv[0], argv[1:]
    if command == "train":
        return train_command(rest)
    if command == "tune":
        from corridor_rl.cli.tune import tune_command

        return tune_command(rest)
    if command == "plot":
        from corridor_rl.cli.plot import plot_command

        return plot_command(rest)
    if command == "drive":
        from corridor_rl.cli.drive import drive_command

        return drive_command(rest)
    if command == "demos":
        from corridor_rl.cli.demos import demos_command

        return demos_command(rest)
    if command == "ladder":
        from corridor_rl.cli.ladder import ladder_command

        return ladder_command(rest)
    if command == "animate":
        from corridor_rl.cli.animate import animate_command

        return animate_command(rest)
    print(
        f"corridor-rl: unknown command {command!r}; use train, tune, plot, drive, demos, "
        f"animate or ladder\n{USAGE}",
        end="",
        file=sys.stderr,
    )
    return USER_ERROR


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
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from corridor_rl.common.checks import ConfigError, config_error_from
    from corridor_rl.run import app as train_app
    from corridor_rl.run.app import Refusal, RunDirError, hydra_main
    from corridor_rl.run.job_failure import failed_job

    overrides = expand_sweep_shorthand(overrides)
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
    return 0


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
