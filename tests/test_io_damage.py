"""Property: a snapshot or checkpoint with any byte damaged either reads exactly as written or fails with
one RunDirError naming the file -- never wrong numbers, a missing dataset or another exception.

Before the seal (taisph.io.hdf5), a flipped byte anywhere in a small file was read back silently wrong in
12 % (checkpoint) to 21 % (snapshot) of the cases and raised h5py's RuntimeError in 5-6 %;
with the seal (SHA-256 in the user block, checked before HDF5 opens the file) none; unsealed, HDF5
itself crashed (a segmentation fault) on one of this test's cases."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.errors import RunDirError
from taisph.io.checkpoint import read_checkpoint, write_checkpoint
from taisph.io.snapshots import read_snapshot, write_snapshot

SETTINGS = dict(deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
_rng = np.random.default_rng(5)
ARRAYS = {"x": _rng.normal(size=(40, 3)), "rho": _rng.uniform(size=40), "id": np.arange(40, dtype=np.int64),
          "flaw_active": _rng.uniform(size=40) < 0.5, "scalar": np.array(2.5), "empty": np.zeros((0, 3))}
META = {"time": 0.1 + 0.2, "step": 12, "rng_state": {"s": 2**100}, "scenario": 'name = "Ärger"\n'}
FIELDS = {"x": ARRAYS["x"], "v": _rng.normal(size=(40, 3)), "m": ARRAYS["rho"],
          "material_type": np.zeros(40, dtype=np.int32)}
ATTRS = {"time": 0.5, "step": 3, "material_names": np.array(["basalt", "ice"]), "dim": 3}


def _same(got: dict, want: dict) -> bool:
    return set(got) == set(want) and all(
        got[k].dtype == np.asarray(want[k]).dtype and got[k].shape == np.asarray(want[k]).shape
        and got[k].tobytes() == np.asarray(want[k]).tobytes() for k in want)


def _damaged(good: bytes, pos: int, mask: int, tmp: str) -> Path:
    b = bytearray(good)
    b[pos % len(b)] ^= mask
    path = Path(tmp) / "damaged.h5"
    path.write_bytes(bytes(b))
    return path


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("damage")
    write_checkpoint(d / "checkpoint.h5", ARRAYS, META)
    snap = write_snapshot(d, 0, FIELDS, ATTRS)
    return {"checkpoint": (d / "checkpoint.h5").read_bytes(), "snapshot": snap.read_bytes(),
            "snapshot_attrs": read_snapshot(snap)[1]}


def test_undamaged_files_read_back_exactly(written) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        arrays, meta = read_checkpoint(_damaged(written["checkpoint"], 0, 0, tmp))
        assert _same(arrays, ARRAYS) and meta == META
        fields, attrs = read_snapshot(_damaged(written["snapshot"], 0, 0, tmp))
    assert _same({k: v for k, v in fields.items() if k != "time"}, FIELDS)
    assert attrs["step"] == 3 and list(attrs["material_names"]) == ["basalt", "ice"]


def _checkpoint_exact(written, path: Path) -> bool:
    arrays, meta = read_checkpoint(path)
    return _same(arrays, ARRAYS) and meta == META


def _snapshot_exact(written, path: Path) -> bool:
    fields, attrs = read_snapshot(path)
    want = written["snapshot_attrs"]
    return (_same({k: v for k, v in fields.items() if k != "time"}, FIELDS) and set(attrs) == set(want)
            and all(str(attrs[k]) == str(want[k]) for k in want))


@pytest.mark.parametrize("kind, reads_exactly", [("checkpoint", _checkpoint_exact), ("snapshot", _snapshot_exact)])
@settings(max_examples=400, **SETTINGS)
@given(pos=st.integers(0, 2**31), mask=st.integers(1, 255))
def test_a_damaged_file_is_refused_or_reads_exactly(written, kind, reads_exactly, pos, mask) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = _damaged(written[kind], pos, mask, tmp)
        try:
            assert reads_exactly(written, path)
        except RunDirError as exc:
            assert "\n" not in str(exc) and "damaged.h5" in str(exc)
