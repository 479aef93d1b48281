r"""Tabulated equation of state p(ρ, u): a table on a (ρ, u) grid, interpolated bilinearly.

This is how tables from ANEOS, SESAME or any other EOS code enter a run: convert them to the (ρ, u)
grid that SPH needs (density and specific internal energy are what the particles carry) and store them
in an HDF5 file with the datasets

* ``rho`` (n_ρ,)  strictly increasing densities, kg/m³ (any spacing: uniform, logarithmic, ...)
* ``u``   (n_u,)  strictly increasing specific internal energies, J/kg
* ``p``   (n_ρ, n_u) pressure p(ρ_i, u_j), Pa
* ``cs``  (n_ρ, n_u) sound speed, m/s (optional)

and any attributes (``source``, ``material`` ...) for the provenance.  :func:`write_table` writes one,
:func:`resample_rho_T` converts a (ρ, T) table (ANEOS, SESAME) to the (ρ, u) grid, and
:func:`taisph.materials.evaluate.tabulate_material` tabulates an analytic EOS of the library (to check a
converted table).

**Interpolation.**  In the cell ρ_i ≤ ρ ≤ ρ_{i+1}, u_j ≤ u ≤ u_{j+1}, with t = (ρ − ρ_i)/Δρ_i and
s = (u − u_j)/Δu_j,

    p = (1−t)(1−s) p_{i,j} + t(1−s) p_{i+1,j} + (1−t)s p_{i,j+1} + ts p_{i+1,j+1},
    ∂p/∂ρ|_u = [(1−s)(p_{i+1,j} − p_{i,j}) + s(p_{i+1,j+1} − p_{i,j+1})] / Δρ_i,
    ∂p/∂u|_ρ = [(1−t)(p_{i,j+1} − p_{i,j}) + t(p_{i+1,j+1} − p_{i+1,j})] / Δu_j

(the exact partials of the interpolant, so the porosity model and the sound speed see one consistent
surface).  The interpolant is exact for any p that is bilinear in (ρ, u), e.g. the ideal gas
p = (γ − 1)ρu on any grid; for a smooth p its error is O(Δρ², Δu²).  The sound speed is the interpolated
``cs`` where the table has one, else c² = ∂p/∂ρ + (p/ρ²) ∂p/∂u of the interpolant (floored by the
material's ``cs_min`` like every EOS).

**Outside the table** the edge cells are continued: below the lowest ρ or u the value of the edge is
kept (t or s clamped to 0: p is continuous and constant in that direction), above the highest the edge
cell's bilinear form is extended linearly (so compression beyond the table stays stiff).  ``cs`` is
never extrapolated (t, s clamped to [0, 1]).  Make the table cover the states a run reaches.

**In the kernels** a material's table lives in its own row of the parameter table ``mp``, after the
scalar parameters: ``mp[mid, TAB_START + k]`` holds n_ρ, n_u, has_cs, the spacing kind and step of each
axis (uniform and logarithmic axes are looked up in O(1), others by bisection), then ρ, u, p (row-major,
ρ index first) and cs.  Rows of non-tabulated materials are padded with zeros.  No kernel signature changes, and
the table travels wherever ``mp`` goes (CPU or GPU).
"""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import hashlib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import taichi as ti

from taisph.errors import ConfigError
from taisph.sph.params import TAB_START

_HEADER = 7  # n_rho, n_u, has_cs, rho spacing kind, rho step, u spacing kind, u step
SPACING_GENERAL = 0   # any increasing axis: bisection
SPACING_UNIFORM = 1   # x_k = x_0 + k Δ: index from (x − x_0)/Δ
SPACING_LOG = 2       # x_k = x_0 e^{k Δ}: index from ln(x/x_0)/Δ


def axis_spacing(axis: np.ndarray) -> tuple[int, float]:
    """(kind, step) of an axis: uniform or logarithmic (to 1e-9 of the step) gets an O(1) cell lookup."""
    d = np.diff(axis)
    if np.all(np.abs(d - d.mean()) <= 1e-9 * abs(d.mean())):
        return SPACING_UNIFORM, float(d.mean())
    if axis[0] > 0:
        dl = np.diff(np.log(axis))
        if np.all(np.abs(dl - dl.mean()) <= 1e-9 * abs(dl.mean())):
            return SPACING_LOG, float(dl.mean())
    return SPACING_GENERAL, 0.0


@dataclass(frozen=True)
class EosTable:
    """A (ρ, u) table as read from ``path``; arrays are float64."""

    path: str
    rho: np.ndarray
    u: np.ndarray
    p: np.ndarray
    cs: np.ndarray | None
    sha256: str

    def packed(self) -> np.ndarray:
        """The row segment the kernels read (see the module docstring)."""
        header = [self.rho.size, self.u.size, 0.0 if self.cs is None else 1.0, *axis_spacing(self.rho),
                  *axis_spacing(self.u)]
        parts = [np.array(header, dtype=np.float64), self.rho, self.u, self.p.ravel()]
        if self.cs is not None:
            parts.append(self.cs.ravel())
        return np.concatenate(parts).astype(np.float64)

    def bulk_modulus_at(self, rho: float, u: float) -> float:
        """ρ (∂p/∂ρ)_u of the interpolant at (ρ, u), on the Python side (the material's default K)."""
        return float(rho * _bilinear_np(self, rho, u)[1])


def _bilinear_np(tab: EosTable, rho: float, u: float) -> tuple[float, float, float]:
    i = int(np.clip(np.searchsorted(tab.rho, rho, side="right") - 1, 0, tab.rho.size - 2))
    j = int(np.clip(np.searchsorted(tab.u, u, side="right") - 1, 0, tab.u.size - 2))
    dr, du = tab.rho[i + 1] - tab.rho[i], tab.u[j + 1] - tab.u[j]
    t = max((rho - tab.rho[i]) / dr, 0.0)
    s = max((u - tab.u[j]) / du, 0.0)
    p00, p10, p01, p11 = tab.p[i, j], tab.p[i + 1, j], tab.p[i, j + 1], tab.p[i + 1, j + 1]
    p = (1 - t) * (1 - s) * p00 + t * (1 - s) * p10 + (1 - t) * s * p01 + t * s * p11
    dpdr = ((1 - s) * (p10 - p00) + s * (p11 - p01)) / dr if rho >= tab.rho[0] else 0.0
    dpdu = ((1 - t) * (p01 - p00) + t * (p11 - p10)) / du if u >= tab.u[0] else 0.0
    return p, dpdr, dpdu


#: the magnitude no table value may exceed and the smallest axis step (SI): the loader's and the kernels'
#: slopes (Δp/Δρ times ρ₀ for the bulk modulus) stay finite in float64; real tables stay far inside
#: (ANEOS/SESAME: ρ < 1e6 kg/m³, u < 1e13 J/kg, p < 1e16 Pa)
TABLE_MAGNITUDE = 1e50


def read_table(path: str | Path, key: str = "eos_table", source: str | None = None) -> EosTable:
    """Read and check an EOS table file; errors name the scenario/material ``source``, ``key`` and path."""
    path = Path(path).expanduser().resolve()
    st = path.stat() if path.is_file() else None
    # the inode too: an atomic rewrite (a new file renamed over the old) within the file system's time
    # resolution and at the same size would otherwise keep the stamp, and the old table would be read
    stamp = (st.st_ino, st.st_mtime_ns, st.st_size) if st is not None else None
    return _read_cached(str(path), stamp, key, source)


@cache
def _read_cached(path: str, stamp: tuple[int, int, int] | None, key: str, source: str | None) -> EosTable:
    """Read once per file version (``stamp`` = inode, modification time and size)."""
    import h5py

    def err(reason: str) -> ConfigError:
        return ConfigError(source, key, path, reason)

    p = Path(path)
    if not p.is_file():
        raise err("no such table file")
    try:
        with h5py.File(p, "r") as f:
            missing = [d for d in ("rho", "u", "p") if not isinstance(f.get(d), h5py.Dataset)]
            if missing:
                raise err(f"table lacks dataset(s) {', '.join(missing)} (needs rho, u, p; cs optional)")
            if "cs" in f and not isinstance(f["cs"], h5py.Dataset):
                raise err("table's cs is not a dataset")

            def real(name: str) -> np.ndarray:
                raw = np.asarray(f[name][()])
                if raw.dtype.kind not in "iuf":
                    raise err(f"dataset {name} holds {raw.dtype} values, not real numbers")
                return raw.astype(np.float64)

            rho, u, pres = real("rho"), real("u"), real("p")
            cs = real("cs") if "cs" in f else None
    except OSError as exc:
        raise err(f"not a readable HDF5 file ({exc})") from None
    for name, axis in (("rho", rho), ("u", u)):
        if axis.ndim != 1 or axis.size < 2:
            raise err(f"dataset {name} must be 1-D with at least 2 values, has shape {axis.shape}")
        if not np.all(np.isfinite(axis)) or not np.all(np.diff(axis) > 0):
            raise err(f"dataset {name} must be finite and strictly increasing")
        if np.abs(axis).max() > TABLE_MAGNITUDE or np.diff(axis).min() < 1 / TABLE_MAGNITUDE:
            raise err(f"dataset {name} must lie within ±{TABLE_MAGNITUDE:g} with steps >= {1 / TABLE_MAGNITUDE:g}")
    if rho[0] < 0:
        raise err(f"dataset rho starts at {rho[0]}: densities must be >= 0")
    for name, arr in (("p", pres), ("cs", cs)):
        if arr is None:
            continue
        if arr.shape != (rho.size, u.size):
            raise err(f"dataset {name} has shape {arr.shape}, expected (len(rho), len(u)) = "
                      f"({rho.size}, {u.size})")
        for bad, what in ((~np.isfinite(arr), "is not finite"),
                          (~(np.abs(arr) <= TABLE_MAGNITUDE), f"is beyond ±{TABLE_MAGNITUDE:g}")):
            if bad.any():
                i, j = np.argwhere(bad)[0]
                raise err(f"dataset {name} {what} at rho = {rho[i]:.6g}, u = {u[j]:.6g}")
    if cs is not None and np.any(cs < 0):
        raise err("dataset cs has negative sound speeds")
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    return EosTable(path, rho, u, pres, cs, digest)


def write_table(path: str | Path, rho: np.ndarray, u: np.ndarray, p: np.ndarray,
                cs: np.ndarray | None = None, **attrs: str | float) -> Path:
    """Write a table file (the format of the module docstring); ``attrs`` become HDF5 attributes.

    Written in place by HDF5; taisph's own tables go through :func:`taisph.io.hdf5.write_file` and
    :func:`fill_table` (atomic, and a full disk is one ``OSError``)."""
    import h5py

    path = Path(path)
    with h5py.File(path, "w") as f:
        fill_table(f, rho, u, p, cs, **attrs)
    _read_cached.cache_clear()   # rewritten in place: the same inode, maybe the same time and size
    return path


def fill_table(f, rho: np.ndarray, u: np.ndarray, p: np.ndarray, cs: np.ndarray | None = None,
               **attrs: str | float) -> None:
    """Fill the open, empty HDF5 file ``f`` with a table (the format of the module docstring)."""
    f["rho"] = np.asarray(rho, dtype=np.float64)
    f["u"] = np.asarray(u, dtype=np.float64)
    f["p"] = np.asarray(p, dtype=np.float64)
    if cs is not None:
        f["cs"] = np.asarray(cs, dtype=np.float64)
    for k, v in attrs.items():
        f.attrs[k] = v


def resample_rho_T(rho: np.ndarray, T: np.ndarray, p: np.ndarray, u: np.ndarray, u_axis: np.ndarray,
                   cs: np.ndarray | None = None, *, outside: str = "error",
                   nonmonotone: str = "error") -> tuple[np.ndarray, np.ndarray | None]:
    """Resample a table on a (ρ, T) grid, as ANEOS and SESAME give them, onto the (ρ, u) grid SPH needs.

    ``p``, ``u`` (and ``cs``) have shape (len(rho), len(T)); along each density row the specific energy
    u(ρ, T) must increase with T (ANEOS/SESAME tables do, c_v > 0), and p(ρ, u) and cs(ρ, u) are then
    interpolated linearly in u at ``u_axis``.  Energies outside a row's range [u(ρ, T_min), u(ρ, T_max)]
    are a ValueError naming the density (choose ``u_axis`` within every row, or extend the source
    table), or with ``outside="extend"`` are continued: below the cold curve u(ρ, T_min) with the
    cold-curve value (clamped), above u(ρ, T_max) linearly with the slope of the row's hottest segment
    (for p a constant Grüneisen parameter Γ = (1/ρ) ∂p/∂u; ``cs`` is clamped).  A row whose u(T) does
    not strictly increase is a ValueError, or with ``nonmonotone="drop"`` the nodes that do not raise
    u above every colder node of the row are left out (real tables have flat or slightly decreasing
    u(T) at their lowest temperatures and across phase boundaries).  Returns (p, cs) on rho × u_axis
    for :func:`write_table`.
    """
    if outside not in ("error", "extend") or nonmonotone not in ("error", "drop"):
        raise ValueError(f"outside = {outside!r} (error|extend), nonmonotone = {nonmonotone!r} (error|drop)")
    rho, T, u_axis = (np.asarray(a, dtype=np.float64) for a in (rho, T, u_axis))
    p, u = np.asarray(p, dtype=np.float64), np.asarray(u, dtype=np.float64)
    shape = (rho.size, T.size)
    for name, arr in (("p", p), ("u", u), ("cs", cs)):
        if arr is not None and np.shape(arr) != shape:
            raise ValueError(f"{name} has shape {np.shape(arr)}, expected (len(rho), len(T)) = {shape}")
    p_out = np.empty((rho.size, u_axis.size))
    cs_out = None if cs is None else np.empty_like(p_out)
    for i in range(rho.size):
        keep = increasing_nodes(u[i]) if nonmonotone == "drop" else slice(None)
        row = u[i][keep]
        if not np.all(np.diff(row) > 0):
            raise ValueError(f"u(rho = {rho[i]:.6g}, T) does not increase with T: cannot map T to u")
        if outside == "error" and (u_axis[0] < row[0] or u_axis[-1] > row[-1]):
            raise ValueError(f"at rho = {rho[i]:.6g} the table covers u in [{row[0]:.6g}, {row[-1]:.6g}], "
                             f"not the requested [{u_axis[0]:.6g}, {u_axis[-1]:.6g}]")
        p_row = p[i][keep]
        p_out[i] = np.interp(u_axis, row, p_row)
        hot = u_axis > row[-1]
        if np.any(hot) and row.size > 1:
            slope = (p_row[-1] - p_row[-2]) / (row[-1] - row[-2])
            p_out[i, hot] = p_row[-1] + slope * (u_axis[hot] - row[-1])
        if cs_out is not None:
            cs_out[i] = np.interp(u_axis, row, np.asarray(cs, dtype=np.float64)[i][keep])
    return p_out, cs_out


def increasing_nodes(row: np.ndarray) -> np.ndarray:
    """Mask of the nodes of ``row`` that exceed every earlier node (a strictly increasing subsequence
    that keeps the first node)."""
    row = np.asarray(row, dtype=np.float64)
    prev_max = np.concatenate([[-np.inf], np.maximum.accumulate(row)[:-1]])
    return row > prev_max


@ti.func
def _find_cell(mp: ti.template(), mid, base, n, x, kind, step):
    """Index i in [0, n − 2] of the cell with axis[i] ≤ x < axis[i+1] (axis at mp[mid, base + k]),
    clamped at the ends: computed directly for a uniform or logarithmic axis (and corrected by one for
    round-off), by bisection for any other increasing axis."""
    lo = 0
    k = kind
    if k == SPACING_UNIFORM or (k == SPACING_LOG and x > 0.0):
        q = 0.0
        if k == SPACING_UNIFORM:
            q = (x - mp[mid, base]) / step
        else:
            q = ti.log(x / mp[mid, base]) / step
        lo = ti.cast(ti.min(ti.max(ti.floor(q), 0.0), ti.cast(n - 2, float)), ti.i32)
        if lo < n - 2 and mp[mid, base + lo + 1] <= x:
            lo += 1
        if lo > 0 and mp[mid, base + lo] > x:
            lo -= 1
    elif k == SPACING_GENERAL:
        hi = n - 1
        while hi - lo > 1:
            mid_k = (lo + hi) // 2
            if mp[mid, base + mid_k] <= x:
                lo = mid_k
            else:
                hi = mid_k
    return lo


@ti.func
def _cells(rho, u, mid, mp: ti.template()):
    """(i, j, n_u, b_rho, b_u) for the table of material ``mid``: the cell of (ρ, u) and the offsets."""
    n_rho = ti.cast(mp[mid, TAB_START] + 0.5, ti.i32)
    n_u = ti.cast(mp[mid, TAB_START + 1] + 0.5, ti.i32)
    b_rho = TAB_START + _HEADER
    b_u = b_rho + n_rho
    i = _find_cell(mp, mid, b_rho, n_rho, rho, ti.cast(mp[mid, TAB_START + 3] + 0.5, ti.i32),
                   mp[mid, TAB_START + 4])
    j = _find_cell(mp, mid, b_u, n_u, u, ti.cast(mp[mid, TAB_START + 5] + 0.5, ti.i32), mp[mid, TAB_START + 6])
    return ti.Vector([i, j, n_rho, n_u, b_rho, b_u], dt=ti.i32)


@ti.func
def _weights(rho, u, mid, mp: ti.template(), clamp_high: ti.template()):
    """The cell of (ρ, u) shared by p and cs: (ti.Vector([t, s, Δρ, Δu]), offset i·n_u + j of its (i, j)
    node inside a value block, the :func:`_cells` vector).  t, s ≥ 0 (constant below the table), and ≤ 1
    too with ``clamp_high`` (no extrapolation above it)."""
    c = _cells(rho, u, mid, mp)
    i, j, n_u, b_rho, b_u = c[0], c[1], c[3], c[4], c[5]
    r0 = mp[mid, b_rho + i]
    dr = mp[mid, b_rho + i + 1] - r0
    u0 = mp[mid, b_u + j]
    du = mp[mid, b_u + j + 1] - u0
    t = ti.max((rho - r0) / dr, 0.0)
    s = ti.max((u - u0) / du, 0.0)
    if ti.static(clamp_high):
        t = ti.min(t, 1.0)
        s = ti.min(s, 1.0)
    return ti.Vector([t, s, dr, du]), i * n_u + j, c


@ti.func
def tabulated_derivatives(rho, u, mid, mp: ti.template()):
    """ti.Vector([p, ∂p/∂ρ|_u, ∂p/∂u|_ρ]) of the bilinear interpolant of material ``mid``'s table
    (formulas and the continuation outside the table: module docstring)."""
    w, node, c = _weights(rho, u, mid, mp, False)
    t, s, dr, du = w[0], w[1], w[2], w[3]
    n_u, b_rho, b_u = c[3], c[4], c[5]
    k = b_u + n_u + node          # the p block follows the u axis
    p00 = mp[mid, k]
    p01 = mp[mid, k + 1]
    p10 = mp[mid, k + n_u]
    p11 = mp[mid, k + n_u + 1]
    p = (1.0 - t) * (1.0 - s) * p00 + t * (1.0 - s) * p10 + (1.0 - t) * s * p01 + t * s * p11
    dpdr = 0.0
    if rho >= mp[mid, b_rho]:
        dpdr = ((1.0 - s) * (p10 - p00) + s * (p11 - p01)) / dr
    dpdu = 0.0
    if u >= mp[mid, b_u]:
        dpdu = ((1.0 - t) * (p01 - p00) + t * (p11 - p10)) / du
    return ti.Vector([p, dpdr, dpdu])


@ti.func
def tabulated_has_cs(mid, mp: ti.template()):
    return mp[mid, TAB_START + 2] > 0.5


@ti.func
def tabulated_soundspeed(rho, u, mid, mp: ti.template()):
    """Bilinear interpolation of the table's ``cs`` (t, s clamped to [0, 1]: no extrapolation)."""
    w, node, c = _weights(rho, u, mid, mp, True)
    t, s = w[0], w[1]
    n_rho, n_u, b_u = c[2], c[3], c[5]
    k = b_u + n_u + n_rho * n_u + node   # the cs block follows the p block
    return ((1.0 - t) * (1.0 - s) * mp[mid, k] + t * (1.0 - s) * mp[mid, k + n_u]
            + (1.0 - t) * s * mp[mid, k + 1] + t * s * mp[mid, k + n_u + 1])
