"""The fragment-table file format: writer and reader in one place.

``RUN_DIR/fragments/`` holds, for an analysed snapshot with output index TAG (5 digits):

* ``fragments_TAG.h5``: root attributes ``material_names``, ``material_is_water``, ``summary_json`` (and
  every numeric summary entry as its own attribute); groups ``fragments`` (plus ``particle_fragment``,
  ``particle_id``), ``aggregates`` (plus ``fragment_aggregate``, ``n_fragments``), ``totals`` and
  ``excluded`` (1-row tables), each with the datasets ``mass``, ``n_particles``, ``x``, ``v``, ``spin``,
  ``material_mass``, ``volume``, ``damage_mean``, ``tracer_water`` (Σ m_i w_i of the sub-resolution water
  tracer; a file without it reads as zeros), ``water_mass`` (water materials + tracer; SI units);
* ``fragments_TAG.csv``, ``aggregates_TAG.csv``: the same rows as text;
* ``summary_TAG.json``: :func:`taisph.analysis.fragments.summarise`.

:func:`write_tables` writes them (every file atomically); :func:`read_fragment_tables` reads the HDF5
file back into a catalogue for the hand-off (:func:`taisph.nbody.handoff`).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np

from taisph.analysis.groups import AggregateCatalogue, FragmentCatalogue, GroupTable
from taisph.errors import RunDirError
from taisph.io import hdf5
from taisph.io.atomic import atomic_path


def _write_csv(path: Path, cols: dict[str, np.ndarray]) -> None:
    names = list(cols)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*(cols[k] for k in names), strict=True):
            w.writerow([repr(float(c)) if isinstance(c, float | np.floating) else int(c) for c in row])


def _write_group(g: h5py.Group, table: GroupTable) -> None:
    for name in ("mass", "n_particles", "x", "v", "spin", "material_mass", "volume", "damage_mean",
                 "tracer_water"):
        g.create_dataset(name, data=getattr(table, name))
    g.create_dataset("water_mass", data=table.water_mass)


def write_tables(result_dir: Path | str, tag: str, fragments: FragmentCatalogue, aggregates,
                 summary: dict) -> dict[str, Path]:
    """Write ``fragments_TAG.{h5,csv}``, ``aggregates_TAG.csv`` and ``summary_TAG.json`` to result_dir."""
    out = Path(result_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"h5": out / f"fragments_{tag}.h5", "fragments_csv": out / f"fragments_{tag}.csv",
             "aggregates_csv": out / f"aggregates_{tag}.csv", "summary": out / f"summary_{tag}.json"}
    with hdf5.write_file(files["h5"]) as f:
        str_t = h5py.string_dtype(encoding="utf-8")
        f.attrs["material_names"] = np.array(fragments.material_names, dtype=str_t)
        f.attrs["material_is_water"] = fragments.material_is_water
        f.attrs["summary_json"] = json.dumps(summary)
        for key, val in summary.items():
            if isinstance(val, int | float):
                f.attrs[key] = val
        gf = f.create_group("fragments")
        _write_group(gf, fragments)
        gf.create_dataset("particle_fragment", data=fragments.particle_fragment)
        gf.create_dataset("particle_id", data=fragments.particle_id)
        ga = f.create_group("aggregates")
        _write_group(ga, aggregates)
        ga.create_dataset("fragment_aggregate", data=aggregates.fragment_aggregate)
        ga.create_dataset("n_fragments", data=aggregates.n_fragments)
        _write_group(f.create_group("totals"), fragments.totals)
        _write_group(f.create_group("excluded"), fragments.excluded)
    _write_csv(files["fragments_csv"], {**fragments.columns(),
                                        "aggregate": aggregates.fragment_aggregate})
    _write_csv(files["aggregates_csv"], {**aggregates.columns(), "n_fragments": aggregates.n_fragments})
    with atomic_path(files["summary"]) as tmp, open(tmp, "w") as f:
        json.dump(summary, f, indent=2)
    return files


def _group_table(g: h5py.Group, names: tuple[str, ...], is_water: np.ndarray, cls=None, **extra):
    cls = cls or GroupTable
    return cls(mass=g["mass"][()], n_particles=g["n_particles"][()], x=g["x"][()], v=g["v"][()],
               spin=g["spin"][()], material_mass=g["material_mass"][()], volume=g["volume"][()],
               damage_mean=g["damage_mean"][()], material_names=names, material_is_water=is_water,
               tracer_water=g["tracer_water"][()] if "tracer_water" in g else None, **extra)


def read_fragment_tables(path: Path | str, which: str = "aggregates"):
    """The ``aggregates`` (or ``fragments``) of a ``fragments_NNNNN.h5`` file as a catalogue with its
    ``totals`` and ``excluded`` rows, ready for :func:`taisph.nbody.handoff`."""
    if which not in ("aggregates", "fragments"):
        raise ValueError(f"which must be 'aggregates' or 'fragments', got {which!r}")
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            names = tuple(str(s.decode() if isinstance(s, bytes) else s) for s in f.attrs["material_names"])
            is_water = np.asarray(f.attrs["material_is_water"], dtype=bool)
            totals = _group_table(f["totals"], names, is_water)
            excluded = _group_table(f["excluded"], names, is_water)
            summary = json.loads(f.attrs["summary_json"])
            cls = AggregateCatalogue if which == "aggregates" else FragmentCatalogue
            extra = {"totals": totals, "excluded": excluded, "G": float(summary.get("G", 0.0))}
            if which == "fragments":
                extra["time"] = float(summary.get("time", 0.0))
            table = _group_table(f[which], names, is_water, cls=cls, **extra)
    except (OSError, KeyError) as exc:
        raise RunDirError(f"fragment tables {path} cannot be read: {exc}") from exc
    return table, summary
