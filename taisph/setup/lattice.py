"""Regular particle lattices filling a box: cubic (square in 2D, uniform line in 1D) and hexagonal close
packed (hcp in 3D, triangular/hexagonal in 2D).

Conventions
-----------
``spacing`` is the nearest-neighbour distance of the lattice for both kinds.

A lattice point is kept when its own lattice cell fits in the box: it lies at least half a row spacing
from every face (``spacing/2`` along x; for hcp ``sqrt(3)/4 spacing`` along y and ``spacing/sqrt(6)``
along z, half the distance between rows and between layers). A cubic lattice in a box of edge ``L``
therefore has ``floor(L/spacing)`` points per axis, and a box whose edges are multiples of the spacing
is tiled exactly by the particles' cells.

The lattice is placed with one of its inversion centres at the box centre, so the point set is
symmetric under x -> 2c - x (its centre of mass is the box centre). Among the inversion centres of the
lattice (those of one unit cell, 2**dim of them) the one that puts the most points in the box is used.

For ``dim = 1`` both kinds are the uniform line.
"""

from __future__ import annotations

import math

import numpy as np

from taisph.errors import ConfigError

LATTICE_KINDS = ("cubic", "hcp")
_ALIASES = {"cubic": "cubic", "square": "cubic", "cartesian": "cubic", "line": "cubic",
            "hcp": "hcp", "hex": "hcp", "hexagonal": "hcp", "triangular": "hcp"}

# relative tolerance on the box faces, so that points exactly on a margin are kept on both sides
_EPS = 1e-9


def normalize_kind(kind: str, dim: int, key: str = "lattice") -> str:
    """Canonical lattice name ("cubic" or "hcp"); aliases square/hex/hexagonal/triangular accepted."""
    canon = _ALIASES.get(str(kind).lower()) if isinstance(kind, str) else None
    if canon is None:
        raise ConfigError(None, key, kind, f"unknown lattice; use one of {LATTICE_KINDS}")
    if dim not in (1, 2, 3):
        raise ConfigError(None, "dim", dim, "must be 1, 2 or 3")
    return "cubic" if dim == 1 else canon


def _check_spacing(spacing: float, key: str = "spacing") -> float:
    s = float(spacing)
    if not math.isfinite(s) or s <= 0.0:
        raise ConfigError(None, key, spacing, "must be a finite number > 0")
    return s


def particle_volume(kind: str, spacing: float, dim: int) -> float:
    """Volume per lattice point (area in 2D, length in 1D).

    cubic: spacing**dim; hcp 3D: spacing**3/sqrt(2); hexagonal 2D: sqrt(3)/2 spacing**2.  Formed by
    multiplication, so a spacing whose power overflows gives inf (Python's float ``**`` would raise).
    """
    kind = normalize_kind(kind, dim)
    s = _check_spacing(spacing)
    power = 1.0
    for _ in range(dim):
        power *= s
    if kind == "cubic":
        return power
    return math.sqrt(3.0) / 2.0 * power if dim == 2 else power / math.sqrt(2.0)


def spacing_for_count(kind: str, n_target: int, volume: float, dim: int) -> float:
    """Spacing of the lattice whose particle volume is ``volume / n_target``.

    The number of points a shape of that volume actually holds differs from ``n_target`` by the lattice
    error at its surface.
    """
    if not (isinstance(n_target, (int, np.integer)) and n_target >= 1):
        raise ConfigError(None, "n_particles", n_target, "must be an integer >= 1")
    if not (math.isfinite(volume) and volume > 0.0):
        raise ConfigError(None, "volume", volume, "must be a finite number > 0")
    unit = particle_volume(kind, 1.0, dim)
    return (volume / (n_target * unit)) ** (1.0 / dim)


def _geometry(kind: str, s: float, dim: int) -> dict:
    """Row structure of the lattice: x = s*i + j*row_shift + B*shift_x, y = j*dy + B*shift_y, z = l*dz,
    with B = l mod 2 (the hcp B layer)."""
    if kind == "cubic":
        return {"dy": s, "dz": s, "row_shift": 0.0, "layer_shift": (0.0, 0.0)}
    dy = s * math.sqrt(3.0) / 2.0
    dz = s * math.sqrt(2.0 / 3.0)
    return {"dy": dy, "dz": dz, "row_shift": s / 2.0, "layer_shift": (s / 2.0, dy / 3.0)}


def _candidates(kind: str, s: float, dim: int) -> list[np.ndarray]:
    """Inversion centres of one unit cell, in the lattice frame (point i=j=l=0 at the origin)."""
    g = _geometry(kind, s, dim)
    if kind == "cubic":
        base = np.zeros(dim)
        vecs = [s * np.eye(dim)[d] for d in range(dim)]
    elif dim == 2:
        base = np.zeros(2)
        vecs = [np.array([s, 0.0]), np.array([s / 2.0, g["dy"]])]
    else:
        # midpoint between an A site and its B neighbour, halfway between the layers
        base = np.array([s / 4.0, g["dy"] / 6.0, g["dz"] / 2.0])
        vecs = [np.array([s, 0.0, 0.0]), np.array([s / 2.0, g["dy"], 0.0]), np.array([0.0, 0.0, 2 * g["dz"]])]
    out = []
    for bits in range(2**dim):
        c = base.copy()
        for d in range(dim):
            if bits >> d & 1:
                c = c + 0.5 * vecs[d]
        out.append(c)
    return out


def _rows(kind: str, s: float, half: np.ndarray, off: np.ndarray, dim: int):
    """Rows of lattice points (along x) inside |x - c| <= half; returns per-row (x0, y, z, i_min, count)."""
    g = _geometry(kind, s, dim)
    dy, dz = g["dy"], g["dz"]
    tol = _EPS * s
    if dim == 3:
        lmin = math.ceil((-half[2] + off[2] - tol) / dz)
        lmax = math.floor((half[2] + off[2] + tol) / dz)
        layers = np.arange(lmin, lmax + 1)
    else:
        layers = np.zeros(1, dtype=np.int64)
    if layers.size == 0:
        return None
    b = (layers % 2) if (kind == "hcp" and dim == 3) else np.zeros_like(layers)
    sx = b * g["layer_shift"][0]
    sy = b * g["layer_shift"][1]
    if dim >= 2:
        jmin = math.ceil((-half[1] + off[1] - g["layer_shift"][1] - tol) / dy)
        jmax = math.floor((half[1] + off[1] + tol) / dy)
        js = np.arange(jmin, jmax + 1)
    else:
        js = np.zeros(1, dtype=np.int64)
    if js.size == 0:
        return None
    L, J = np.meshgrid(np.arange(layers.size), js, indexing="ij")
    L, J = L.ravel(), J.ravel()
    y = J * dy + sy[L] - (off[1] if dim >= 2 else 0.0)
    keep = np.abs(y) <= half[1] + tol if dim >= 2 else np.ones(y.shape, bool)
    L, J, y = L[keep], J[keep], y[keep]
    z = layers[L] * dz - off[2] if dim == 3 else np.zeros(y.shape)
    x0 = J * g["row_shift"] + sx[L] - off[0]
    i_min = np.ceil((-half[0] - x0 - tol) / s).astype(np.int64)
    i_max = np.floor((half[0] - x0 + tol) / s).astype(np.int64)
    count = np.maximum(i_max - i_min + 1, 0)
    return x0, y, z, i_min, count


def _fill(kind: str, s: float, lo: np.ndarray, hi: np.ndarray, dim: int, off: np.ndarray) -> np.ndarray:
    g = _geometry(kind, s, dim)
    margin = np.array([s / 2.0, g["dy"] / 2.0, g["dz"] / 2.0])[:dim]
    half = (hi - lo) / 2.0 - margin
    if np.any(half < -_EPS * s):
        return np.empty((0, dim))
    half = np.maximum(half, 0.0)
    rows = _rows(kind, s, half, off, dim)
    if rows is None:
        return np.empty((0, dim))
    x0, y, z, i_min, count = rows
    total = int(count.sum())
    row = np.repeat(np.arange(count.size), count)
    start = np.cumsum(count) - count
    i = i_min[row] + (np.arange(total) - start[row])
    centre = (lo + hi) / 2.0
    pts = np.empty((total, dim))
    pts[:, 0] = s * i + x0[row]
    if dim >= 2:
        pts[:, 1] = y[row]
    if dim == 3:
        pts[:, 2] = z[row]
    return pts + centre


def _count(kind: str, s: float, lo: np.ndarray, hi: np.ndarray, dim: int, off: np.ndarray) -> int:
    g = _geometry(kind, s, dim)
    margin = np.array([s / 2.0, g["dy"] / 2.0, g["dz"] / 2.0])[:dim]
    half = (hi - lo) / 2.0 - margin
    if np.any(half < -_EPS * s):
        return 0
    rows = _rows(kind, s, np.maximum(half, 0.0), off, dim)
    return 0 if rows is None else int(rows[4].sum())


def _check_box(lo, hi, dim: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(lo, dtype=float).reshape(-1)
    hi = np.asarray(hi, dtype=float).reshape(-1)
    if lo.shape != (dim,) or hi.shape != (dim,):
        raise ValueError(f"lo and hi must have {dim} components, got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo)):
        raise ValueError(f"box [lo, hi] = [{lo}, {hi}] is not a finite box with hi >= lo")
    return lo, hi


def n_phases(dim: int) -> int:
    """Number of symmetric placements of a lattice in a box (inversion centres of one unit cell)."""
    return 2**dim


def lattice_points(kind: str, spacing: float, lo: np.ndarray, hi: np.ndarray, dim: int,
                   phase: int | None = None) -> np.ndarray:
    """(n, dim) points of a cubic or hcp lattice of nearest-neighbour distance ``spacing`` filling [lo, hi].

    Each point's lattice cell lies inside the box (see the module docstring); the point set is symmetric
    about the box centre. ``phase`` (0 .. 2**dim - 1) picks which inversion centre of the unit cell sits at
    the box centre; by default the one that puts the most points in the box. A box thinner than one cell
    along some axis holds no points.
    """
    kind = normalize_kind(kind, dim)
    s = _check_spacing(spacing)
    lo, hi = _check_box(lo, hi, dim)
    cands = _candidates(kind, s, dim)
    if phase is None:
        counts = [_count(kind, s, lo, hi, dim, off) for off in cands]
        phase = int(np.argmax(counts))
    elif not 0 <= phase < len(cands):
        raise ValueError(f"phase must be in 0..{len(cands) - 1}, got {phase}")
    return _fill(kind, s, lo, hi, dim, cands[phase])
