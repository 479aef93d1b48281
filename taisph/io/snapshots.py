"""HDF5 snapshots of the particle state, one file per output (``snapshots/snap_00012.h5``).

The layout follows the snapshot contract (``notes/snapshot_format.md``): root datasets named as in
miluphcuda where a quantity matches (``x``, ``v``, ``m``, ``rho``, ``e``, ``sml``, ``p``, ``soundspeed``,
``material_type``, ``deviatoric_stress``, ``damage_total``, ...), a scalar dataset ``time``, and root
attributes (``time``, ``dim``, ``step``, ``n_particles``, ``material_names``, ...). Strings, and arrays of
strings, are stored as variable-length UTF-8 so h5py, ParaView and miluphcuda's tools read them. The
file is sealed with its SHA-256 in HDF5's user block (:mod:`taisph.io.hdf5`), so a damaged snapshot fails
:func:`read_snapshot` in one line instead of handing wrong numbers to ``taisph fragments`` or a resume.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from taisph.errors import RunDirError
from taisph.io import hdf5
from taisph.io.atomic import is_temp_file

SNAPSHOT_DIR = "snapshots"
#: damaged snapshots are moved here (``snapshots/damaged/``), out of the run's listing, kept for inspection
DAMAGED_DIR = "damaged"
_NAME_RE = re.compile(r"^snap_(\d{5,})\.h5$")

#: dtypes the contract fixes; arrays of another dtype are converted when that is lossless
CONTRACT_DTYPES: dict[str, np.dtype] = {
    **{k: np.dtype("f8") for k in ("x", "v", "m", "rho", "e", "sml", "p", "soundspeed",
                                   "deviatoric_stress", "damage_total", "time", "water_fraction")},
    "material_type": np.dtype("i4"),
    "body": np.dtype("i4"),
    "id": np.dtype("i8"),
}

_STR_DTYPE = h5py.string_dtype(encoding="utf-8")


def snapshot_path(run_dir: Path | str, index: int) -> Path:
    """``run_dir/snapshots/snap_{index:05d}.h5``."""
    if index < 0:
        raise ValueError(f"snapshot index must be >= 0, got {index}")
    return Path(run_dir) / SNAPSHOT_DIR / f"snap_{index:05d}.h5"


def snapshot_index(path: Path | str) -> int:
    """The output index encoded in a snapshot file name (``snap_00012.h5`` -> 12)."""
    match = _NAME_RE.match(Path(path).name)
    if match is None:
        raise ValueError(f"{path} is not a snapshot file name (snap_NNNNN.h5)")
    return int(match.group(1))


def _to_contract_dtype(name: str, value: np.ndarray) -> np.ndarray:
    want = CONTRACT_DTYPES.get(name)
    if want is None or value.dtype == want:
        return value
    if not np.can_cast(value.dtype, want, casting="same_kind"):
        raise TypeError(f"snapshot dataset {name!r}: dtype {value.dtype} cannot be stored as {want}")
    converted = value.astype(want)
    if not np.array_equal(converted, value, equal_nan=converted.dtype.kind in "fc"):
        raise ValueError(f"snapshot dataset {name!r}: converting {value.dtype} to {want} changes values")
    return converted


def _attr_value(key: str, value: object) -> object:
    """Convert an attribute to something h5py stores portably (strings as variable-length UTF-8)."""
    if isinstance(value, str):
        return value  # h5py stores a Python str as a variable-length UTF-8 string
    if isinstance(value, bool | int | float | np.generic):
        return value
    if isinstance(value, list | tuple | np.ndarray):
        arr = np.asarray(value)
        if arr.dtype.kind in "US" or (arr.dtype == object and all(isinstance(s, str) for s in arr.flat)):
            return np.array([str(s) for s in arr.flat], dtype=_STR_DTYPE).reshape(arr.shape)
        if arr.dtype == object:
            raise TypeError(f"snapshot attribute {key!r}: cannot store an array of {type(arr.flat[0])}")
        return arr
    raise TypeError(f"snapshot attribute {key!r}: cannot store a value of type {type(value).__name__}")


def write_snapshot(
    run_dir: Path | str,
    index: int,
    fields: Mapping[str, np.ndarray],
    attrs: Mapping[str, object],
    compression: str | None = None,
) -> Path:
    """Write snapshot ``index`` of ``run_dir`` atomically and return its path.

    ``fields`` are the root datasets (per-particle arrays with the particle index first, plus scalars
    such as ``time``); ``attrs`` the root attributes. If ``time`` is an attribute but not a field, the
    scalar dataset ``time`` is written too; ``n_particles`` and ``dim`` are filled in from ``x`` if absent.
    ``compression`` (``None`` or ``"gzip"``, both lossless) applies to the per-particle arrays.
    """
    path = snapshot_path(run_dir, index)
    data = {name: _to_contract_dtype(name, np.asarray(value)) for name, value in fields.items()}
    lengths = {name: arr.shape[0] for name, arr in data.items() if arr.ndim > 0}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"snapshot {path}: per-particle arrays differ in length: {lengths}")
    attributes = dict(attrs)
    if "time" not in data and "time" in attributes:
        data["time"] = np.asarray(attributes["time"], dtype="f8")
    if "x" in data and data["x"].ndim == 2:
        attributes.setdefault("n_particles", int(data["x"].shape[0]))
        attributes.setdefault("dim", int(data["x"].shape[1]))

    with hdf5.write_sealed(path) as f:
        for name, arr in data.items():
            if "/" in name:
                raise ValueError(f"snapshot dataset name {name!r} must not contain '/'")
            if arr.ndim > 0 and compression is not None and arr.size > 0:
                f.create_dataset(name, data=arr, compression=compression, shuffle=True)
            else:
                f.create_dataset(name, data=arr)
        for key, value in attributes.items():
            f.attrs[key] = _attr_value(key, value)
    return path


def _decode_attr(value: object) -> object:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray):
        if value.dtype == object or value.dtype.kind == "S":
            items = [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in value.flat]
            return np.array(items, dtype=str).reshape(value.shape)
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_checked(path: Path | str, read):
    """``read(f)`` on the snapshot at ``path`` opened with h5py once its seal checks out; a missing, damaged
    or unreadable file is a RunDirError naming the path."""
    path = Path(path)
    if not path.is_file():
        raise RunDirError(f"snapshot {path} does not exist")
    try:
        hdf5.check_seal("snapshot", path)
        with h5py.File(path, "r") as f:
            return read(f)
    except RunDirError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError, TypeError) as exc:   # h5py on a damaged unsealed file
        raise RunDirError(f"snapshot {path} cannot be read (corrupt or not HDF5): {exc}") from exc


def _attrs(f: h5py.File) -> dict[str, object]:
    return {key: _decode_attr(value) for key, value in f.attrs.items()}


def read_snapshot(path: Path | str) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """Read a snapshot: (datasets, attributes). Scalar datasets come back as 0-d arrays, string
    attributes as ``str`` and string arrays as numpy arrays of ``str``.

    Raises :class:`taisph.errors.RunDirError` naming the path if the file is missing, damaged (its seal,
    :mod:`taisph.io.hdf5`) or unreadable.
    """
    return _read_checked(path, lambda f: ({name: np.asarray(item[()]) for name, item in f.items()
                                           if isinstance(item, h5py.Dataset)}, _attrs(f)))


def read_snapshot_attrs(path: Path | str) -> dict[str, object]:
    """The root attributes of a snapshot alone (time, step, ...), checked as :func:`read_snapshot` checks
    the whole file."""
    return _read_checked(path, _attrs)


def reached(run_dir: Path | str, end_time: float) -> bool:
    """True if the last snapshot of ``run_dir`` is at ``end_time`` (relative tolerance 1e-9) or later: the run
    is finished.  False if it has none (or no snapshot directory), or if the last one cannot be read
    (:func:`read_snapshot_attrs`): its resume then sets that snapshot aside and, where the checkpoint holds
    its state, writes it again (:meth:`taisph.run.Runner.resume`)."""
    try:
        snaps = list_snapshots(run_dir)
        return bool(snaps) and float(read_snapshot_attrs(snaps[-1])["time"]) >= end_time * (1.0 - 1e-9)
    except RunDirError:
        return False


def list_snapshots(run_dir: Path | str) -> list[Path]:
    """All snapshots of ``run_dir``, sorted by output index; temporary files are ignored.

    Raises :class:`RunDirError` if ``run_dir`` does not exist; returns ``[]`` if it has no snapshots.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunDirError(f"run directory {run_dir} does not exist")
    snap_dir = run_dir / SNAPSHOT_DIR
    if not snap_dir.is_dir():
        return []
    found = [p for p in snap_dir.iterdir() if p.is_file() and not is_temp_file(p) and _NAME_RE.match(p.name)]
    return sorted(found, key=snapshot_index)


def last_snapshot(run_dir: Path | str) -> Path:
    """The snapshot with the highest index; :class:`RunDirError` if there is none."""
    snaps = list_snapshots(run_dir)
    if not snaps:
        raise RunDirError(f"run directory {run_dir} holds no snapshots")
    return snaps[-1]


def snapshot_damage(path: Path | str) -> str | None:
    """Why the snapshot at ``path`` cannot be used (damaged, truncated, not HDF5, no ``x``), or ``None``.

    The checks of :func:`read_snapshot` (the seal, :mod:`taisph.io.hdf5`: any damaged byte of a sealed
    file, which costs one hashing pass over the file), then its metadata and the shape of ``x``: HDF5
    detects a truncated unsealed file at open (the stored end of file lies beyond the real one).
    """
    def usable(f: h5py.File) -> str | None:
        if "x" not in f or not isinstance(f["x"], h5py.Dataset):
            return "it has no dataset 'x'"
        f["x"].shape  # noqa: B018 - reads the dataset header
        dict(f.attrs)
        return None

    try:
        return _read_checked(path, usable)
    except RunDirError as exc:           # "snapshot PATH is damaged: WHY" -> "WHY", on one line
        why = str(exc).removeprefix(f"snapshot {path} ").removeprefix("is damaged: ")
        return why.splitlines()[0] if why else "unreadable"


def move_damaged_snapshots(run_dir: Path | str) -> list[tuple[Path, Path, str]]:
    """Move every snapshot of ``run_dir`` that cannot be read into ``snapshots/damaged/``.

    Returns (old path, new path, reason) for each; the run's listing, its XDMF index and ``--resume``
    then go on without them (the data of a damaged output are lost, the file is kept for inspection).
    """
    moved = []
    for snap in list_snapshots(run_dir):
        why = snapshot_damage(snap)
        if why is None:
            continue
        target_dir = snap.parent / DAMAGED_DIR
        target_dir.mkdir(exist_ok=True)
        target = target_dir / snap.name
        k = 1
        while target.exists():
            target = target_dir / f"{snap.stem}.{k}{snap.suffix}"
            k += 1
        os.replace(snap, target)
        moved.append((snap, target, why))
    return moved
