"""Property: ``taisph fragments`` on a SWIFT snapshot that another code (or a disk) got wrong -- a group,
dataset or attribute deleted, an attribute set to an empty array, a string, NaN or a matrix, a dataset
reshaped, cut, retyped (int16, float16, complex, bytes) or given a NaN, inf, huge, tiny or negative value --
ends in exit 0, or in one line naming the file (and the dataset or attribute) and exit 2.

Before the checks of ``taisph.io.swift.read_swift``, the first run of a scratch version of this fuzzer
ended seven of its first few dozen files in tracebacks: from numpy (shapes that do not broadcast, "cannot
reshape"), h5py (``KeyError`` for a deleted ``Units`` group, read by swiftsimio) and swiftsimio
(``AttributeError`` for a deleted unit exponent, "the truth value of an array"); later cases found
``OverflowError`` (units of 1e300 cm), an overflow inside scipy's k-d tree (a coordinate of 1e308), and
numpy warnings printed before a result (NaN values, overflows).  After the fixes ~6,000 scratch cases
over 22 seeds and both readers gave none.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.cli import main

from .test_swift import make_swift_snapshot

ATTR_VALUES = [np.array([]), np.array([np.nan]), np.array([-1.0]), np.array([0]), np.array([1e300]), "text",
               np.arange(8), np.array([2**40]), np.array([-5], np.int64), np.zeros((2, 2))]
DATA_KINDS = ("reshape", "retype", "nonfinite", "huge", "tiny", "negate", "cut")


def _objects(f: h5py.File) -> list[tuple[str, h5py.HLObject]]:
    out: list[tuple[str, h5py.HLObject]] = []
    f.visititems(lambda name, obj: out.append((name, obj)))
    return out


def _mutate(f: h5py.File, data) -> str:
    """One random change to the open file ``f``; a description."""
    objs = _objects(f)
    kind = data.draw(st.sampled_from(("delete", "delete attribute", "set attribute", *DATA_KINDS)))
    with_attrs = [(n, o) for n, o in objs if len(o.attrs)]
    datasets = [(n, o) for n, o in objs if isinstance(o, h5py.Dataset)]
    if kind == "delete" or (kind.endswith("attribute") and not with_attrs) or (kind in DATA_KINDS and not datasets):
        name, _ = data.draw(st.sampled_from(objs))
        del f[name]
        return f"delete {name}"
    if kind.endswith("attribute"):
        name, obj = data.draw(st.sampled_from(with_attrs))
        key = data.draw(st.sampled_from(sorted(obj.attrs)))
        if kind == "delete attribute":
            del obj.attrs[key]
            return f"delete {name}:{key}"
        value = data.draw(st.sampled_from(ATTR_VALUES))
        obj.attrs[key] = value
        return f"{name}:{key} = {value!r}"
    name, obj = data.draw(st.sampled_from(datasets))
    a, attrs = obj[()], dict(obj.attrs)
    del f[name]
    k = data.draw(st.integers(0, max(a.size - 1, 0)))
    if kind == "reshape":
        a = a.reshape(-1) if a.ndim > 1 else np.stack([a, a], -1)
    elif kind == "retype":
        a = a.astype(data.draw(st.sampled_from(["f2", "c8", "S4", "i2"])), casting="unsafe") \
            if a.dtype.kind != "S" else a
    elif kind in ("nonfinite", "huge", "tiny") and a.size:
        pool = {"nonfinite": [np.nan, np.inf, -np.inf], "huge": [1e308, -1e200, 1e160, 3e38],
                "tiny": [5e-324, 1e-300, -1e-200]}[kind]
        a = a.astype(np.float64)
        a.flat[k] = data.draw(st.sampled_from(pool))
    elif kind == "negate" and a.dtype.kind in "if":
        a = -a
    elif kind == "cut":
        a = a[:k]
    d = f.create_dataset(name, data=a)
    for key, value in attrs.items():
        d.attrs[key] = value
    return f"{kind} {name}"


@pytest.fixture(scope="module")
def snapshots(tmp_path_factory) -> dict[str, Path]:
    pytest.importorskip("swiftsimio")
    d = tmp_path_factory.mktemp("swift_damage")
    make_swift_snapshot(d / "snapshot.hdf5")                    # read through swiftsimio
    make_swift_snapshot(d / "bare.hdf5", unit_attrs=False)      # no unit attributes: read through h5py
    return {"snapshot": d / "snapshot.hdf5", "bare": d / "bare.hdf5"}


def _check(snapshots, tmp: Path, data) -> None:
    src = snapshots[data.draw(st.sampled_from(sorted(snapshots)))]
    path = tmp / "case.hdf5"
    shutil.copy(src, path)
    with h5py.File(path, "a") as f, np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")                 # the damage's own casts (complex to real)
        changes = [_mutate(f, data) for _ in range(data.draw(st.integers(1, 3)))]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:   # pytest would take them off stderr
        warnings.simplefilter("always")
        rc = main(["fragments", str(path), "--format", "swift", "--out", str(tmp / "tables")])
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], (changes, [str(w.message) for w in caught])
    assert rc in (0, 2), (changes, lines)
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("taisph: error:") and str(path) in lines[0], (changes, lines)
    else:
        assert all(ln.startswith("note:") for ln in lines), (changes, lines)   # no warning of numpy's


SETTINGS = dict(deadline=None, database=None, suppress_health_check=list(HealthCheck))


@settings(max_examples=60, derandomize=True, **SETTINGS)
@given(data=st.data())
def test_a_malformed_swift_snapshot_is_analysed_or_refused_in_one_line(snapshots, tmp_path, data) -> None:
    _check(snapshots, tmp_path, data)


@pytest.mark.parametrize("change, words", [
    (lambda f: f["PartType0/Velocities"].attrs.__delitem__("U_I exponent"), ["swiftsimio cannot read it"]),
    (lambda f: f["Units"].attrs.__setitem__("Unit length in cgs (U_L)", np.array([1e300])), ["SWIFT units"]),
    (lambda f: f["Header"].attrs.__setitem__("BoxSize", np.array([])), ["Header/BoxSize", "not a number"]),
])
def test_named_faults_are_one_line(snapshots, tmp_path, capsys, change, words) -> None:
    path = tmp_path / "case.hdf5"
    shutil.copy(snapshots["snapshot"], path)
    with h5py.File(path, "a") as f:
        change(f)
    assert main(["fragments", str(path), "--format", "swift", "--out", str(tmp_path / "t")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("taisph")]
    assert len(err) == 1 and all(w in err[0] for w in words), err


@pytest.mark.parametrize("name, value, words", [
    ("Coordinates", 1e308, ["PartType0/Coordinates row 3", "magnitude <= 1e+50"]),
    ("Masses", np.nan, ["PartType0/Masses row 3", "within [1e-50, 1e+50]"]),
    ("Densities", 0.0, ["PartType0/Densities row 3", "within [1e-50, 1e+50]"]),   # volumes m / rho
    ("MaterialIDs", -1, ["PartType0/MaterialIDs row 3", "an integer within [0, 2^63)"]),
])
def test_bad_values_name_the_dataset_and_row(snapshots, tmp_path, capsys, name, value, words) -> None:
    path = tmp_path / "case.hdf5"
    shutil.copy(snapshots["bare"], path)
    with h5py.File(path, "a") as f:
        a = f[f"PartType0/{name}"][()].astype(np.float64 if name != "MaterialIDs" else np.int64)
        a[3] = value
        del f[f"PartType0/{name}"]
        f["PartType0"].create_dataset(name, data=a)
    assert main(["fragments", str(path), "--format", "swift", "--out", str(tmp_path / "t")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("taisph")]
    assert len(err) == 1 and all(w in err[0] for w in words), err


@pytest.mark.slow
@settings(max_examples=600, **SETTINGS)
@given(data=st.data())
def test_malformed_swift_snapshots_bigger_run(snapshots, tmp_path, data) -> None:
    _check(snapshots, tmp_path, data)
