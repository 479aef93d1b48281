"""Restart checkpoints: the full particle state, bit for bit, plus the run's metadata.

A checkpoint is one HDF5 file (``checkpoint.h5``) written atomically and sealed with its SHA-256
(:mod:`taisph.io.hdf5`: a damaged checkpoint is a :class:`RunDirError`, never a resume from wrong
numbers). Arrays are root datasets stored with their own dtype and no lossy filter (optional gzip is
lossless). The metadata (time, step, dt, the RNG state, the output counter, the scenario text, ...) is a
JSON string in the root attribute ``meta``; JSON keeps Python ints of any size (e.g. PCG64 states) and
floats (written with ``repr``) exactly.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from taisph.errors import RunDirError
from taisph.io import hdf5

CHECKPOINT_FORMAT = "taisph-checkpoint"
CHECKPOINT_VERSION = 1


def _json_default(obj: object) -> object:
    """Numpy scalars and arrays inside the metadata become plain JSON numbers and lists."""
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"checkpoint metadata: {type(obj).__name__} is not JSON-serialisable ({obj!r})")


def write_checkpoint(
    path: Path | str,
    arrays: Mapping[str, np.ndarray],
    meta: Mapping[str, object],
    compression: str | None = None,
) -> None:
    """Write ``arrays`` (bit-exact) and ``meta`` (JSON) to ``path`` atomically.

    ``compression`` may be ``None`` or ``"gzip"`` (lossless). Array names must not contain ``/``.
    """
    path = Path(path)
    meta_json = json.dumps(dict(meta), default=_json_default, allow_nan=True, sort_keys=True)
    with hdf5.write_sealed(path) as f:
        f.attrs["format"] = CHECKPOINT_FORMAT
        f.attrs["format_version"] = CHECKPOINT_VERSION
        f.attrs["meta"] = meta_json
        for name, value in arrays.items():
            if "/" in name or not name:
                raise ValueError(f"checkpoint array name {name!r} must be non-empty and contain no '/'")
            arr = np.asarray(value)
            if arr.dtype == object:
                raise TypeError(f"checkpoint array {name!r}: object arrays cannot be stored")
            if compression is not None and arr.ndim > 0 and arr.size > 0:
                f.create_dataset(name, data=arr, compression=compression, shuffle=True)
            else:
                f.create_dataset(name, data=arr)


def read_checkpoint(path: Path | str) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """Read a checkpoint written by :func:`write_checkpoint`: (arrays, meta).

    Raises :class:`taisph.errors.RunDirError` naming the path if it is missing, unreadable or not a
    taisph checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise RunDirError(f"checkpoint {path} does not exist")
    try:
        hdf5.check_seal("checkpoint", path)
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != CHECKPOINT_FORMAT or "meta" not in f.attrs:
                raise RunDirError(f"checkpoint {path} is not a taisph checkpoint (no format/meta attributes)")
            version = int(f.attrs.get("format_version", -1))
            if version != CHECKPOINT_VERSION:
                raise RunDirError(
                    f"checkpoint {path} has format version {version}; this taisph reads {CHECKPOINT_VERSION}"
                )
            meta_text = f.attrs["meta"]
            arrays = {name: np.asarray(ds[()]) for name, ds in f.items() if isinstance(ds, h5py.Dataset)}
            if isinstance(meta_text, bytes):
                meta_text = meta_text.decode("utf-8")
    except RunDirError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError, TypeError) as exc:   # h5py on a damaged unsealed file
        raise RunDirError(f"checkpoint {path} cannot be read (corrupt or not HDF5): {exc}") from exc
    try:
        meta = json.loads(meta_text)
    except json.JSONDecodeError as exc:
        raise RunDirError(f"checkpoint {path}: metadata is not valid JSON: {exc}") from exc
    return arrays, meta
