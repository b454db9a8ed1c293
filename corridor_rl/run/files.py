"""Every file a run leaves, written and read here: the CSVs (flushed row by row, so a killed run
keeps every complete row it made), summary.json (written last: its presence means the run
completed) and the agent's own file (`Agent.saved_as`)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from corridor_rl.common.checks import one_line
from corridor_rl.learn.registry import make_agent

SUMMARY = "summary.json"


def plain(value):
    """A value as the csv module should write it: numpy scalars as the Python int, float or
    bool they hold, so that a float is always written as its repr (`1.5`, never
    `np.float64(1.5)`), the same bytes on every machine."""
    if isinstance(value, np.generic):
        return value.item()
    return "None" if value is None else value  # as str() wrote it, not the csv module's ""


class CsvLog:
    """A CSV file with a header, written by the csv module (strings quoted where they must be;
    floats as repr, ints plain) and flushed after every row (or batch of rows)."""

    def __init__(self, path: Path, columns: tuple[str, ...]):
        self.path = Path(path)
        self.columns = columns
        self._file = open(self.path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer = csv.writer(self._file, lineterminator="\n")
        self._writer.writerow(columns)
        self._file.flush()

    def _row(self, row) -> list:
        row = [plain(v) for v in row]
        if len(row) != len(self.columns):
            raise ValueError(f"{self.path.name}: row {row!r} does not match {self.columns}")
        return row

    def write(self, row) -> None:
        self._writer.writerow(self._row(row))
        self._file.flush()

    def write_many(self, rows) -> None:
        """Rows in one write: a kill leaves all of them or none but a last partial line."""
        self._file.write(self._text([self._row(r) for r in rows]))
        self._file.flush()

    def _text(self, rows: list[list]) -> str:
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows(rows)
        return buffer.getvalue()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def complete_text(path: Path) -> str:
    """The file up to its last complete row. A run killed while writing (SIGKILL in the middle
    of a large write) can leave a partial last line; a reader should ignore it."""
    data = Path(path).read_bytes()
    return data[: data.rfind(b"\n") + 1].decode("utf-8")


class RunFileError(ValueError):
    """A file of a run that cannot be read back; the message names the problem."""


def read_summary(path: Path) -> dict:
    """summary.json as written by `write_summary`: RunFileError if unreadable or not an object."""
    try:
        summary = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as ex:
        raise RunFileError(f"unreadable ({one_line(ex)})") from None
    if not isinstance(summary, dict):
        raise RunFileError("not a JSON object")
    return summary


def write_summary(path: Path, summary: dict) -> None:
    """Written last and atomically: its presence means the run completed."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def save_agent(agent, run_dir: Path) -> None:
    """The agent's own file in the run directory, if it keeps one."""
    if agent.saved_as is not None:
        agent.save(Path(run_dir) / agent.saved_as)


def load_agent(run_dir: Path, cfg):
    """The run's agent rebuilt from its file (HEDGER: the training set and reward range)."""
    agent = make_agent(cfg.agent, cfg.env)
    with np.load(Path(run_dir) / agent.saved_as) as data:
        agent.restore(data)
    return agent
