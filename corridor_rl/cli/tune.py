"""`corridor-rl tune tune=NAME [tune.KEY=VALUE ...] [KEY=VALUE ...]`: a hyperparameter search
with Optuna (corridor_rl/run/tune/), declared in conf/tune/NAME.yaml.

`tune=NAME` and `tune.KEY=VALUE` set the search; every other KEY=VALUE is an override of the
experiment being tuned, as `corridor-rl train` takes it (`env=pillar`, `agent.alpha=0.5`). A
mistake ends in one line on stderr and exit code 2, before anything is written.
"""

from __future__ import annotations

import shlex
import signal
import sys

from corridor_rl.cli.args import fail

USAGE = """usage: corridor-rl tune tune=NAME [tune.KEY=VALUE ...] [KEY=VALUE ...]

  NAME             a search of conf/tune/ (default, continuous, obstacles, ...)
  tune.trials=N    the study's total trials (rerun the same command to finish an interrupted one)
  tune.stages=[4,10,20]  seeds after each stage; tune.first_seed=0
  tune.storage=URL_OR_FILE  an SQLAlchemy URL, or a journal file (default: OUT/study.db)
  tune.study_name=NAME  tune.out=DIR  tune.jobs=N (0: every core)  tune.timeout_s=S
  tune.sampler=tpe|random|cmaes  tune.pruner=successive_halving|hyperband|none
  tune.progress=false
  tune.submit.jobs=N    run the workers as N cluster jobs (submitit): tune.submit.partition=P
                   tune.submit.cpus_per_task=C tune.submit.timeout_min=M tune.submit.cluster=local
  KEY=VALUE        the experiment being tuned, as for `corridor-rl train`
"""


def split_overrides(argv: list[str]) -> tuple[str | None, list[str], list[str]]:
    """(NAME, the search's overrides, the experiment's)."""
    name, search, experiment = None, [], []
    for arg in argv:
        key = arg.lstrip("+").partition("=")[0]
        if key == "tune":
            name = arg.partition("=")[2]
        elif key.startswith("tune."):
            search.append(arg)
        else:
            experiment.append(arg)
    return name, search, experiment


def tune_command(argv: list[str]) -> int:
    if argv and argv[0] in ("-h", "--help"):
        print(USAGE, end="")
        return 0
    name, search_overrides, experiment_overrides = split_overrides(argv)
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from corridor_rl.common.checks import ConfigError, config_error_from
    from corridor_rl.common.conf_dir import group_options
    from corridor_rl.common.signals import EXIT_CODES
    from corridor_rl.run import app
    from corridor_rl.run.tune.config import compose_search
    from corridor_rl.run.tune.study import SubmittedJobFailed

    available = group_options(app.find_conf_dir())["tune"]
    if not name:
        return fail(
            f"config error: tune: choose a search, tune=NAME; available: {', '.join(available)}"
        )
    previous = signal.signal(signal.SIGTERM, app.raise_interrupted)
    search = None
    try:
        search = compose_search(name, search_overrides, experiment_overrides, app.find_conf_dir())
        from corridor_rl.run.tune.study import run_search

        command = "corridor-rl tune " + " ".join(shlex.quote(a) for a in argv)
        result = run_search(search, command)
    except ConfigError as ex:
        return fail(f"config error: {ex}")
    except SubmittedJobFailed as ex:
        fail(f"{ex}; rerun the same command to finish the study")
        return 1
    except (HydraException, OmegaConfBaseException) as ex:
        return fail(f"config error: {config_error_from(ex, argv)}")
    except BaseException as ex:
        signame = app.interruption(ex)
        if signame is None:
            raise
        if search is None:  # still composing: no study, no file yet
            fail(f"interrupted by {signame} before the search started; nothing was written")
        else:
            fail(
                f"interrupted by {signame}; the study keeps every finished trial and queues the "
                "running ones again: rerun the same command to finish it"
            )
        return EXIT_CODES.get(signame, 130)
    finally:
        signal.signal(signal.SIGTERM, previous)
    report(search, result)
    return 0 if result["best"] is not None else 1


def report(search, result: dict) -> None:
    c = result["counts"]
    print(
        f"study '{search.study_name}' ({search.storage}): {c['COMPLETE']} complete, "
        f"{c['PRUNED']} pruned ({c['timed_out']} by the time limit), {c['FAIL']} requeued "
        f"after an interruption; this command ran {result['ran']} trials in "
        f"{result['wall_s']:.0f} s"
    )
    best = result["best"]
    if best is None:
        print("no trial has completed yet: no best.yaml", file=sys.stderr)
    else:
        params = {k: search.space[k].shown(v) for k, v in best.params.items()}
        print(f"best: trial {best.number}, score {best.value:.4f}, {params}")
    for why in result["skipped"]:
        print(f"corridor-rl: warning: plot skipped, {why}", file=sys.stderr)
    print(f"wrote {', '.join(str(p) for p in result['written'])}")
