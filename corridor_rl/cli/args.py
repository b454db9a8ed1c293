"""What every `corridor-rl` subcommand's argument parsing shares: a user's mistake ends in one
line on stderr and exit code 2, never argparse's usage block or a traceback; every --help shows
the defaults."""

from __future__ import annotations

import argparse
import sys

USER_ERROR = 2


class UsageError(Exception):
    pass


class HelpFormatter(argparse.HelpFormatter):
    """argparse's, with each option's default after its help (unless the help says it)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default is None
            or default is False
            or default == argparse.SUPPRESS
            or action.option_strings == []
            and action.nargs in ("*", argparse.REMAINDER)
        ):
            return text
        return f"{text} (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """argparse, but a mistake raises UsageError("LABEL: problem (see PROG --help)").
    `label` names the command in the message (default: the whole `prog`)."""

    def __init__(self, *args, label: str | None = None, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self.label = label or self.prog

    def error(self, message):  # one line, not argparse's usage block
        label = "" if self.label == "corridor-rl" else f"{self.label}: "
        raise UsageError(f"{label}{message} (see {self.prog} --help)")


class IntAtLeast(argparse.Action):
    """An integer option refused below `low` (`or_value`, e.g. -1 for every core, is allowed):
    the one line says `--fps=0: must be an integer >= 1`, as the config's refusals do."""

    def __init__(self, *args, low: int, or_value: int | None = None, **kwargs):
        super().__init__(*args, type=int, **kwargs)
        self.low, self.or_value = low, or_value

    def __call__(self, parser, namespace, value, option_string=None):
        if value < self.low and value != self.or_value:
            allowed = f"an integer >= {self.low}"
            if self.or_value is not None:
                allowed += f", or {self.or_value}"
            parser.error(f"{option_string or self.dest}={value}: must be {allowed}")
        setattr(namespace, self.dest, value)


def int_at_least(low: int, or_value: int | None = None) -> dict:
    """add_argument's keywords for an IntAtLeast option."""
    return {"action": IntAtLeast, "low": low, "or_value": or_value}


def parse(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace | int:
    """The parsed arguments, or the exit code to return at once (0 after --help, 2 after a
    mistake, whose one line is already on stderr)."""
    try:
        return parser.parse_args(argv)
    except UsageError as ex:
        return fail(str(ex))
    except SystemExit as ex:  # --help
        return int(ex.code or 0)


def fail(message: str) -> int:
    print(f"corridor-rl: {message}", file=sys.stderr)
    return USER_ERROR
