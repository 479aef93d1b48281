"""Bodies made of particles: a shape filled with a lattice, optionally layered (core/mantle, mixed layers),
placed, rotated, moving and spinning.

Conventions
-----------
* Masses (``mass_from="shape"``, default): each layer k gets the mass rho_k V_k of its exact geometric
  volume V_k, shared equally by its n_k particles, m = rho V_k / n_k (a mixed layer: m_i = rho_i V_k / n_k
  with rho_i the density of the particle's own material). The body mass therefore equals rho V *exactly*
  and layer mass fractions are the asked ones; the lattice error goes into the particle volume m/rho,
  which differs from the lattice's particle volume by the surface error (~ surface area * spacing/2 / V).
  ``mass_from="lattice"``: m = rho * particle_volume; then the particle volume is exact in the interior
  and the body mass carries the lattice error.
* Smoothing length: h = h_factor * dx with dx = particle_volume**(1/dim) the mean interparticle distance
  (= spacing for the cubic lattice; 0.891 spacing for hcp 3D, 0.931 spacing for 2D hex). taisph kernels
  have support 2h, so a particle sees about V_dim (2 h_factor)**dim neighbours: with h_factor = 1.3,
  5.2 in 1D, 21 in 2D, 74 in 3D.
* Placement: the body is built in its own frame (centred at 0), optionally re-centred so its centre of
  mass is exactly at 0 (a lattice that is symmetric about the centre already is; a random mixed layer
  is not), rotated, and shifted to ``center``. ``rotation`` is three Euler angles in degrees, extrinsic
  rotations about the fixed x, then y, then z axes (scipy ``"xyz"``); in 2D one angle about z.
* Velocity: v = velocity + omega x (x - center) (3D); v = velocity + omega (-(y - yc), x - xc) (2D).
* Layers: listed from the centre outwards (from the inner edge for a ring). Each is a dict with
  ``material`` (index into the run's materials; or from ``materials``), optional ``rho`` (else from
  ``rho``), and one of
    ``outer_fraction``  the layer coordinate q of its outer surface, in (0, 1] (the fraction of the
                        body's size: for a sphere r/R);
    ``thickness``       in metres, measured along the body's thinnest direction (the shape's
                        ``reference_length``: radius of a sphere, smallest semi-axis of an ellipsoid);
    ``volume_fraction`` fraction of the body's volume, in (0, 1];
    ``mass_fraction``   fraction of the body's mass, in (0, 1] (then every layer gives one);
  the outermost layer may omit them (it reaches the surface). A mixed layer adds ``mix_material``,
  ``mix_fraction`` (fraction of the layer's particles, i.e. of its volume, drawn at random with the seed,
  in (0, 1)) and ``mix_rho`` (density of the mixed-in material, default the layer's rho).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from taisph.errors import ConfigError
from taisph.setup.lattice import lattice_points, n_phases, normalize_kind, particle_volume, spacing_for_count
from taisph.setup.shapes import Shape

DEFAULT_H_FACTOR = 1.3


@dataclass
class BodyParticles:
    """Particles of one body (numpy arrays, lab frame)."""

    x: np.ndarray          # (n, dim) positions, m
    v: np.ndarray          # (n, dim) velocities, m/s
    m: np.ndarray          # (n,) masses, kg
    h: np.ndarray          # (n,) smoothing lengths, m (kernel support 2h)
    material: np.ndarray   # (n,) int32, index into the run's materials list
    layer: np.ndarray      # (n,) int32, layer index counted from the centre
    volume: float          # exact volume of the shape (area in 2D, length in 1D), m^dim
    spacing: float         # lattice nearest-neighbour distance, m
    rho: np.ndarray | None = None   # (n,) initial density of each particle, kg/m^dim
    name: str = ""
    lattice: str = "cubic"
    layer_volumes: np.ndarray = field(default_factory=lambda: np.zeros(0))  # exact volume per layer

    @property
    def n(self) -> int:
        return int(self.m.size)

    @property
    def dim(self) -> int:
        return int(self.x.shape[1])

    @property
    def mass(self) -> float:
        return float(self.m.sum())

    @property
    def com(self) -> np.ndarray:
        return (self.m[:, None] * self.x).sum(axis=0) / self.m.sum()

    @property
    def com_velocity(self) -> np.ndarray:
        return (self.m[:, None] * self.v).sum(axis=0) / self.m.sum()

    def layer_masses(self) -> np.ndarray:
        nl = int(self.layer.max()) + 1 if self.n else 0
        return np.bincount(self.layer, weights=self.m, minlength=nl)

    def material_masses(self, n_materials: int | None = None) -> np.ndarray:
        nm = n_materials if n_materials is not None else (int(self.material.max()) + 1 if self.n else 0)
        return np.bincount(self.material, weights=self.m, minlength=nm)


@dataclass
class _Layer:
    material: int
    rho: float
    q_out: float
    mix_material: int | None = None
    mix_fraction: float = 0.0
    mix_rho: float | None = None

    @property
    def rho_eff(self) -> float:
        if self.mix_material is None:
            return self.rho
        return (1.0 - self.mix_fraction) * self.rho + self.mix_fraction * self.mix_rho


_LAYER_KEYS = ("material", "rho", "outer_fraction", "thickness", "volume_fraction", "mass_fraction",
               "mix_material", "mix_fraction", "mix_rho", "name")
_EXTENT_KEYS = ("outer_fraction", "thickness", "volume_fraction", "mass_fraction")


def _num(value, key: str, lo: float | None = None, lo_open: bool = True, hi: float | None = None) -> float:
    if isinstance(value, bool):
        raise ConfigError(None, key, value, "must be a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(None, key, value, "must be a number") from None
    if not math.isfinite(v):
        raise ConfigError(None, key, value, "must be finite")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ConfigError(None, key, value, f"must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and v > hi:
        raise ConfigError(None, key, value, f"must be <= {hi}")
    return v


def _int(value, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ConfigError(None, key, value, "must be an integer >= 0 (index into the materials list)")
    return int(value)


def _per_layer(value, k: int, n: int, key: str):
    if isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, str):
        if len(value) != n:
            raise ConfigError(None, key, value, f"has {len(value)} entries for {n} layers")
        return value[k]
    return value


def resolve_layers(shape: Shape, dim: int, layers: Sequence[Mapping] | None, rho, materials,
                   key: str = "layers") -> list[_Layer]:
    """Turn layer specs into materials, densities and outer layer coordinates q (see module docstring)."""
    specs: list[Mapping] = [{}] if layers is None else list(layers)
    if len(specs) == 0:
        raise ConfigError(None, key, layers, "needs at least one layer")
    n = len(specs)
    for k, sp in enumerate(specs):
        if not isinstance(sp, Mapping):
            raise ConfigError(None, f"{key}.{k}", sp, "must be a table")
        for kk in sp:
            if kk not in _LAYER_KEYS:
                raise ConfigError(None, f"{key}.{k}.{kk}", sp[kk],
                                  f"unknown layer key; expected {_LAYER_KEYS}")
        given = [kk for kk in _EXTENT_KEYS if kk in sp]
        if len(given) > 1:
            raise ConfigError(None, f"{key}.{k}", dict(sp), f"give only one of {_EXTENT_KEYS}, not {given}")
        if not given and k < n - 1:
            raise ConfigError(None, f"{key}.{k}", dict(sp),
                              f"an inner layer needs one of {_EXTENT_KEYS} (only the outermost may omit it)")

    out: list[_Layer] = []
    for k, sp in enumerate(specs):
        mat = sp.get("material", _per_layer(materials, k, n, "materials"))
        mat = _int(mat, f"{key}.{k}.material" if "material" in sp else "materials")
        r = sp.get("rho", _per_layer(rho, k, n, "rho"))
        if r is None:
            raise ConfigError(None, f"{key}.{k}.rho" if layers else "rho", None, "density missing")
        r = _num(r, f"{key}.{k}.rho" if "rho" in sp else "rho", lo=0.0)
        layer = _Layer(material=mat, rho=r, q_out=1.0)
        if "mix_material" in sp or "mix_fraction" in sp:
            if "mix_material" not in sp or "mix_fraction" not in sp:
                raise ConfigError(None, f"{key}.{k}", dict(sp),
                                  "a mixed layer needs mix_material and mix_fraction")
            layer.mix_material = _int(sp["mix_material"], f"{key}.{k}.mix_material")
            layer.mix_fraction = _num(sp["mix_fraction"], f"{key}.{k}.mix_fraction", lo=0.0)
            if layer.mix_fraction >= 1.0:
                raise ConfigError(None, f"{key}.{k}.mix_fraction", sp["mix_fraction"], "must be in (0, 1)")
            layer.mix_rho = _num(sp.get("mix_rho", r), f"{key}.{k}.mix_rho", lo=0.0)
        elif "mix_rho" in sp:
            raise ConfigError(None, f"{key}.{k}.mix_rho", sp["mix_rho"],
                              "needs mix_material and mix_fraction")
        out.append(layer)

    vol = shape.volume(dim)
    tol = 1e-9
    use_mass = [("mass_fraction" in sp) for sp in specs]
    if any(use_mass):
        bad = [k for k, sp in enumerate(specs) if any(kk in sp for kk in _EXTENT_KEYS) and not use_mass[k]]
        if bad:
            raise ConfigError(None, f"{key}.{bad[0]}", dict(specs[bad[0]]),
                              "mass_fraction layers cannot be combined with geometric ones")
        fr = []
        for k, sp in enumerate(specs):
            if "mass_fraction" in sp:
                fr.append(_num(sp["mass_fraction"], f"{key}.{k}.mass_fraction", lo=0.0, hi=1.0))
            else:
                fr.append(1.0 - sum(fr))
                if fr[-1] <= tol:
                    raise ConfigError(None, f"{key}.{k}", dict(sp),
                                      "the inner layers already take all the mass")
        if abs(sum(fr) - 1.0) > 1e-6:
            raise ConfigError(None, f"{key}.{n - 1}.mass_fraction", specs[-1].get("mass_fraction"),
                              f"the mass fractions add up to {sum(fr):.6g}, not 1")
        total_mass = vol / sum(f / ly.rho_eff for f, ly in zip(fr, out, strict=True))
        v_in = 0.0
        for f, ly in zip(fr, out, strict=True):
            v_in += f * total_mass / ly.rho_eff
            ly.q_out = shape.layer_q(v_in, dim)
        out[-1].q_out = 1.0
        return out

    ref = shape.reference_length(dim)
    q_prev = 0.0
    for k, sp in enumerate(specs):
        if "outer_fraction" in sp:
            kk = f"{key}.{k}.outer_fraction"
            q = _num(sp["outer_fraction"], kk, lo=0.0, hi=1.0 + tol)
        elif "thickness" in sp:
            kk = f"{key}.{k}.thickness"
            t = _num(sp["thickness"], kk, lo=0.0)
            q = q_prev + t / ref
            if q > 1.0 + tol:
                raise ConfigError(None, kk, sp["thickness"],
                                  f"the layers are {q * ref:.6g} m thick but the body is only {ref:.6g} m "
                                  "(along its thinnest direction): a layer thicker than its body")
        elif "volume_fraction" in sp:
            kk = f"{key}.{k}.volume_fraction"
            f = _num(sp["volume_fraction"], kk, lo=0.0, hi=1.0)
            v_in = shape.layer_volume(q_prev, dim) + f * vol
            if v_in > vol * (1.0 + tol):
                raise ConfigError(None, kk, sp["volume_fraction"],
                                  f"the layers take {v_in / vol:.6g} of the body's volume (> 1)")
            q = shape.layer_q(v_in, dim)
        else:
            kk, q = f"{key}.{k}", 1.0
        if q <= q_prev + tol:
            raise ConfigError(None, kk, sp.get(kk.rsplit(".", 1)[-1]),
                              f"layer {k} ends at q = {q:.6g}, inside the previous layer (q = {q_prev:.6g})")
        if k == n - 1 and q < 1.0 - 1e-6:
            raise ConfigError(None, kk, sp.get(kk.rsplit(".", 1)[-1]),
                              f"the outermost layer ends at q = {q:.6g} < 1: the layers do not fill the body")
        out[k].q_out = min(q, 1.0)
        q_prev = q
    out[-1].q_out = 1.0
    return out


def _vector(value, dim: int, key: str, default: float = 0.0) -> np.ndarray:
    if value is None:
        return np.full(dim, default)
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError(None, key, value, f"must be a list of {dim} numbers") from None
    if a.shape != (dim,) or not np.all(np.isfinite(a)):
        raise ConfigError(None, key, value, f"must be a list of {dim} finite numbers")
    return a


def _axial(value, dim: int, key: str) -> np.ndarray | float | None:
    """A rotation angle or angular velocity: 3-vector in 3D, scalar (about z) in 2D, nothing in 1D."""
    if value is None:
        return None
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError(None, key, value, "must be a number or a list of numbers") from None
    if not np.all(np.isfinite(a)):
        raise ConfigError(None, key, value, "must be finite")
    if dim == 3:
        if a.shape != (3,):
            raise ConfigError(None, key, value, "must be a list of 3 numbers in 3D")
        return a
    if a.size == 3 and a[0] == 0 and a[1] == 0:
        a = a[2:]
    if a.size != 1:
        raise ConfigError(None, key, value, "must be one number (about z) in 2D")
    if dim == 1:
        if a[0] != 0:
            raise ConfigError(None, key, value, "is not possible in 1D")
        return None
    return float(a[0])


def rotation_matrix(rotation_deg, dim: int, key: str = "rotation") -> np.ndarray:
    """Rotation matrix from Euler angles in degrees (3D: extrinsic x, y, z; 2D: one angle about z)."""
    ang = _axial(rotation_deg, dim, key)
    if ang is None:
        return np.eye(dim)
    if dim == 2:
        c, s = math.cos(math.radians(ang)), math.sin(math.radians(ang))
        return np.array([[c, -s], [s, c]])
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", ang, degrees=True).as_matrix()


def _fill_shape(shape: Shape, dim: int, kind: str, s: float, best_phase: bool) -> np.ndarray:
    """Lattice points inside the shape; of the lattice's symmetric phases the one whose count times the
    particle volume is closest to the shape's volume."""
    lo, hi = shape.bounds(dim)
    lo, hi = lo - s, hi + s
    vol, vp = shape.volume(dim), particle_volume(kind, s, dim)
    best, best_err = None, math.inf
    for phase in range(n_phases(dim)) if best_phase else [None]:
        pts = lattice_points(kind, s, lo, hi, dim, phase=phase)
        pts = pts[shape.contains(pts)]
        err = abs(len(pts) * vp - vol) if len(pts) else vol   # no point: the whole volume is missed
        if err < best_err:
            best, best_err = pts, err
    return best


def build_body(
    shape: Shape,
    dim: int,
    spacing: float | None = None,
    n_particles: int | None = None,
    lattice: str = "cubic",
    rho: float | Sequence[float] | None = None,
    layers: Sequence[Mapping] | None = None,
    h_factor: float = DEFAULT_H_FACTOR,
    center=None,
    velocity=None,
    spin=None,
    rotation=None,
    materials: int | Sequence[int] = 0,
    seed: int = 0,
    *,
    mass_from: str = "shape",
    recentre: bool = True,
    best_phase: bool = True,
    name: str = "",
) -> BodyParticles:
    """Fill ``shape`` with a lattice and return the body's particles (see the module docstring).

    Give either ``spacing`` (lattice nearest-neighbour distance) or ``n_particles`` (the spacing is chosen
    so that the body holds about that many particles). ``rho`` is the density (one value, or one per
    layer; a layer's own ``rho`` wins). Raises ConfigError for bad input, for a layer thicker than its
    body, and for a layer that holds no particle at this resolution.
    """
    if dim not in (1, 2, 3):
        raise ConfigError(None, "dim", dim, "must be 1, 2 or 3")
    shape.check_dim(dim)
    kind = normalize_kind(lattice, dim)
    if mass_from not in ("shape", "lattice"):
        raise ConfigError(None, "mass_from", mass_from, "must be 'shape' or 'lattice'")
    h_factor = _num(h_factor, "h_factor", lo=0.0)
    vol = shape.volume(dim)
    spec_layers = resolve_layers(shape, dim, layers, rho, materials)

    if (spacing is None) == (n_particles is None):
        raise ConfigError(None, "spacing", spacing, "give exactly one of spacing and n_particles")
    if spacing is not None:
        s = _num(spacing, "spacing", lo=0.0)
        pts = _fill_shape(shape, dim, kind, s, best_phase)
    else:
        s = spacing_for_count(kind, n_particles, vol, dim)
        pts = _fill_shape(shape, dim, kind, s, best_phase)
        # a few secant-like corrections of the spacing towards the requested count; keep the closest
        for _ in range(4):
            if abs(len(pts) - n_particles) <= max(1, n_particles // 500) or len(pts) == 0:
                break
            s_try = s * (len(pts) / n_particles) ** (1.0 / dim)
            p_try = _fill_shape(shape, dim, kind, s_try, best_phase)
            if abs(len(p_try) - n_particles) < abs(len(pts) - n_particles):
                s, pts = s_try, p_try
            else:
                break
    if len(pts) == 0:
        raise ConfigError(None, "spacing", s,
                          f"the shape (volume {vol:.6g}) holds no lattice point at this spacing")

    n = len(pts)
    q = shape.layer_coordinate(pts)
    q_out = np.array([ly.q_out for ly in spec_layers])
    layer = np.minimum(np.searchsorted(q_out, q, side="left"), len(spec_layers) - 1).astype(np.int32)
    counts = np.bincount(layer, minlength=len(spec_layers))
    q_in = np.concatenate([[0.0], q_out[:-1]])
    layer_vol = np.array([shape.layer_volume(b, dim) - shape.layer_volume(a, dim)
                          for a, b in zip(q_in, q_out, strict=True)])

    rng = np.random.default_rng(seed)
    material = np.empty(n, dtype=np.int32)
    rho_p = np.empty(n)
    vp = particle_volume(kind, s, dim)
    m = np.empty(n)
    for k, ly in enumerate(spec_layers):
        if counts[k] == 0:
            raise ConfigError(None, f"layers.{k}", f"q in ({q_in[k]:.4g}, {q_out[k]:.4g}]",
                              f"the layer holds no particle at spacing {s:.4g} m; make it thicker or refine")
        idx = np.flatnonzero(layer == k)
        material[idx] = ly.material
        rho_p[idx] = ly.rho
        if ly.mix_material is not None:
            n_mix = int(round(ly.mix_fraction * len(idx)))
            pick = rng.permutation(idx)[:n_mix]
            material[pick] = ly.mix_material
            rho_p[pick] = ly.mix_rho
        per_particle_volume = layer_vol[k] / counts[k] if mass_from == "shape" else vp
        m[idx] = rho_p[idx] * per_particle_volume

    if recentre:
        pts = pts - (m[:, None] * pts).sum(axis=0) / m.sum()

    rot = rotation_matrix(rotation, dim)
    centre = _vector(center, dim, "center")
    x = pts @ rot.T + centre
    v = np.tile(_vector(velocity, dim, "velocity"), (n, 1))
    omega = _axial(spin, dim, "spin")
    if omega is not None:
        r = x - centre
        if dim == 3:
            v += np.cross(omega, r)
        else:
            v += omega * np.stack([-r[:, 1], r[:, 0]], axis=1)
    h = np.full(n, h_factor * vp ** (1.0 / dim))
    return BodyParticles(x=x, v=v, m=m, h=h, material=material, layer=layer, volume=vol, spacing=s,
                         rho=rho_p, name=name, lattice=kind, layer_volumes=layer_vol)
