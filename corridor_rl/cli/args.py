"""What every `corridor-rl` subcommand's argument parsing shares: a user's mistake ends in one
line on stderr and exit code 2, never argparse's usage block or a traceback."""

from __future__ import annotations

import argparse
import sys

USER_ERROR = 2


class UsageError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    """argparse, but a mistake raises UsageError("LABEL: problem (see PROG --help)").
    `label` names the command in the message (default: the whole `prog`)."""

    def __init__(self, *args, label: str | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.label = label or self.prog

    def error(self, message):  # one line, not argparse's usage block
        raise UsageError(f"{self.label}: {message} (see {self.prog} --help)")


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
