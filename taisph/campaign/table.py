"""The outcome table of a campaign: one row per point, as CSV and as HDF5 (h5py).

Columns: every varied key (as given, e.g. ``impact.speed``), then :data:`taisph.campaign.sweep.OUTCOME_COLUMNS`:
``point`` (run directory under ``points/``), ``status`` (done / failed), ``error`` (the failed point's one-line
error), ``Q`` (J/kg, ½ m_p v² / M_t), ``largest_mass_fraction`` and ``second_mass_fraction`` (of the target's
mass), ``largest_speed`` and ``second_speed`` (m/s, in the target's initial rest frame),
``damaged_mass_fraction`` (D = 1), ``n_fragments``, ``n_resolved``, ``energy_error`` (relative, as
``taisph run`` reports it), ``wall_s`` (s, the task), ``sph_wall_s`` (s, the integration of the call that
finished the run), ``n_particles`` (all), ``target_particles``, ``t_end``, ``steps``, ``state`` (ran / resumed /
reused).  The HDF5 file holds one dataset per column (numbers as float64, text as UTF-8 strings) and the
varied keys in the attribute ``varied``.  (Parquet is not written: pyarrow is not a dependency.)
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import h5py
import numpy as np

from taisph.io import hdf5
from taisph.io.atomic import atomic_write_text

TEXT_COLUMNS = {"point", "status", "error", "state"}


def columns(rows: list[dict], varied: list[str], outcome_columns: tuple[str, ...]) -> list[str]:
    return list(varied) + [c for c in outcome_columns if c not in varied]


def _is_number(text) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True


def write_table(out: str | Path, rows: list[dict], varied: list[str], outcome_columns: tuple[str, ...],
                stem: str = "outcomes") -> tuple[Path, Path]:
    """Write ``OUT/<stem>.csv`` and ``OUT/<stem>.h5`` (atomically); returns their paths."""
    out = Path(out)
    cols = columns(rows, varied, outcome_columns)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (repr(r[c]) if isinstance(r.get(c), float) else r[c])
                    for c in cols])
    csv_path, h5_path = out / f"{stem}.csv", out / f"{stem}.h5"
    atomic_write_text(csv_path, buf.getvalue())
    with hdf5.write_file(h5_path) as f:
        f.attrs["varied"] = np.array(list(varied), dtype=h5py.string_dtype())
        f.attrs["columns"] = np.array(cols, dtype=h5py.string_dtype())
        for c in cols:
            vals = [r.get(c) for r in rows]
            numeric = c not in TEXT_COLUMNS and all(v is None or v == "" or _is_number(v) for v in vals)
            if numeric:
                f.create_dataset(c, data=np.array([math.nan if v in (None, "") else float(v) for v in vals]))
            else:
                f.create_dataset(c, data=np.array(["" if v is None else str(v) for v in vals],
                                                  dtype=h5py.string_dtype()))
    return csv_path, h5_path


def read_table(path: str | Path) -> list[dict]:
    """Rows of an outcome CSV, numbers as floats (text columns and non-numbers kept as text)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for r in rows:
        out.append({k: (float(v) if k not in TEXT_COLUMNS and v != "" and _is_number(v) else v)
                    for k, v in r.items()})
    return out


__all__ = ["read_table", "write_table"]
