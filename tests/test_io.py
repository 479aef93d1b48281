"""Snapshots, checkpoints, the conserved-quantities log and the XDMF index (taisph.io)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from taisph.errors import RunDirError
from taisph.io.atomic import atomic_path, atomic_write_text
from taisph.io.checkpoint import read_checkpoint, write_checkpoint
from taisph.io.conserved import DEFAULT_COLUMNS, ConservedLog
from taisph.io.snapshots import (
    last_snapshot,
    list_snapshots,
    read_snapshot,
    snapshot_path,
    write_snapshot,
)
from taisph.io.xdmf import write_xdmf


def _fields(rng: np.random.Generator, n: int = 50, dim: int = 3) -> dict[str, np.ndarray]:
    return {
        "x": rng.normal(size=(n, dim)),
        "v": rng.normal(size=(n, dim)),
        "m": rng.uniform(1.0, 2.0, n),
        "rho": rng.uniform(2000.0, 3000.0, n),
        "e": rng.uniform(0.0, 1e6, n),
        "sml": np.full(n, 0.1),
        "p": rng.normal(size=n) * 1e9,
        "soundspeed": rng.uniform(1e3, 5e3, n),
        "material_type": rng.integers(0, 2, n).astype(np.int32),
        "deviatoric_stress": rng.normal(size=(n, dim, dim)),
        "damage_total": rng.uniform(0.0, 1.0, n),
        "id": np.arange(n, dtype=np.int64)[::-1].copy(),
        "body": (np.arange(n) % 2).astype(np.int32),
    }


def _attrs(time: float = 1.25, dim: int = 3) -> dict[str, object]:
    return {
        "time": time,
        "dim": dim,
        "step": 42,
        "material_names": ["basalt", "Wassereis (H₂O, ü)"],
        "material_is_water": np.array([False, True]),
        "material_rho0": np.array([2700.0, 917.0]),
        "G": 6.674e-11,
        "kernel": "wendland_c2",
        "taisph_version": "0.1.0",
        "scenario_name": "test ✓",
    }


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


# ------------------------------------------------------------------ snapshots


def test_snapshot_round_trip_bit_exact(tmp_path: Path, rng: np.random.Generator) -> None:
    fields = _fields(rng)
    attrs = _attrs()
    path = write_snapshot(tmp_path, 12, fields, attrs)
    assert path == tmp_path / "snapshots" / "snap_00012.h5" == snapshot_path(tmp_path, 12)

    data, got = read_snapshot(path)
    for name, arr in fields.items():
        assert _same_bits(data[name], arr), name
    # time is also a scalar dataset (contract), n_particles filled in from x
    assert data["time"].shape == () and float(data["time"]) == attrs["time"]
    assert got["n_particles"] == 50 and got["dim"] == 3 and got["step"] == 42
    assert got["time"] == attrs["time"] and got["G"] == attrs["G"]
    assert got["kernel"] == "wendland_c2" and isinstance(got["kernel"], str)
    assert got["scenario_name"] == "test ✓"
    assert list(got["material_names"]) == attrs["material_names"]
    np.testing.assert_array_equal(got["material_is_water"], [False, True])
    assert _same_bits(got["material_rho0"], attrs["material_rho0"])
    with h5py.File(path, "r") as f:  # stored as variable-length UTF-8 strings, readable by any HDF5 tool
        for key in ("material_names", "kernel"):
            info = h5py.check_string_dtype(f.attrs.get_id(key).dtype)
            assert info is not None and info.encoding == "utf-8" and info.length is None, key


def test_snapshot_converts_to_contract_dtypes(tmp_path: Path, rng: np.random.Generator) -> None:
    fields = _fields(rng, n=5)
    fields["material_type"] = fields["material_type"].astype(np.int64)  # lossless -> i4
    fields["rho"] = fields["rho"].astype(np.float32)  # f32 run: widened exactly to f8
    data, _ = read_snapshot(write_snapshot(tmp_path, 0, fields, _attrs()))
    assert data["material_type"].dtype == np.int32 and data["rho"].dtype == np.float64
    np.testing.assert_array_equal(data["rho"], fields["rho"])
    fields["material_type"] = np.array([2**40, 0, 0, 0, 0])  # would overflow i4
    with pytest.raises(ValueError, match="material_type"):
        write_snapshot(tmp_path, 1, fields, _attrs())
    assert not snapshot_path(tmp_path, 1).exists()


def test_list_and_last_snapshot_order(tmp_path: Path, rng: np.random.Generator) -> None:
    fields = _fields(rng, n=3)
    for i in (2, 100000, 10, 99999, 1):  # written out of order; 100000 has six digits (sorts by number)
        write_snapshot(tmp_path, i, fields, _attrs(time=float(i)))
    snap_dir = tmp_path / "snapshots"
    (snap_dir / ".snap_00099.h5.tmp-123-abcd").write_bytes(b"partial")  # crashed writer's temp file
    (snap_dir / "notes.txt").write_text("not a snapshot")
    names = [p.name for p in list_snapshots(tmp_path)]
    assert names == ["snap_00001.h5", "snap_00002.h5", "snap_00010.h5", "snap_99999.h5", "snap_100000.h5"]
    assert last_snapshot(tmp_path).name == "snap_100000.h5"


def test_missing_run_dir_and_no_snapshots(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_run"
    with pytest.raises(RunDirError, match="no_such_run"):
        list_snapshots(missing)
    with pytest.raises(RunDirError, match="no_such_run"):
        last_snapshot(missing)
    empty = tmp_path / "empty_run"
    empty.mkdir()
    assert list_snapshots(empty) == []
    with pytest.raises(RunDirError, match=r"empty_run holds no snapshots"):
        last_snapshot(empty)
    (empty / "snapshots").mkdir()
    with pytest.raises(RunDirError, match="holds no snapshots"):
        last_snapshot(empty)
    with pytest.raises(RunDirError, match="holds no snapshots"):
        write_xdmf(empty)


def test_read_missing_or_corrupt_snapshot(tmp_path: Path) -> None:
    with pytest.raises(RunDirError, match="snap_00003.h5"):
        read_snapshot(tmp_path / "snapshots" / "snap_00003.h5")
    bad = tmp_path / "snap_00004.h5"
    bad.write_bytes(b"\x89HDF garbage, e.g. a file truncated by a full disk")
    with pytest.raises(RunDirError, match="snap_00004.h5"):
        read_snapshot(bad)


def test_atomic_write_keeps_previous_file_when_writer_raises(tmp_path: Path, rng: np.random.Generator) -> None:
    good = _fields(rng, n=4)
    path = write_snapshot(tmp_path, 0, good, _attrs())
    before = path.read_bytes()

    # 1) a writer that raises half-way through the file
    with pytest.raises(RuntimeError, match="disk on fire"):
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
            f.create_dataset("x", data=np.zeros((4, 3)))
            raise RuntimeError("disk on fire")
    # 2) write_snapshot itself failing mid-way (an attribute it cannot store, after the datasets)
    with pytest.raises(TypeError, match="bad_attr"):
        write_snapshot(tmp_path, 0, _fields(rng, n=4), {**_attrs(), "bad_attr": {"a": 1}})

    assert path.read_bytes() == before  # previous snapshot intact, byte for byte
    assert sorted(p.name for p in path.parent.iterdir()) == ["snap_00000.h5"]  # no temp files left
    data, _ = read_snapshot(path)
    assert _same_bits(data["x"], good["x"])


def test_atomic_write_text(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "report.json"
    atomic_write_text(target, '{"a": 1}\n')
    assert target.read_text() == '{"a": 1}\n'
    with pytest.raises(ValueError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise ValueError("stop")
    assert target.read_text() == '{"a": 1}\n'
    assert [p.name for p in target.parent.iterdir()] == ["report.json"]


# ------------------------------------------------------------------ checkpoints


@pytest.mark.parametrize("compression", [None, "gzip"])
def test_checkpoint_round_trip_bit_exact(tmp_path: Path, rng: np.random.Generator, compression) -> None:
    specials = np.array([np.nan, np.inf, -np.inf, -0.0, 5e-324, np.finfo(float).max, 1.0 / 3.0])
    arrays = {
        "x": rng.normal(size=(20, 3)),
        "rho": np.concatenate([rng.uniform(size=13), specials]),
        "rho_f32": rng.uniform(size=20).astype(np.float32),
        "id": rng.integers(-(2**62), 2**62, 20, dtype=np.int64),
        "material_type": rng.integers(0, 3, 20).astype(np.int32),
        "cell_key": rng.integers(0, 2**63, 20, dtype=np.uint64) * np.uint64(2),
        "flaw_active": rng.uniform(size=20) < 0.5,
        "scalar": np.array(3.5),
        "empty": np.zeros((0, 3)),
    }
    gen = np.random.default_rng(987)
    gen.normal(size=7)  # advance the stream
    meta = {
        "time": 0.1 + 0.2,  # not a round number in binary
        "step": np.int64(1234),
        "dt": 1.0e-7 / 3.0,
        "output_counter": 5,
        "rng_state": gen.bit_generator.state,  # PCG64: 128-bit integers
        "scenario": '[run]\nname = "Ärger über Eis"\nend_time = 1e-3\n',
        "dims": [3, 3],
    }
    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, arrays, meta, compression=compression)
    got_arrays, got_meta = read_checkpoint(path)

    assert set(got_arrays) == set(arrays)
    for name, arr in arrays.items():
        assert _same_bits(got_arrays[name], arr), name
    assert got_meta == {**meta, "step": 1234}
    assert got_meta["time"] == 0.1 + 0.2 and got_meta["dt"] == 1.0e-7 / 3.0
    restored = np.random.default_rng()
    restored.bit_generator.state = got_meta["rng_state"]
    np.testing.assert_array_equal(restored.normal(size=5), gen.normal(size=5))  # same stream continues


def test_checkpoint_errors(tmp_path: Path, rng: np.random.Generator) -> None:
    with pytest.raises(RunDirError, match="nowhere.h5"):
        read_checkpoint(tmp_path / "nowhere.h5")
    snap = write_snapshot(tmp_path, 0, _fields(rng, n=2), _attrs())
    with pytest.raises(RunDirError, match="not a taisph checkpoint"):
        read_checkpoint(snap)
    with pytest.raises(TypeError, match="not JSON-serialisable"):
        write_checkpoint(tmp_path / "c.h5", {}, {"f": object()})
    assert not (tmp_path / "c.h5").exists()


# ------------------------------------------------------------------ conserved.csv


def test_conserved_log_append_read_truncate(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "conserved.csv"
    log = ConservedLog(path, DEFAULT_COLUMNS)
    rows = []
    for step in range(6):
        row = {"time": step * 0.1, "step": step, "n": 1000, "mass": 1.0 + rng.normal() * 1e-17,
               "px": rng.normal(), "py": rng.normal(), "Lz": rng.normal(), "e_kin": rng.uniform(),
               "e_total": rng.uniform() * 1e30}  # pz, Lx, Ly, e_int, e_grav left out: 0
        log.append(row)
        rows.append(row)
    table = ConservedLog.read(path)
    assert list(table) == DEFAULT_COLUMNS
    assert table["step"].dtype == np.int64 and table["n"].dtype == np.int64
    for col in ("time", "mass", "px", "py", "Lz", "e_kin", "e_total"):  # exact round trip through text
        np.testing.assert_array_equal(table[col], [r[col] for r in rows])
    np.testing.assert_array_equal(table["pz"], np.zeros(6))
    with pytest.raises(ValueError, match="unknown columns"):
        log.append({"time": 1.0, "energy": 2.0})

    log.truncate_after(0.2)  # keeps rows with t <= 0.2, the one at exactly 0.2 included
    times = ConservedLog.read(path)["time"]
    assert list(times) == [0.0, 0.1, 0.2]
    log.append({"time": 0.35, "step": 99})
    assert ConservedLog.read(path)["step"][-1] == 99


def test_conserved_log_resume_after_crash(tmp_path: Path) -> None:
    path = tmp_path / "conserved.csv"
    log = ConservedLog(path, ["time", "step", "mass"])
    for k in range(5):
        log.append({"time": float(k), "step": k, "mass": 2.0})
    with open(path, "a") as fh:  # a crash in the middle of writing a row
        fh.write("5.0,5,2.0000")
    assert len(ConservedLog.read(path)["time"]) == 5  # partial row skipped

    resumed = ConservedLog(path, ["time", "step", "mass"], resume=True)
    resumed.truncate_after(2.0)  # checkpoint was at t = 2
    resumed.append({"time": 3.0, "step": 3, "mass": 2.0})
    table = ConservedLog.read(path)
    np.testing.assert_array_equal(table["time"], [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(table["step"], [0, 1, 2, 3])

    with pytest.raises(RunDirError, match="conserved.csv"):
        ConservedLog(path, ["time", "mass"], resume=True)
    ConservedLog(path, ["time", "mass"])  # a fresh log replaces the file
    assert len(ConservedLog.read(path)["time"]) == 0
    with pytest.raises(RunDirError, match="missing.csv"):
        ConservedLog.read(tmp_path / "missing.csv")


def test_conserved_log_with_bytes_that_are_not_utf8(tmp_path: Path) -> None:
    """A damaged block in the log (bytes that are not UTF-8) loses the rows it hits, never the run: reading
    and resuming skip them as they skip a partial row (a resume raised UnicodeDecodeError before)."""
    path = tmp_path / "conserved.csv"
    log = ConservedLog(path, ["time", "step", "mass"])
    for k in range(4):
        log.append({"time": float(k), "step": k, "mass": 2.0})
    raw = bytearray(path.read_bytes())
    second = raw.index(b"\n1.0,") + 1
    raw[second + 1] = 0xFF                       # inside the row of t = 1
    path.write_bytes(bytes(raw))
    np.testing.assert_array_equal(ConservedLog.read(path)["time"], [0.0, 2.0, 3.0])
    resumed = ConservedLog(path, ["time", "step", "mass"], resume=True)
    resumed.append({"time": 4.0, "step": 4, "mass": 2.0})
    np.testing.assert_array_equal(ConservedLog.read(path)["time"], [0.0, 2.0, 3.0, 4.0])
    path.write_bytes(b"\xfftime,step,mass\n0.0,0,2.0\n")    # the header itself damaged: one line
    with pytest.raises(RunDirError, match="has columns"):
        ConservedLog(path, ["time", "step", "mass"], resume=True)


# ------------------------------------------------------------------ XDMF


def _check_hdf_item(item: ET.Element, xdmf_dir: Path, expect_file: str) -> None:
    file, _, dataset = item.text.strip().partition(":/")
    assert file == expect_file  # each grid references its own snapshot, by relative path
    with h5py.File(xdmf_dir / file, "r") as f:
        shape = f[dataset].shape
    assert [int(d) for d in item.get("Dimensions").split()] == list(shape)
    assert int(item.get("Precision")) == 8 or dataset in ("material_type", "body")


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_xdmf_well_formed_and_complete(tmp_path: Path, rng: np.random.Generator, dim: int) -> None:
    times = [0.0, 0.5, 1.0 / 3.0]
    n = [7, 7, 6]  # particle number may change between outputs
    for i, (t, ni) in enumerate(zip(times, n, strict=True)):
        write_snapshot(tmp_path, i, _fields(rng, n=ni, dim=dim), _attrs(time=t, dim=dim))
    path = write_xdmf(tmp_path)
    assert path == tmp_path / "snapshots" / "run.xdmf"

    root = ET.parse(path).getroot()  # well-formed XML
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    collection = root.find("Domain/Grid")
    assert collection.get("GridType") == "Collection" and collection.get("CollectionType") == "Temporal"
    grids = collection.findall("Grid")
    assert [g.get("Name") for g in grids] == ["snap_00000", "snap_00001", "snap_00002"]
    for grid, t, ni in zip(grids, times, n, strict=True):
        file = f"{grid.get('Name')}.h5"
        assert float(grid.find("Time").get("Value")) == t
        topo = grid.find("Topology")
        assert topo.get("TopologyType") == "Polyvertex" and int(topo.get("NumberOfElements")) == ni
        geometry = grid.find("Geometry")
        assert geometry.get("GeometryType") == {1: "X_Y_Z", 2: "XY", 3: "XYZ"}[dim]
        hdf_items = [it for it in grid.iter("DataItem") if it.get("Format") == "HDF"]
        for item in hdf_items:
            _check_hdf_item(item, path.parent, file)
        names = {a.get("Name"): a for a in grid.findall("Attribute")}
        for scalar in ("rho", "e", "p", "m", "sml", "soundspeed", "material_type", "damage_total", "id"):
            assert names[scalar].get("AttributeType") == "Scalar", scalar
        if dim == 3:
            assert names["v"].get("AttributeType") == "Vector"
            assert names["deviatoric_stress"].get("AttributeType") == "Tensor"
        else:
            assert {f"v_{c}" for c in "xyz"[:dim]} <= set(names)
        # every value DataItem (geometry and attributes) describes ni values
        for holder in [geometry, *names.values()]:
            top = holder.findall("DataItem")
            assert top
            for item in top:
                dims = [int(d) for d in item.get("Dimensions").split()]
                assert dims[0] == ni
