"""Writing results so that a killed run keeps every complete row it made."""

from __future__ import annotations

from pathlib import Path


def format_value(value) -> str:
    """The same bytes for the same value on every machine: repr for floats, plain ints."""
    if isinstance(value, float):
        return repr(value)
    return str(value)


class CsvLog:
    """A CSV file with a header, flushed after every row (or batch of rows)."""

    def __init__(self, path: Path, columns: tuple[str, ...]):
        self.path = Path(path)
        self.columns = columns
        self._file = open(self.path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        self._file.write(",".join(columns) + "\n")
        self._file.flush()

    def _line(self, row) -> str:
        if len(row) != len(self.columns):
            raise ValueError(f"{self.path.name}: row {row!r} does not match {self.columns}")
        return ",".join(format_value(v) for v in row) + "\n"

    def write(self, row) -> None:
        self._file.write(self._line(row))
        self._file.flush()

    def write_many(self, rows) -> None:
        """Rows in one write: a kill leaves all of them or none but a last partial line."""
        self._file.write("".join(self._line(r) for r in rows))
        self._file.flush()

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
