"""The `corridor-rl` command: `train` (a Hydra app) and `plot`.

User mistakes end in one line on stderr and exit code 2, never a traceback; real bugs still show
theirs.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import re
import sys

USAGE = """usage: corridor-rl train [OVERRIDES ...]      run the experiment (--help: Hydra's help)
       corridor-rl train +sweep [OVERRIDES ...]    the 10-seed sweep, on every core
       corridor-rl plot DIR [--out OUT] [--format png|pdf|svg]
"""

USER_ERROR = 2


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, end="")
        return 0 if argv else USER_ERROR
    command, rest = argv[0], argv[1:]
    if command == "train":
        return train_command(rest)
    if command == "plot":
        from corridor_rl.plot_cli import plot_command

        return plot_command(rest)
    print(
        f"corridor-rl: unknown command {command!r}; use train or plot\n{USAGE}",
        end="",
        file=sys.stderr,
    )
    return USER_ERROR


def expand_sweep_shorthand(overrides: list[str]) -> list[str]:
    """`+sweep` alone means `+sweep=default`; a sweep runs on every core when joblib is there."""
    out = ["+sweep=default" if o == "+sweep" else o for o in overrides]
    sweeping = any(o.startswith("+sweep=") for o in out)
    chose_launcher = any(o.startswith(("hydra/launcher=", "+hydra/launcher=")) for o in out)
    if (
        sweeping
        and not chose_launcher
        and importlib.util.find_spec("hydra_plugins.hydra_joblib_launcher")
    ):
        out.append("hydra/launcher=joblib")
    return out


def train_command(overrides: list[str]) -> int:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from corridor_rl.checks import ConfigError
    from corridor_rl.train_app import RunDirError, hydra_main

    os.environ["HYDRA_FULL_ERROR"] = "1"  # let errors reach us, to be told in one line
    sys.argv = ["corridor-rl train", *expand_sweep_shorthand(overrides)]
    try:
        hydra_main()
    except ConfigError as ex:
        return fail(f"config error: {ex}")
    except RunDirError as ex:
        return fail(str(ex))
    except (HydraException, OmegaConfBaseException) as ex:
        return fail(f"config error: {describe_hydra_error(ex)}")
    return 0


def fail(message: str) -> int:
    print(f"corridor-rl: {message}", file=sys.stderr)
    return USER_ERROR


def describe_hydra_error(ex: BaseException) -> str:
    """One line from Hydra's and OmegaConf's multi-line messages, naming the key."""
    from hydra.errors import MissingConfigException
    from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

    cause = ex.__cause__ if isinstance(ex.__cause__, OmegaConfBaseException) else ex
    if isinstance(ex, MissingConfigException):
        first = str(ex).strip().splitlines()[0]
        options = re.findall(r"^\t(\S+)$", str(ex), flags=re.MULTILINE)
        found = re.search(r"Could not find '([^']+)'", first)
        what = found.group(1) if found else first
        allowed = f"; available: {', '.join(options)}" if options else ""
        return f"no config {what!r}{allowed}"
    if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
        msg = getattr(cause, "msg", str(cause)).strip().splitlines()[0]
        if isinstance(cause, ConfigKeyError):
            fields = _fields_of(getattr(cause, "object_type", None))
            allowed = f"; allowed keys: {', '.join(fields)}" if fields else ""
            return f"{cause.full_key}: unknown key{allowed}"
        return f"{cause.full_key}: {msg}"
    lines = [line.strip() for line in str(ex).strip().splitlines() if line.strip()]
    return " ".join(lines[:2]) if lines else type(ex).__name__


def _fields_of(object_type) -> list[str]:
    if object_type is not None and dataclasses.is_dataclass(object_type):
        return [f.name for f in dataclasses.fields(object_type)]
    return []


if __name__ == "__main__":
    sys.exit(main())
