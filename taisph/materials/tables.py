"""Real EOS tables: the (ρ, T) tables WoMa ships (ANEOS, SESAME, AQUA), converted once to taisph's (ρ, u)
table format (:mod:`taisph.sph.eos_table`) and cached.

A library material says ``eos = "tabulated"`` and ``eos_source = "woma:ANEOS_forsterite_S19.txt"`` (or a
path to any table in the same layout); :func:`cached_table` returns the converted HDF5 file, building it
on first use in the cache directory (``$TAISPH_CACHE``, else ``~/.cache/taisph``, sub-directory
``eos/``).  The cached file records the SHA-256 of its source and the converter version, and is rebuilt
when either changes.  A ``.sha256`` file beside it holds the SHA-256 of the cached file itself, checked
before HDF5 opens it: a cache damaged on disk is rebuilt, not read with wrong numbers or a crash inside
HDF5 (the cached file's own bytes stay those of earlier versions, which a run's checkpoint records).

WoMa (Ruiz-Bonilla et al. 2021, MNRAS 500, 2861; GPLv3+) is an optional extra (``pip install
"taisph[planets]"``): its data files are located without importing it; without it a material that needs
one raises :class:`taisph.errors.ExtraMissingError`, one line.

**Source layout** (WoMa's "SESAME-style" text files): 12 comment lines, a version date, ``n_rho n_T``,
the density axis (kg/m³), the temperature axis (K), then n_rho × n_T lines ``u p c s`` (J/kg, Pa, m/s,
J/K/kg) with the density index running fastest.

**Conversion** (:func:`convert`).  Rows with ρ < ``rho_min`` (default 10⁻² kg/m³) are dropped (below
the table the kernels keep the edge row's pressure).  The energy axis is u_k = u_lo + δ_k with δ
logarithmically spaced from 10 J/kg to u_max − u_lo (``n_u`` = 512 nodes; u_lo, u_max the extremes of
the kept rows), i.e. ≈ 4.7 % steps in u − u_lo, dense where condensed matter lives (10⁴–10⁸ J/kg).  Each
density row is mapped with :func:`taisph.sph.eos_table.resample_rho_T` (``nonmonotone="drop"``,
``outside="extend"``): p, T (and c) are interpolated linearly in u along the row.  The density axis is
the source's own (ρ nodes are exact).

**Pitfalls of real tables, and what taisph does**

* *u(T) not monotone.*  ANEOS and SESAME rows have flat u(T) at their lowest temperatures (a floor of
  10⁻⁴ J/kg in the ANEOS files) and small dips across phase boundaries; a node that does not raise u
  above every colder node of its row is left out (their number is the ``dropped_nodes`` attribute).
  The converted T(ρ, u) is then strictly increasing in u on every row (tested).
* *States below the cold curve.*  Energies u < u(ρ, T_min) do not exist in the source; they get the
  cold-curve pressure p(ρ, T_min) (clamped; a linear continuation would use the steep low-T slope of
  ANEOS, c_v → 0, and explode).  So in the one (ρ, u) cell that straddles a row's cold curve the
  interpolant mixes in that clamped value: the largest errors of the conversion sit there and at
  phase boundaries.  Energies above u(ρ, T_max) continue p linearly (constant Grüneisen Γ).
* *Negative pressures.*  The SESAME tables hold tension (p < 0) in the cold expanded region; the ANEOS
  files WoMa ships are already floored at p ≥ 10⁻²¹ Pa.  The table keeps what the source says; the
  material's ``p_min`` decides what a run sees (0 for the strengthless library table materials: no
  tension, as in SWIFT's planetary EOS; a solid with strength keeps the tension and the damage model
  limits it).  A strengthless fluid under tension is the tensile instability that clumps SPH particles.
* *c_s → 0* in the vapour dome and at low density (ANEOS gives c down to 10⁻¹² m/s).  Every EOS's
  sound speed is floored at the material's ``cs_min`` (default 10⁻³ √(K/ρ₀)); a low c lengthens the
  Courant step, so the time step of an impact is set by the hot condensed material, not by the dome.
  Where a source gives c ≤ 0 at any kept node (the SESAME files leave c = 0 in parts), no ``cs``
  dataset is written and the kernels use the thermodynamic c² = ∂p/∂ρ|_u + (p/ρ²) ∂p/∂u|_ρ of the
  interpolant (floored).
* *Vapour dome.*  Inside the dome ANEOS p(ρ) at fixed T is flat (the Maxwell construction), so
  ∂p/∂ρ|_u ≈ 0 and a particle there feels almost no pressure gradient: expanding material condenses in
  clumps whose size is the resolution; nothing in the conversion changes that.

**Resampling quality** (:func:`resampling_errors`): at the source nodes (ρ_i, T_j) the converted table
is evaluated at (ρ_i, u_ij) and compared with p_ij, c_ij; off-grid at the centres of the source cells,
against the source's bilinear interpolant in (ρ, T) of u, p and c.  The error is |Δp| / max(|p|, p_ref)
with p_ref = 10⁵ Pa (1 bar: below it the absolute error is what matters), over the nodes where the state
is condensed or hot (p ≥ 10⁵ Pa or T ≥ 10³ K).  Measured (converter version 1; median / 95th percentile):

=========================  =================  =================  =================
table                      p at nodes         p off-grid         c at nodes
=========================  =================  =================  =================
ANEOS_forsterite_S19       1.1e-5 / 3.9e-3    1.1e-5 / 4.1e-3    1.6e-5 / 3.0e-2
ANEOS_iron_S20             7.7e-6 / 1.9e-3    6.8e-6 / 3.1e-3    7.2e-6 / 4.9e-3
ANEOS_Fe85Si15_S20         2.0e-5 / 2.7e-3    1.6e-5 / 3.5e-3    1.2e-5 / 3.4e-3
AQUA_H20                   1.3e-4 / 4.3e-3    9.7e-5 / 6.2e-3    9.0e-5 / 2.8e-3
SESAME_basalt_7530         1.8e-4 / 8.2e-3    1.6e-3 / 5.8e-2    (no c: thermodynamic)
SESAME_iron_2140           5.9e-4 / 1.7e-2    2.5e-4 / 5.1e-2    < 1e-15 (c constant)
SESAME_water_7154          9.1e-5 / 5.0e-3    9.5e-4 / 4.4e-2    (no c: thermodynamic)
=========================  =================  =================  =================

The maxima are large (up to 10⁴ relative at a few nodes) and sit in the cells that straddle the cold
curve and at phase boundaries, where p jumps between neighbouring nodes.  The coarse SESAME grids
(37 temperatures) are what limits their off-grid error.

**Time step.**  In forsterite_aneos expanded below ≈ 2000 kg/m³ at u ≤ 3 MJ/kg (the vapour dome and
the cold expanded states, whose pressures the ANEOS files floor at ≈ 0) c sits at the floor
``cs_min`` = 5.8 m/s; condensed material has c = 5.9–11.6 km/s (3220–5000 kg/m³, 0.1–30 MJ/kg) and
hot vapour 0.3–2 km/s.  The Courant step is therefore set by the compressed cores, never by the dome
(a floored c lengthens the step of those particles), and the time-step control of
:mod:`taisph.integrate.timestep` keeps the material's K = ρ₀c₀² as a scale where c is floored.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from importlib import util as importlib_util
from pathlib import Path

import h5py
import numpy as np

from taisph import caches
from taisph.errors import ConfigError, ExtraMissingError
from taisph.io import hdf5
from taisph.io.atomic import atomic_write_text
from taisph.io.digest import file_sha256
from taisph.sph.eos_table import fill_table, increasing_nodes, read_table, resample_rho_T

CONVERTER_VERSION = "1"
WOMA_PREFIX = "woma:"
INSTALL_HINT = 'pip install "taisph[planets]" (WoMa, GPLv3+)'

# WoMa data file -> (WoMa material name, citation of the table)
WOMA_TABLES: dict[str, tuple[str, str]] = {
    "ANEOS_forsterite_S19.txt": ("ANEOS_forsterite", "Stewart, S. T. et al. 2019, ANEOS forsterite "
                                 "(Forsterite-ANEOS-SLVTv1.0G1), doi:10.5281/zenodo.3478631"),
    "ANEOS_iron_S20.txt": ("ANEOS_iron", "Stewart, S. T. 2020, ANEOS iron (Fe-ANEOS-SLVTv0.2G1), "
                           "doi:10.5281/zenodo.3866507"),
    "ANEOS_Fe85Si15_S20.txt": ("ANEOS_Fe85Si15", "Stewart, S. T. 2020, ANEOS Fe85Si15 "
                               "(Fe85Si15-ANEOS-SLVTv0.2G1), doi:10.5281/zenodo.3866550"),
    "SESAME_basalt_7530.txt": ("SESAME_basalt", "SESAME table 7530 (basalt), Los Alamos National "
                               "Laboratory (Lyon & Johnson 1992, LA-UR-92-3407)"),
    "SESAME_iron_2140.txt": ("SESAME_iron", "SESAME table 2140 (iron), Los Alamos National Laboratory "
                             "(Lyon & Johnson 1992, LA-UR-92-3407)"),
    "SESAME_water_7154.txt": ("SESAME_water", "SESAME table 7154 (water), Los Alamos National "
                              "Laboratory (Lyon & Johnson 1992, LA-UR-92-3407)"),
    "AQUA_H20.txt": ("AQUA", "Haldemann, J. et al. 2020, A&A 643, A105 (AQUA water EOS)"),
}


@dataclass(frozen=True)
class SourceTable:
    """A (ρ, T) table as read from a SESAME-style file: arrays (n_ρ,), (n_T,) and (n_ρ, n_T)."""

    path: str
    rho: np.ndarray
    T: np.ndarray
    u: np.ndarray
    p: np.ndarray
    c: np.ndarray
    s: np.ndarray
    sha256: str


def cache_root() -> Path:
    """taisph's cache: ``$TAISPH_CACHE`` or ``~/.cache/taisph``."""
    base = os.environ.get("TAISPH_CACHE")
    return Path(base).expanduser() if base else Path.home() / ".cache" / "taisph"


def cache_dir() -> Path:
    """Where converted tables live: the sub-directory ``eos`` of :func:`cache_root`."""
    return cache_root() / "eos"


def woma_data_dir(needed_by: str = "") -> Path:
    """WoMa's ``data`` directory, found without importing WoMa (which compiles numba code on import)."""
    try:
        spec = importlib_util.find_spec("woma")
    except (ImportError, ValueError):   # ValueError: sys.modules["woma"] is None (hidden)
        spec = None
    if spec is None or not spec.submodule_search_locations:
        who = f"{needed_by} needs WoMa" if needed_by else "WoMa is needed"
        raise ExtraMissingError(f"{who}, which is not installed: {INSTALL_HINT}")
    return Path(next(iter(spec.submodule_search_locations))) / "data"


def resolve_source(source: str, needed_by: str = "", base: Path | None = None) -> Path:
    """The file of an ``eos_source``: ``woma:NAME`` (a file WoMa ships) or a path (relative to ``base``)."""
    if source.startswith(WOMA_PREFIX):
        name = source[len(WOMA_PREFIX):]
        path = woma_data_dir(needed_by) / name
    else:
        path = (base or Path.cwd()) / Path(source).expanduser()
    if not path.is_file():
        raise ConfigError(None, f"materials.{needed_by}.eos_source" if needed_by else "eos_source", source,
                          f"no such table file ({path})")
    return path.resolve()


def read_sesame_style(path: str | Path) -> SourceTable:
    """Read a WoMa SESAME-style (ρ, T) table (layout in the module docstring)."""
    path = Path(path)
    with open(path) as f:
        head = [f.readline() for _ in range(16)]
    try:
        n_rho, n_T = (int(v) for v in head[13].split())
        rho = np.array(head[14].split(), dtype=np.float64)
        T = np.array(head[15].split(), dtype=np.float64)
        data = np.loadtxt(path, skiprows=16, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise ConfigError(None, "eos_source", str(path), f"not a SESAME-style table ({exc})") from None
    if rho.size != n_rho or T.size != n_T or data.shape != (n_rho * n_T, 4):
        raise ConfigError(None, "eos_source", str(path),
                          f"header says {n_rho} x {n_T} nodes, file has axes {rho.size}, {T.size} and "
                          f"{data.shape[0]} rows of {data.shape[1] if data.ndim == 2 else 0} columns")
    u, p, c, s = (data[:, k].reshape(n_T, n_rho).T.copy() for k in range(4))
    return SourceTable(str(path), rho, T, u, p, c, s, file_sha256(path))


@dataclass(frozen=True)
class Converted:
    """A converted (ρ, u) table: what :func:`taisph.sph.eos_table.write_table` writes."""

    rho: np.ndarray
    u: np.ndarray
    p: np.ndarray
    cs: np.ndarray | None
    T: np.ndarray
    dropped_nodes: int


def energy_axis(u_lo: float, u_hi: float, n_u: int = 512, du_min: float = 10.0) -> np.ndarray:
    """u_lo + [0, δ_1 … δ_{n−1}] with δ logarithmic from ``du_min`` to u_hi − u_lo."""
    span = u_hi - u_lo
    if not span > du_min:
        raise ValueError(f"energy range [{u_lo:.6g}, {u_hi:.6g}] is narrower than {du_min} J/kg")
    return u_lo + np.concatenate([[0.0], np.geomspace(du_min, span, n_u - 1)])


def convert(src: SourceTable, rho_min: float = 1e-2, n_u: int = 512) -> Converted:
    """(ρ, T) → (ρ, u): see the module docstring for the grid and the handling of the pitfalls."""
    rows = np.flatnonzero(src.rho >= rho_min)
    if rows.size < 2:
        raise ValueError(f"{src.path}: fewer than 2 density rows at rho >= {rho_min}")
    rho, u, p, c = src.rho[rows], src.u[rows], src.p[rows], src.c[rows]
    u_axis = energy_axis(float(u.min()), float(u.max()), n_u)
    T = np.broadcast_to(src.T, u.shape)
    dropped = int(sum((~increasing_nodes(r)).sum() for r in u))
    with_cs = bool(np.all(c > 0))
    p_out, cs_out = resample_rho_T(rho, src.T, p, u, u_axis, c if with_cs else None,
                                   outside="extend", nonmonotone="drop")
    T_out, _ = resample_rho_T(rho, src.T, T, u, u_axis, outside="extend", nonmonotone="drop")
    return Converted(rho, u_axis, p_out, cs_out, T_out, dropped)


def _build(source: Path, out: Path, material: str, citation: str) -> None:
    src = read_sesame_style(source)
    conv = convert(src)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        with hdf5.write_file(tmp) as f:
            fill_table(f, conv.rho, conv.u, conv.p, conv.cs, source=source.name, source_path=str(source),
                       source_sha256=src.sha256, converter_version=CONVERTER_VERSION, material=material,
                       citation=citation, dropped_nodes=conv.dropped_nodes)
            f["T"] = conv.T
        atomic_write_text(_digest_path(out), file_sha256(tmp) + "\n")   # a stale digest fails: rebuilt again
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)   # a write that failed (a full disk) leaves nothing behind


def _digest_path(table: Path) -> Path:
    return table.with_name(table.name + ".sha256")


def _intact(table: Path) -> bool:
    """Whether the cached ``table`` matches the digest beside it (a cache of before the digests: True)."""
    digest = _digest_path(table)
    if not digest.is_file():
        return True
    try:
        return digest.read_text().strip() == file_sha256(table)
    except (OSError, UnicodeDecodeError):
        return False


def cached_table(source: str, material: str = "", base: Path | None = None) -> Path:
    """The converted (ρ, u) table of ``eos_source`` ``source``, built on first use, rebuilt when the
    source's SHA-256 or the converter version changed (see the module docstring)."""
    path = resolve_source(source, material, base)
    digest = file_sha256(path)
    name = path.stem
    if not source.startswith(WOMA_PREFIX):   # a user's table: one cache file per source path
        name += "-" + hashlib.sha1(str(path).encode()).hexdigest()[:8]
    out = cache_dir() / f"{name}.h5"
    if not (out.is_file() and _intact(out)):   # to be built: in a directory that can be written
        out = caches.writable_dir(out.parent, "the EOS table cache", "eos") / out.name
    if out.is_file() and _intact(out):
        try:
            with h5py.File(out, "r") as f:
                ok = (f.attrs.get("source_sha256") == digest
                      and f.attrs.get("converter_version") == CONVERTER_VERSION)
        except OSError:
            ok = False
        if ok:
            return out
    citation = WOMA_TABLES.get(path.name, ("", str(path)))[1]
    _build(path, out, material, citation)
    return out


def resampling_errors(src: SourceTable, path: str | Path, p_ref: float = 1e5) -> dict[str, float]:
    """Errors of the converted table at ``path`` against the source: p and c at the source nodes and at
    the centres of the source cells (definitions in the module docstring); median, 95th percentile and
    maximum of |Δp|/max(|p|, p_ref) and |Δc|/c, and the number of points."""
    tab = read_table(path)
    rows = np.flatnonzero(src.rho >= tab.rho[0])
    rho, u, p, c, T = src.rho[rows], src.u[rows], src.p[rows], src.c[rows], src.T
    keep = np.stack([increasing_nodes(r) for r in u])
    rho_n = np.broadcast_to(rho[:, None], u.shape)
    T_n = np.broadcast_to(T[None, :], u.shape)
    out: dict[str, float] = {}

    def centre(a: np.ndarray) -> np.ndarray:
        return 0.25 * (a[1:, 1:] + a[:-1, 1:] + a[1:, :-1] + a[:-1, :-1])

    mid = dict(rho=centre(rho_n), u=centre(u), p=centre(p), c=centre(c), T=centre(T_n),
               keep=keep[1:, 1:] & keep[:-1, 1:] & keep[1:, :-1] & keep[:-1, :-1])
    node = dict(rho=rho_n, u=u, p=p, c=c, T=T_n, keep=keep)
    for label, pts in (("grid", node), ("offgrid", mid)):
        sel = pts["keep"] & (pts["u"] >= tab.u[0]) & (pts["u"] <= tab.u[-1]) & (
            (pts["p"] >= p_ref) | (pts["T"] >= 1e3))
        r, e, pt, ct = pts["rho"][sel], pts["u"][sel], pts["p"][sel], pts["c"][sel]
        pi, ci = interpolate(tab, r, e)
        ep = np.abs(pi - pt) / np.maximum(np.abs(pt), p_ref)
        out[f"{label}_n"] = float(ep.size)
        out[f"{label}_p_median"], out[f"{label}_p_p95"], out[f"{label}_p_max"] = _stats(ep)
        if ci is not None:
            ok = ct > 0
            ec = np.abs(ci[ok] - ct[ok]) / ct[ok]
            out[f"{label}_c_median"], out[f"{label}_c_p95"], out[f"{label}_c_max"] = _stats(ec)
    return out


def _stats(e: np.ndarray) -> tuple[float, float, float]:
    if e.size == 0:
        return math.nan, math.nan, math.nan
    return float(np.median(e)), float(np.percentile(e, 95)), float(e.max())


def interpolate(tab, rho: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(p, cs) of a table's bilinear interpolant (the formulas of :mod:`taisph.sph.eos_table`, inside
    the table) on numpy arrays; cs is None for a table without one."""
    i = np.clip(np.searchsorted(tab.rho, rho, side="right") - 1, 0, tab.rho.size - 2)
    j = np.clip(np.searchsorted(tab.u, u, side="right") - 1, 0, tab.u.size - 2)
    t = np.clip((rho - tab.rho[i]) / (tab.rho[i + 1] - tab.rho[i]), 0.0, 1.0)
    s = np.clip((u - tab.u[j]) / (tab.u[j + 1] - tab.u[j]), 0.0, 1.0)

    def lerp(a: np.ndarray) -> np.ndarray:
        return ((1 - t) * (1 - s) * a[i, j] + t * (1 - s) * a[i + 1, j] + (1 - t) * s * a[i, j + 1]
                + t * s * a[i + 1, j + 1])

    return lerp(tab.p), (None if tab.cs is None else lerp(tab.cs))


def reference_state(path: str | Path, rho0: float, T_ref: float = 298.0) -> tuple[float, float]:
    """(u_ref, K): the specific energy at (ρ₀, T_ref) of a converted table and the bulk modulus there,
    K = ρ₀ c² with the table's sound speed c where it has one (the adiabatic modulus), else
    K = ρ₀ ∂p/∂ρ|_u of the interpolant (central difference over ±0.5 % of ρ₀).  (ρ₀ ∂p/∂ρ alone
    underestimates K of the ANEOS files, whose pressures are floored at 0 just below ρ₀.)"""
    tab = read_table(path)
    with h5py.File(tab.path, "r") as f:
        T = np.asarray(f["T"][()]) if "T" in f else None
    if T is None:
        raise ValueError(f"{tab.path}: no T dataset (not made by taisph.materials.tables)")
    i = int(np.clip(np.searchsorted(tab.rho, rho0) - 1, 0, tab.rho.size - 2))
    w = (rho0 - tab.rho[i]) / (tab.rho[i + 1] - tab.rho[i])
    T_row = (1 - w) * T[i] + w * T[i + 1]
    u_ref = float(np.interp(T_ref, T_row, tab.u))
    if tab.cs is not None:
        c = interpolate(tab, np.array([rho0]), np.array([u_ref]))[1]
        return u_ref, float(rho0 * c[0] ** 2)
    p_hi, _ = interpolate(tab, np.array([1.005 * rho0]), np.array([u_ref]))
    p_lo, _ = interpolate(tab, np.array([0.995 * rho0]), np.array([u_ref]))
    return u_ref, float(rho0 * (p_hi[0] - p_lo[0]) / (0.01 * rho0))
