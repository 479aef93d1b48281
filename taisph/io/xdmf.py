"""An XDMF 3 index of a run's snapshots (``snapshots/run.xdmf``), so ParaView opens the run as a time series.

The XML holds no data: each time step is a Uniform grid of Polyvertex topology whose geometry and
attributes point into the snapshot files by relative path (``snap_00012.h5:/rho``). Geometry: ``XYZ``
in 3D, ``XY`` in 2D (the reader sets z = 0), and in 1D ``X_Y_Z`` with y and z made as ``0 * x`` by XDMF
Function items. Every per-particle scalar dataset (rho, e, p, m, sml, soundspeed, material_type,
damage_total, ...) becomes a Scalar attribute; the velocity a Vector attribute in 3D, and its
components ``v_x``, ``v_y`` (HyperSlab items) in 1D and 2D; in 3D ``deviatoric_stress`` a Tensor.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

from taisph.errors import RunDirError
from taisph.io.atomic import atomic_write_text
from taisph.io.snapshots import SNAPSHOT_DIR, list_snapshots

XDMF_NAME = "run.xdmf"
_COMPONENTS = "xyz"


def _number_type(dtype: np.dtype) -> tuple[str, str]:
    kind = {"f": "Float", "i": "Int", "u": "UInt", "b": "UChar"}.get(dtype.kind)
    if kind is None:
        raise ValueError(f"dtype {dtype} has no XDMF number type")
    return kind, str(dtype.itemsize)


def _hdf_item(parent: ET.Element, file: str, name: str, shape: tuple[int, ...],
              dtype: np.dtype) -> ET.Element:
    number, precision = _number_type(dtype)
    item = ET.SubElement(
        parent, "DataItem", Dimensions=" ".join(map(str, shape)), NumberType=number,
        Precision=precision, Format="HDF",
    )
    item.text = f"{file}:/{name}"
    return item


def _component_item(parent: ET.Element, file: str, name: str, shape: tuple[int, int], dtype: np.dtype,
                    k: int) -> ET.Element:
    """Column k of an (N, d) dataset, as a HyperSlab item of dimensions (N, 1)."""
    n, d = shape
    slab = ET.SubElement(parent, "DataItem", ItemType="HyperSlab", Dimensions=f"{n} 1")
    select = ET.SubElement(slab, "DataItem", Dimensions="3 2", NumberType="Int", Format="XML")
    select.text = f"0 {k} 1 1 {n} 1"  # start, stride, count per axis
    _hdf_item(slab, file, name, shape, dtype)
    return slab


def _zero_like(parent: ET.Element, file: str, shape: tuple[int, ...], dtype: np.dtype) -> None:
    func = ET.SubElement(parent, "DataItem", ItemType="Function", Function="0 * $0", Dimensions=str(shape[0]))
    _hdf_item(func, file, "x", shape, dtype)


def _grid(collection: ET.Element, snap: Path) -> None:
    try:
        with h5py.File(snap, "r") as f:
            if "x" not in f:
                raise RunDirError(f"snapshot {snap} has no dataset 'x'; cannot index it in XDMF")
            info = {name: (ds.shape, ds.dtype) for name, ds in f.items() if isinstance(ds, h5py.Dataset)}
            if "time" in f.attrs:
                time = float(f.attrs["time"])
            elif "time" in f:
                time = float(f["time"][()])
            else:
                time = 0.0
    except (OSError, KeyError, ValueError) as exc:
        raise RunDirError(f"snapshot {snap} cannot be read (damaged or not HDF5): {exc}; "
                          "'taisph run --resume' moves damaged snapshots to snapshots/damaged/") from None
    file = snap.name
    x_shape, x_dtype = info["x"]
    n = x_shape[0]
    dim = 1 if len(x_shape) == 1 else x_shape[1]

    grid = ET.SubElement(collection, "Grid", Name=snap.stem, GridType="Uniform")
    ET.SubElement(grid, "Time", Value=repr(time))
    ET.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n), NodesPerElement="1")
    if dim == 3:
        geometry = ET.SubElement(grid, "Geometry", GeometryType="XYZ")
        _hdf_item(geometry, file, "x", x_shape, x_dtype)
    elif dim == 2:
        geometry = ET.SubElement(grid, "Geometry", GeometryType="XY")
        _hdf_item(geometry, file, "x", x_shape, x_dtype)
    else:
        geometry = ET.SubElement(grid, "Geometry", GeometryType="X_Y_Z")
        _hdf_item(geometry, file, "x", x_shape, x_dtype)  # (N,) or (N, 1): N values either way
        _zero_like(geometry, file, x_shape, x_dtype)
        _zero_like(geometry, file, x_shape, x_dtype)

    for name, (shape, dtype) in info.items():
        if name == "x" or dtype.kind not in "fiub":
            continue
        if shape == (n,):
            attr = ET.SubElement(grid, "Attribute", Name=name, AttributeType="Scalar", Center="Node")
            _hdf_item(attr, file, name, shape, dtype)
        elif len(shape) == 2 and shape[0] == n and shape[1] == 3 and dim == 3:
            attr = ET.SubElement(grid, "Attribute", Name=name, AttributeType="Vector", Center="Node")
            _hdf_item(attr, file, name, shape, dtype)
        elif len(shape) == 2 and shape[0] == n and shape[1] == dim:
            for k in range(dim):
                attr = ET.SubElement(grid, "Attribute", Name=f"{name}_{_COMPONENTS[k]}",
                                     AttributeType="Scalar", Center="Node")
                _component_item(attr, file, name, shape, dtype, k)
        elif shape == (n, 3, 3) and dim == 3:
            attr = ET.SubElement(grid, "Attribute", Name=name, AttributeType="Tensor", Center="Node")
            _hdf_item(attr, file, name, shape, dtype)


def build_xdmf(snapshots: list[Path]) -> ET.Element:
    """The XDMF tree (root element ``Xdmf``) of a temporal collection over ``snapshots``."""
    root = ET.Element("Xdmf", Version="3.0", attrib={"xmlns:xi": "http://www.w3.org/2001/XInclude"})
    domain = ET.SubElement(root, "Domain")
    collection = ET.SubElement(domain, "Grid", Name="particles", GridType="Collection",
                               CollectionType="Temporal")
    for snap in snapshots:
        _grid(collection, snap)
    return root


def write_xdmf(run_dir: Path | str) -> Path:
    """Write (atomically) ``run_dir/snapshots/run.xdmf`` over all snapshots and return its path.

    Raises :class:`RunDirError` if the run directory is missing or holds no snapshots.
    """
    run_dir = Path(run_dir)
    snaps = list_snapshots(run_dir)
    if not snaps:
        raise RunDirError(f"run directory {run_dir} holds no snapshots")
    root = build_xdmf(snaps)
    ET.indent(root)
    text = '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
    path = run_dir / SNAPSHOT_DIR / XDMF_NAME
    atomic_write_text(path, text)
    return path
