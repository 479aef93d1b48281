"""The conserved-quantities log ``conserved.csv``: one row per logged step, flushed to disk at once.

Columns are fixed when the log is created (by default :data:`DEFAULT_COLUMNS`: time, step, particle
number, mass, momentum, angular momentum and the energies; components a run does not have, e.g. pz in
2D, are 0). Rows are appended with ``flush`` + ``fsync``, so after a crash the file holds every row
written before it, plus at most one partial last line, which readers skip. On restart from a checkpoint
at time t the rows logged after t are dropped with :meth:`ConservedLog.truncate_after`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from taisph.errors import RunDirError
from taisph.io.atomic import atomic_write_text

DEFAULT_COLUMNS: list[str] = [
    "time", "step", "n", "mass", "px", "py", "pz", "Lx", "Ly", "Lz",
    "e_kin", "e_int", "e_grav", "e_total",
]
#: columns written and read as integers
INT_COLUMNS = frozenset({"step", "n"})


def _format(column: str, value: float) -> str:
    if column in INT_COLUMNS:
        return str(int(value))
    return repr(float(value))  # shortest string that reads back to the same double


def _parse_lines(path: Path) -> tuple[list[str], list[str]]:
    """(header columns, well-formed data lines). A malformed line (partial write, or bytes that are not
    UTF-8: a damaged disk block) is skipped."""
    try:
        text = path.read_bytes().decode("utf-8", errors="replace")   # U+FFFD fails the float check below
    except FileNotFoundError as exc:
        raise RunDirError(f"conserved-quantities log {path} does not exist") from exc
    lines = text.split("\n")
    complete = lines[:-1]  # the piece after the last newline is empty, or an interrupted row
    if not complete:
        raise RunDirError(f"conserved-quantities log {path} has no header line")
    header = complete[0].strip().split(",")
    good = []
    for line in complete[1:]:
        fields = line.strip().split(",")
        if len(fields) != len(header):
            continue
        try:
            [float(v) for v in fields]
        except ValueError:
            continue
        good.append(line.strip())
    return header, good


class ConservedLog:
    """Append-only CSV log of global conserved quantities.

    ``resume=False`` starts a new file (an existing one is replaced); ``resume=True`` keeps an existing
    file with the same columns (call :meth:`truncate_after` with the checkpoint time next) or starts one.
    """

    def __init__(self, path: Path | str, columns: Sequence[str] = DEFAULT_COLUMNS, resume: bool = False):
        self.path = Path(path)
        self.columns = list(columns)
        if "time" not in self.columns:
            raise ValueError("a conserved-quantities log needs a 'time' column")
        if len(set(self.columns)) != len(self.columns) or any("," in c for c in self.columns):
            raise ValueError(f"column names must be unique and contain no comma: {self.columns}")
        if resume and self.path.exists():
            header, rows = _parse_lines(self.path)
            if header != self.columns:
                raise RunDirError(
                    f"conserved-quantities log {self.path} has columns {header}, expected {self.columns}"
                )
            self._rewrite(rows)  # drops a partial last line so appends start on a fresh line
        else:
            self._rewrite([])

    def _rewrite(self, rows: list[str]) -> None:
        atomic_write_text(self.path, "\n".join([",".join(self.columns), *rows]) + "\n")

    def append(self, row: Mapping[str, float]) -> None:
        """Append one row; missing columns are written as 0, unknown keys are an error."""
        unknown = set(row) - set(self.columns)
        if unknown:
            raise ValueError(f"conserved-quantities log {self.path}: unknown columns {sorted(unknown)}")
        line = ",".join(_format(c, row.get(c, 0.0)) for c in self.columns) + "\n"
        try:
            with open(self.path, "a", encoding="utf-8") as fh:
                fh.write(line)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:   # a full disk may leave part of the row: a reader skips it (_parse_lines)
            if exc.filename is None and exc.errno is not None:
                raise OSError(exc.errno, exc.strerror, str(self.path)) from exc
            raise

    def truncate_after(self, time: float) -> None:
        """Drop every row with ``time`` greater than the given time (rows at exactly that time stay)."""
        header, rows = _parse_lines(self.path)
        i_time = header.index("time")
        self._rewrite([r for r in rows if float(r.split(",")[i_time]) <= time])

    @staticmethod
    def read(path: Path | str) -> dict[str, np.ndarray]:
        """Columns of a log as arrays (``step`` and ``n`` as int64, the rest float64)."""
        path = Path(path)
        header, rows = _parse_lines(path)
        table = [r.split(",") for r in rows]
        out: dict[str, np.ndarray] = {}
        for j, name in enumerate(header):
            values = [fields[j] for fields in table]
            if name in INT_COLUMNS:
                out[name] = np.array([int(float(v)) for v in values], dtype=np.int64)
            else:
                out[name] = np.array([float(v) for v in values], dtype=np.float64)
        return out
