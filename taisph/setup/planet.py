"""Planet bodies: a layered (1–3 layers) body on its hydrostatic profile, computed by WoMa (Ruiz-Bonilla
et al. 2021, MNRAS 500, 2861), with equal-mass particles placed in nested spherical shells by SEAGen
(Kegerreis et al. 2019, MNRAS 487, 5029); optionally spinning rigidly (the body's ``spin``).

A scenario body says ``shape = { type = "planet", ... }`` (keys below) and ``n_particles``; its layers
are library materials on WoMa tables (:mod:`taisph.materials.tables`, e.g. ``iron_aneos`` under
``forsterite_aneos``), so the profile (WoMa's EOS on the source (ρ, T) table) and the run (taisph's
converted (ρ, u) table of the same file) use one equation of state, to the resampling error.

Profile.  WoMa integrates dp/dr = −G M(r) ρ/r², dM/dr = 4π r² ρ inwards from the surface (p_s, T_s) with
ρ from the layer's EOS and a temperature–density relation per layer ("adiabatic", "power=α" for
T ∝ ρ^α, "entropy=s"), and iterates the unknown radii or masses:

* 1 layer: ``mass`` (radius found) or ``radius`` (mass found);
* 2 layers: both layer ``mass`` es (both radii found), or the body's ``mass`` and the inner layer's
  ``radius`` (outer radius found);
* 3 layers: the body's ``mass`` and the two inner layers' ``radius`` (outer radius found).

Keys of the shape table: ``layers`` (list of tables: ``material``, ``mass`` (kg) or ``radius`` (m, the
layer's outer radius), ``T_rho`` (default "adiabatic", which needs a table with entropies: ANEOS,
AQUA; WoMa has none for its SESAME files, use e.g. "power=0", isothermal)), ``mass`` (kg), ``radius`` (m),
``surface_pressure`` (Pa, default 10⁵), ``surface_temperature`` (K, default 2000),
``spin_period`` (s, > 0: WoMa's spinning, oblate profile about the body's z axis, below),
``particle_mass`` (kg, or the name of another planet body of the scenario: below), ``num_prof``
(profile steps, default 1000).  Without ``layers`` the body is one layer of its ``material``.

Spinning planets.  WoMa's SpinPlanet (Ruiz-Bonilla et al. 2021, Sect. 2.2) solves for nested
constant-density spheroids of equatorial radius R and polar radius Z in hydrostatic equilibrium in the
effective potential of a rigid rotation, ∇p/ρ = −∇(Φ_grav − ½ Ω² (x² + y²)), Ω = 2π / spin_period,
and iterates the spherical planet it starts from until the spinning body has the asked layer masses
(WoMa 1.5 does this for 1 and 2 layers; for 3 layers taisph iterates the spherical planet's layer
radii, :func:`_spin_three_layers`, with WoMa's 3-layer bookkeeping corrected,
:func:`taisph.setup.spheroids._sorted_boundaries`).  Its n particles, all of mass
M / n, are placed by :func:`spheroidal_place` (WoMa's spheroidal version of SEAGen, its shells recounted
to equal masses) and set in rigid rotation v = Ω × (x − x_com).  Too fast to be bound is refused: a
period at or below the Keplerian period 2π √(R³ / (G M)) at the spherical radius, WoMa's "period too low", or an equator
that orbits, Ω² R_eq ≥ G M / R_eq² (the point-mass bound: mass shedding of a Roche body).
WoMa 1.5.0's step that computes the potential of the nested spheroids finds their polar radii by
interpolating on the decreasing polar density, which np.interp does not allow: every spheroid's gravity
became that of a sphere, and a 10²³ kg planet spun at 4 h got the flattening 0.097 of a point-mass
(Roche) body instead of 0.202.  taisph replaces that step while WoMa spins
(:mod:`taisph.setup.spheroids`, checked against the Maclaurin spheroid); spinning profiles built
without it are not reused from the cache.

Particles.  SEAGen places n ≥ ``n_particles`` particles of equal mass to ~10⁻² (the shells' masses follow
the profile), each with the profile's ρ, u, T and p at its radius.  Its count is quantised: it shrinks the
particle mass until a whole number k of shells fills the core, so n jumps by ≈ 3/k between levels
(measured on a 10²³ kg two-layer body: 844, 1644, 2849, 4528 for any n_particles between the levels).

Equal particle masses between bodies.  ``particle_mass = m`` (kg) or ``= "BODY"`` (that planet body's
mean particle mass; it is built first) replaces ``n_particles``: n = round(M / m) particles in SEAGen's
shells of the quantisation level nearest to n (so the shells' widths are those of a particle mass
within a half level of m), recounted: the shell of cumulative profile
mass M_enc,s holds N_s = round(M_enc,s / m) − N_{s−1} particles (≥ 4, the centre a tetrahedron), all of
mass M / n.  The masses then match m to 1/(2n) and the enclosed mass the profile's to half a particle.
Spinning bodies take n = round(M / m) in :func:`spheroidal_place`'s spheroidal shells, recounted the
same way.  The mass of the placed body differs from the profile's by the placement's error (≈ 0.1–0.5 % at
10³–10⁴ particles, from the outermost shell).  taisph's smoothing length is h = h_factor (m/ρ)^(1/3)
(kernel support 2h), not WoMa's (which is for SWIFT's kernels).  A spinning body gets v = Ω × x.
The body is centred at its centre of mass, rotated, shifted and moved like a lattice body
(:mod:`taisph.setup.bodies`); for ``[impact]`` its shape is the sphere of the profile's radius (the
equatorial radius of a spinning one).

WoMa is an optional extra (``pip install "taisph[planets]"``); without it a planet body is one line,
:class:`taisph.errors.ExtraMissingError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.metadata
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from taisph import caches
from taisph.errors import ConfigError, ExtraMissingError
from taisph.io.digest import file_sha256
from taisph.materials.tables import INSTALL_HINT, WOMA_PREFIX, WOMA_TABLES, cache_root, woma_data_dir
from taisph.setup.bodies import BodyParticles, _axial, _num, _vector, rotation_matrix
from taisph.setup.shapes import Sphere
from taisph.setup.spheroids import POTENTIAL_VERSION, corrected_spin, polar_radii

PLANET_KEYS = ("type", "layers", "mass", "radius", "surface_pressure", "surface_temperature", "spin_period",
               "particle_mass", "num_prof")
G_SI = 6.674e-11
LAYER_KEYS = ("material", "mass", "radius", "T_rho")


@dataclass
class PlanetLayer:
    material: str          # taisph material name
    woma_material: str     # WoMa's name of its table, e.g. "ANEOS_iron"
    mass: float | None
    radius: float | None
    T_rho: str
    rho0: float            # the material's reference density (brackets of the radius searches)


@dataclass
class PlanetSpec:
    layers: list[PlanetLayer]
    mass: float | None
    radius: float | None
    surface_pressure: float
    surface_temperature: float
    spin_period: float | None
    num_prof: int
    particle_mass: float | str | None = None   # kg, or the name of the body whose particle mass to take


@dataclass
class PlanetProfile:
    """The profile WoMa found: radii from the centre out (m), and the quantities on them."""

    r: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    T: np.ndarray
    u: np.ndarray
    layer: np.ndarray          # layer index at each radius
    mat_id: np.ndarray         # WoMa's material id at each radius
    layer_masses: np.ndarray   # kg
    layer_radii: np.ndarray    # outer radius of each layer, m
    mass: float
    radius: float
    central_pressure: float
    central_density: float
    spin_period: float | None
    equatorial_radius: float   # = radius unless spinning
    polar_radius: float = 0.0  # = radius unless spinning
    angular_momentum: float = 0.0     # WoMa's L = I Ω of the spinning profile, kg m²/s
    moment_of_inertia: float = 0.0    # WoMa's I_z (spinning profile), kg m²
    spheroids: dict | None = None     # spinning: WoMa's nested spheroids R, Z, rho, mat_id, P, T, u


def woma_module():
    """The ``woma`` package, imported on first need (it compiles numba code), or ExtraMissingError."""
    try:
        return importlib.import_module("woma")
    except ImportError:
        raise ExtraMissingError(f"planet bodies need WoMa, which is not installed: {INSTALL_HINT}") from None


def parse_planet(spec: Mapping, body_material: str, materials: Sequence, prefix: str) -> PlanetSpec:
    """Check a ``shape = {type = "planet", ...}`` table (keys: module docstring); ``materials`` are the run's
    :class:`taisph.materials.Material` objects (a layer's material must be on a WoMa table)."""
    for key in spec:
        if key not in PLANET_KEYS:
            raise ConfigError(None, f"{prefix}.{key}", spec[key], f"unknown key for shape 'planet'; expected "
                              f"{PLANET_KEYS}")
    raw_layers = spec.get("layers", [{"material": body_material}])
    if not isinstance(raw_layers, Sequence) or isinstance(raw_layers, str) or not 1 <= len(raw_layers) <= 3:
        raise ConfigError(None, f"{prefix}.layers", raw_layers, "must be a list of 1 to 3 layer tables")
    by_name = {m.name: m for m in materials}
    layers = []
    for k, ly in enumerate(raw_layers):
        key = f"{prefix}.layers.{k}"
        if not isinstance(ly, Mapping):
            raise ConfigError(None, key, ly, "must be a table")
        for kk in ly:
            if kk not in LAYER_KEYS:
                raise ConfigError(None, f"{key}.{kk}", ly[kk], f"unknown layer key; expected {LAYER_KEYS}")
        name = ly.get("material")
        if name not in by_name:
            raise ConfigError(None, f"{key}.material", name, "unknown material")
        source = getattr(by_name[name], "eos_source", "")
        file = source[len(WOMA_PREFIX):] if source.startswith(WOMA_PREFIX) else ""
        if file not in WOMA_TABLES:
            raise ConfigError(None, f"{key}.material", name, "a planet layer needs a material on a WoMa table "
                              "(eos_source = 'woma:...'), e.g. forsterite_aneos, iron_aneos, basalt_sesame")
        T_rho = ly.get("T_rho", "adiabatic")
        if not isinstance(T_rho, str) or not (T_rho == "adiabatic" or T_rho.startswith(("power=", "entropy="))):
            raise ConfigError(None, f"{key}.T_rho", T_rho, "one of 'adiabatic', 'power=ALPHA', 'entropy=S'")
        layers.append(PlanetLayer(
            material=name, woma_material=WOMA_TABLES[file][0],
            mass=_num(ly["mass"], f"{key}.mass", lo=0.0) if "mass" in ly else None,
            radius=_num(ly["radius"], f"{key}.radius", lo=0.0) if "radius" in ly else None, T_rho=T_rho,
            rho0=float(by_name[name].rho0)))
    mass = _num(spec["mass"], f"{prefix}.mass", lo=0.0) if "mass" in spec else None
    radius = _num(spec["radius"], f"{prefix}.radius", lo=0.0) if "radius" in spec else None
    period = _num(spec["spin_period"], f"{prefix}.spin_period", lo=0.0) if "spin_period" in spec else None
    pm = spec.get("particle_mass")
    if pm is not None and not (isinstance(pm, str) and pm):
        pm = _num(pm, f"{prefix}.particle_mass", lo=0.0)
    num_prof = spec.get("num_prof", 1000)
    if isinstance(num_prof, bool) or not isinstance(num_prof, int) or num_prof < 100:
        raise ConfigError(None, f"{prefix}.num_prof", num_prof, "must be an integer >= 100")
    out = PlanetSpec(layers, mass, radius, _num(spec.get("surface_pressure", 1e5), f"{prefix}.surface_pressure",
                                                 lo=0.0),
                     _num(spec.get("surface_temperature", 2000.0), f"{prefix}.surface_temperature", lo=0.0),
                     period, num_prof, pm)
    _check_givens(out, prefix)
    return out


def _check_givens(s: PlanetSpec, prefix: str) -> None:
    n = len(s.layers)
    masses = [ly.mass is not None for ly in s.layers]
    radii = [ly.radius is not None for ly in s.layers]
    ok = {
        1: (s.mass is not None or s.layers[0].mass is not None) != (s.radius is not None
                                                                     or s.layers[0].radius is not None),
        2: (all(masses) and not any(radii) and s.mass is None and s.radius is None)
        or (s.mass is not None and radii == [True, False] and not any(masses) and s.radius is None),
        3: s.mass is not None and radii == [True, True, False] and not any(masses) and s.radius is None,
    }[n]
    if not ok:
        need = {1: "the body's mass or its radius (not both)",
                2: "both layers' mass, or the body's mass and layers.0.radius",
                3: "the body's mass and the radius of layers 0 and 1"}[n]
        raise ConfigError(None, prefix, f"{n} layer(s)", f"give {need}")


def planet_profile(s: PlanetSpec, prefix: str = "shape"):
    """Solve the hydrostatic profile with WoMa (which unknowns: module docstring); returns the
    :class:`PlanetProfile` and WoMa's (spherical or spinning) planet object.

    WoMa's radius searches need brackets that can be built: for two layers of given masses the radius
    lies between those of one-layer planets of the same mass made of the inner and of the outer
    material, which are found first (a one-layer search needs only an upper bound: the sphere of the
    mass at 0.3 ρ₀ of its material)."""
    woma = woma_module()
    n = len(s.layers)
    mats = [ly.woma_material for ly in s.layers]
    kw = dict(A1_mat_layer=mats, A1_T_rho_type=[ly.T_rho for ly in s.layers], P_s=s.surface_pressure,
              T_s=s.surface_temperature, num_prof=s.num_prof, verbosity=0)
    m_tot = s.mass if s.mass is not None else (sum(ly.mass for ly in s.layers) if s.layers[0].mass else None)
    try:
        if n == 1:
            radius = s.radius if s.radius is not None else s.layers[0].radius
            if radius is None:
                pl = woma.Planet(M=m_tot, **kw)
                pl.gen_prof_L1_find_R_given_M(R_max=_sphere_radius(m_tot, 0.3 * s.layers[0].rho0), verbosity=0)
            else:
                pl = woma.Planet(R=radius, **kw)
                pl.gen_prof_L1_find_M_given_R(M_max=4.0 * math.pi / 3.0 * radius**3 * 10 * s.layers[0].rho0,
                                              verbosity=0)
        else:
            r_outer = _one_layer_radius(woma, s, s.layers[-1], m_tot)
            if n == 2 and s.layers[0].mass is not None:
                r_inner = _one_layer_radius(woma, s, s.layers[0], m_tot)
                pl = woma.Planet(A1_M_layer=[ly.mass for ly in s.layers], M=m_tot, **kw)
                pl.gen_prof_L2_find_R_R1_given_M1_M2(R_min=1.001 * r_inner, R_max=0.999 * r_outer, verbosity=0)
            elif n == 2:
                pl = woma.Planet(M=m_tot, A1_R_layer=[s.layers[0].radius, np.nan], **kw)
                pl.gen_prof_L2_find_R_given_M_R1(R_max=1.01 * r_outer, verbosity=0)
            else:
                pl = woma.Planet(M=m_tot, A1_R_layer=[s.layers[0].radius, s.layers[1].radius, np.nan], **kw)
                pl.gen_prof_L3_find_R_given_M_R1_R2(R_max=1.01 * r_outer, verbosity=0)
    except (ValueError, AssertionError, ZeroDivisionError) as exc:   # WoMa's own "cannot build" messages
        raise ConfigError(None, prefix, "planet", f"WoMa could not build the profile: {exc}") from None
    r = np.asarray(pl.A1_r, dtype=float)
    order = np.argsort(r)
    layer = np.searchsorted(np.asarray(pl.A1_R_layer, dtype=float), r[order], side="left").clip(0, n - 1)
    profile = PlanetProfile(r=r[order], rho=np.asarray(pl.A1_rho)[order], p=np.asarray(pl.A1_P)[order],
                            T=np.asarray(pl.A1_T)[order], u=np.asarray(pl.A1_u)[order],
                            layer=layer.astype(np.int32), mat_id=np.asarray(pl.A1_mat_id, dtype=np.int64)[order],
                            layer_masses=np.asarray(pl.A1_M_layer, dtype=float),
                            layer_radii=np.asarray(pl.A1_R_layer, dtype=float), mass=float(pl.M),
                            radius=float(pl.R), central_pressure=float(pl.P_0), central_density=float(pl.rho_0),
                            spin_period=None, equatorial_radius=float(pl.R), polar_radius=float(pl.R))
    if not s.spin_period:
        return profile, pl
    return _spin_profile(woma, s, pl, profile, prefix)


def _check_kepler(period: float, radius: float, mass: float, prefix: str) -> None:
    p_kepler = 2.0 * math.pi * math.sqrt(radius**3 / (G_SI * mass))
    if period <= p_kepler:
        raise ConfigError(None, f"{prefix}.spin_period", period, f"too fast to be bound: at or below the "
                          f"Keplerian period {p_kepler:.5g} s at the planet's surface (R = {radius:.5g} m)")


def _spin_profile(woma, s: PlanetSpec, pl, spherical: PlanetProfile, prefix: str):
    """WoMa's spinning profile from the spherical planet ``pl`` (module docstring: what is refused)."""
    key, period = f"{prefix}.spin_period", float(s.spin_period)
    _check_kepler(period, spherical.radius, spherical.mass, prefix)
    try:
        with corrected_spin(woma, [ly.woma_material for ly in s.layers]):
            if len(s.layers) < 3:
                sp = woma.SpinPlanet(planet=pl, period=period / 3600.0, num_prof=s.num_prof, verbosity=0)
            else:
                sp = _spin_three_layers(woma, s, pl, period, prefix)
    except (ValueError, AssertionError, ZeroDivisionError, IndexError) as exc:
        raise ConfigError(None, key, period, f"too fast to be bound or WoMa could not spin the planet: "
                          f"{str(exc).splitlines()[0]}") from None
    omega = 2.0 * math.pi / period
    r_eq, r_po, mass = float(sp.R_eq), float(sp.R_po), float(sp.M)
    r_grid = float(np.max(sp.A1_r_eq))
    if not (np.all(np.isfinite(sp.A1_rho)) and r_eq < 0.99 * r_grid and omega**2 * r_eq < G_SI * mass / r_eq**2):
        raise ConfigError(None, key, period, f"too fast to be bound: the equator (R_eq = {r_eq:.5g} m) would "
                          f"orbit (Omega^2 R_eq >= G M / R_eq^2, or WoMa's equatorial profile reaches its grid "
                          f"edge {r_grid:.5g} m)")
    spheroids = {"R": np.asarray(sp.A1_R, dtype=float), "Z": np.asarray(sp.A1_Z, dtype=float),
                 "rho": np.asarray(sp.A1_rho, dtype=float), "mat_id": np.asarray(sp.A1_mat_id, dtype=np.int64),
                 "P": np.asarray(sp.A1_P, dtype=float), "T": np.asarray(sp.A1_T, dtype=float),
                 "u": np.asarray(sp.A1_u, dtype=float)}
    inertia = float(sp.I_MR2) * mass * r_eq**2
    profile = dataclasses.replace(
        spherical, layer_masses=np.asarray(sp.A1_M_layer, dtype=float),
        layer_radii=np.asarray(sp.A1_R_layer, dtype=float), mass=mass, radius=float(sp.planet.R),
        central_pressure=float(sp.P_0), central_density=float(sp.rho_0), spin_period=period,
        equatorial_radius=r_eq, polar_radius=r_po, angular_momentum=float(sp.L), moment_of_inertia=inertia,
        spheroids=spheroids)
    return profile, sp


SPIN_MASS_TOL = 0.005     # layer masses of a spun 3-layer planet: relative, each layer
SPIN_MAX_ITER = 12


def _spin_three_layers(woma, s: PlanetSpec, pl, period: float, prefix: str):
    """A spinning 3-layer planet with the layer masses of the spherical planet ``pl``.

    WoMa 1.5 spins three layers only without keeping their masses (``fix_mass=False``: the spun body
    keeps the spherical body's layer-boundary pressures and gains mass in its bulge).  taisph iterates
    the spherical planet's boundary radii R_k (k = 1, 2, 3; R₃ = R) by the enclosed-mass ratio,
    R_k ← R_k (M_enc,k / M'_enc,k)^(1/3) (M'_enc the spun body's), re-solving the spherical profile for
    its mass at the new radii each time, until every spun layer mass is within SPIN_MASS_TOL of its
    target."""
    target = np.asarray(pl.A1_M_layer, dtype=float)
    radii = np.asarray(pl.A1_R_layer, dtype=float)
    kw = dict(A1_mat_layer=[ly.woma_material for ly in s.layers], A1_T_rho_type=[ly.T_rho for ly in s.layers],
              P_s=s.surface_pressure, T_s=s.surface_temperature, num_prof=s.num_prof, verbosity=0)
    planet, worst = pl, math.inf
    for _ in range(SPIN_MAX_ITER):
        sp = woma.SpinPlanet(planet=planet, period=period / 3600.0, num_prof=s.num_prof, fix_mass=False,
                             verbosity=0)
        got = np.asarray(sp.A1_M_layer, dtype=float)
        worst = float(np.max(np.abs(got / target - 1.0)))
        if worst < SPIN_MASS_TOL:
            return sp
        radii = radii * (np.cumsum(target) / np.cumsum(got)) ** (1.0 / 3.0)
        planet = woma.Planet(A1_R_layer=list(radii), R=float(radii[-1]), **kw)
        planet.gen_prof_L3_find_M_given_R_R1_R2(M_max=2.0 * float(target.sum()), verbosity=0)
    raise ConfigError(None, f"{prefix}.spin_period", period, f"the spun 3-layer planet did not reach its layer "
                      f"masses in {SPIN_MAX_ITER} iterations (worst {worst:.2%}): too fast a spin?")


def _sphere_radius(mass: float, rho: float) -> float:
    return (3.0 * mass / (4.0 * math.pi * rho)) ** (1.0 / 3.0)


def _one_layer_radius(woma, s: PlanetSpec, layer: PlanetLayer, mass: float) -> float:
    """Radius of a one-layer planet of ``mass`` made of ``layer``'s material (same surface conditions)."""
    pl = woma.Planet(A1_mat_layer=[layer.woma_material], A1_T_rho_type=[layer.T_rho], P_s=s.surface_pressure,
                     T_s=s.surface_temperature, M=mass, num_prof=s.num_prof, verbosity=0)
    pl.gen_prof_L1_find_R_given_M(R_max=_sphere_radius(mass, 0.3 * layer.rho0), verbosity=0)
    return float(pl.R)


@dataclass
class PlanetBody:
    particles: BodyParticles
    u: np.ndarray              # J/kg, from the profile
    T: np.ndarray              # K
    p: np.ndarray              # Pa, WoMa's
    profile: PlanetProfile
    shape: Sphere


def build_planet(spec: Mapping, n_particles: int | None, materials: Sequence, body_material: str, *,
                 h_factor: float, center=None, velocity=None, spin=None, rotation=None, seed: int = 0, name: str = "",
                 prefix: str = "shape", particle_mass: float | None = None) -> PlanetBody:
    """A planet body (module docstring); ``materials`` is the run's material list (indices go into the
    particles' ``material``).  ``particle_mass`` (kg) resolves a shape's ``particle_mass = "BODY"`` (the
    scene passes that body's mean particle mass); a number in the shape is used as it is."""
    s = parse_planet(spec, body_material, materials, prefix)
    if particle_mass is None and s.particle_mass is not None:
        if isinstance(s.particle_mass, str):
            raise ConfigError(None, f"{prefix}.particle_mass", s.particle_mass,
                              "a body name is resolved by the scenario (taisph.setup.scene); give kg here")
        particle_mass = float(s.particle_mass)
    if (particle_mass is None) == (n_particles is None):
        raise ConfigError(None, f"{prefix}.particle_mass", s.particle_mass,
                          "give the body's n_particles or the shape's particle_mass (not both)")
    if spin is not None and s.spin_period:
        raise ConfigError(None, f"{prefix}.spin_period", s.spin_period,
                          "give the body's spin or the planet's spin_period, not both")
    woma = woma_module()
    profile, a = _placed(woma, s, None if n_particles is None else int(n_particles), particle_mass,
                         int(seed) % (2**32), prefix)
    x, v, m, rho, ids = a["x"], a["v"], a["m"], a["rho"], a["mat_id"]
    names = [mt.name for mt in materials]
    woma_ids = [woma.misc.glob_vars.Di_mat_id[ly.woma_material] for ly in s.layers]
    layer = np.full(m.size, -1, dtype=np.int32)
    material = np.zeros(m.size, dtype=np.int32)
    # a material id may repeat in two layers: then the inner one takes its particles below its radius
    r = np.sqrt((x**2).sum(1))
    for k, ly in enumerate(s.layers):
        sel = (ids == woma_ids[k]) & (layer < 0)
        if woma_ids.count(woma_ids[k]) > 1 and k < len(s.layers) - 1:
            sel &= r < profile.layer_radii[k]
        layer[sel] = k
        material[sel] = names.index(ly.material)
    if np.any(layer < 0):
        raise ConfigError(None, prefix, "planet", "WoMa placed particles of a material no layer names")
    shift = (m[:, None] * x).sum(0) / m.sum()
    x -= shift
    if s.spin_period:   # rigid rotation about the body's z axis, v = Ω × (x − x_com)
        v = np.cross(np.array([0.0, 0.0, 2.0 * math.pi / s.spin_period]), x)
    x = x @ rotation_matrix(rotation, 3).T + _vector(center, 3, "center")
    v = v @ rotation_matrix(rotation, 3).T + _vector(velocity, 3, "velocity")
    omega = _axial(spin, 3, "spin")
    if omega is not None:
        v += np.cross(omega, x - _vector(center, 3, "center"))
    h = h_factor * (m / rho) ** (1.0 / 3.0)
    layer_vol = np.array([m[layer == k].sum() / rho[layer == k].mean() for k in range(len(s.layers))])
    particles = BodyParticles(x=x, v=v, m=m, h=h, material=material, layer=layer,
                              volume=4.0 * math.pi / 3.0 * profile.radius**3,
                              spacing=float(np.mean((m / rho) ** (1.0 / 3.0))), rho=rho, name=name,
                              lattice="seagen", layer_volumes=layer_vol)
    return PlanetBody(particles, a["u"], a["T"], a["p"], profile, Sphere(profile.equatorial_radius, prefix=prefix))


_PROFILE_ARRAYS = ("r", "rho", "p", "T", "u", "layer", "mat_id", "layer_masses", "layer_radii")
_PROFILE_SCALARS = ("mass", "radius", "central_pressure", "central_density", "equatorial_radius")
_SPIN_SCALARS = ("polar_radius", "angular_momentum", "moment_of_inertia", "spin_period")
_SPHEROID_ARRAYS = ("R", "Z", "rho", "mat_id", "P", "T", "u")


def _placed(woma, s: PlanetSpec, n: int | None, mass_per_particle: float | None, seed: int,
            prefix: str) -> tuple[PlanetProfile, dict[str, np.ndarray]]:
    """Profile and placed particles (body frame, not yet centred; a spinning body's v is set later).

    The profile is cached (:func:`_cached_profile`).  A spherical one is placed by SEAGen directly, which
    needs no EOS (and recounted to ``mass_per_particle`` if given); a spinning one by WoMa's spheroidal
    placement (``woma.spin_funcs.utils_spin.place_particles``, what ``woma.ParticlePlanet`` calls for a
    SpinPlanet), which needs no EOS either."""
    profile = _cached_profile(s, prefix)
    key = f"{prefix}.particle_mass" if mass_per_particle is not None else "n_particles"
    if mass_per_particle is not None:
        n = max(int(round(profile.mass / mass_per_particle)), 20)
    if s.spin_period:
        return profile, spheroidal_place(profile.spheroids, n, seed, key)
    return profile, seagen_place(profile, n, mass_per_particle, seed, key)


def spheroidal_place(sph: dict[str, np.ndarray], n: int, seed: int = 0, key: str = "n_particles"):
    """n particles of equal mass M / n on a spinning profile's nested spheroids (body frame, v = 0).

    WoMa's spheroidal version of SEAGen (Ruiz-Bonilla et al. 2021, Sect. 2.3; what
    ``woma.spin_funcs.utils_spin.place_particles`` does), with the shells recounted as
    :func:`_recount_shells` does for spheres: SEAGen's shells for n particles on the equatorial profile
    give the shell radii R_s and outer edges; the solid spheroidal shell s between the spheroids through
    consecutive edges holds N_s = round(M_enc,s / m) − N_{s−1} particles (≥ 4 in the centre), M_enc from
    the spheroids' masses, so every particle weighs M / n and the enclosed mass is the profile's to half
    a particle (WoMa gives each shell M_s / round(M_s / m), measured rms 1.4 % on the test body).  A
    shell's points (SEAGen's GenShell on the unit sphere) get the polar angle that divides the solid
    shell's volume as cos θ divides the sphere's, and are moved radially onto the spheroid (R_s, Z_s)
    of the shell's density.  Each particle takes its shell's ρ, p, T, u and material."""
    us = importlib.import_module("woma.spin_funcs.utils_spin")
    seagen = importlib.import_module("seagen")
    R, Z, rho = (np.asarray(sph[k], dtype=float) for k in ("R", "Z", "rho"))
    try:
        g = seagen.GenSphere(int(n), R[1:], rho[1:], np.asarray(sph["mat_id"])[1:], verbosity=0, seed=seed)
    except (ValueError, AssertionError, ZeroDivisionError, RuntimeError, IndexError) as exc:
        raise ConfigError(None, key, n, f"SEAGen could not place particles: {exc}") from None
    r_shell, r_outer = np.unique(g.A1_r), np.asarray(g.A1_r_outer, dtype=float)
    m_enc = np.cumsum(us.spheroid_masses(R, Z, rho))
    m_enc_outer = np.interp(r_outer, R, m_enc)
    mass = float(m_enc_outer[-1])
    m = mass / n

    def z_of(r):   # polar semi-axis of the spheroid through equatorial radius r: where ρ(Z) = ρ(r)
        return polar_radii(np.interp(r, R, rho), Z, rho)

    z_shell, z_outer = z_of(r_shell), z_of(r_outer)
    counts = np.empty(r_shell.size, dtype=np.int64)
    n_cum = 0
    for i, me in enumerate(m_enc_outer):
        n_new = max(n_cum + 4, int(round(me / m)))
        counts[i] = n_new - n_cum
        n_cum = n_new
    theta_grid = np.linspace(0.0, np.pi, 20001)
    xs = []
    for i, c in enumerate(counts):
        r_in, zz_in = (1e-9 * r_outer[0], 1e-9 * z_outer[0]) if i == 0 else (r_outer[i - 1], z_outer[i - 1])
        frac = us.frac_vol_theta_analytical(theta_grid, r_in, zz_in, r_outer[i], z_outer[i])
        sh = seagen.GenShell(int(c), 1.0, rng=g.rng, verbosity=0)
        p = np.stack([sh.A1_x, sh.A1_y, sh.A1_z], axis=1)
        p /= np.linalg.norm(p, axis=1)[:, None]
        theta = np.interp(0.5 * (1.0 - p[:, 2]), frac, theta_grid)
        phi = np.arctan2(p[:, 1], p[:, 0])
        d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
        scale = 1.0 / np.sqrt((d[:, 0] ** 2 + d[:, 1] ** 2) / r_shell[i] ** 2 + d[:, 2] ** 2 / z_shell[i] ** 2)
        xs.append(d * scale[:, None])
    x = np.concatenate(xs)
    shell = np.repeat(np.arange(counts.size), counts)
    at = np.minimum(np.searchsorted(R, r_shell), R.size - 1)[shell]   # the spheroid through the shell
    return {"x": x, "v": np.zeros_like(x), "m": np.full(x.shape[0], mass / x.shape[0]),
            "rho": np.interp(r_shell, R, rho)[shell], "p": np.interp(r_shell, R, sph["P"])[shell],
            "T": np.interp(r_shell, R, sph["T"])[shell], "u": np.interp(r_shell, R, sph["u"])[shell],
            "mat_id": np.asarray(sph["mat_id"], dtype=np.int64)[at]}


def seagen_place(profile: PlanetProfile, n: int, mass_per_particle: float | None = None, seed: int = 0,
                 key: str = "n_particles") -> dict[str, np.ndarray]:
    """SEAGen's particles on a spherical profile (body frame): about ``n`` (SEAGen's level), or, with
    ``mass_per_particle``, n = round(M / m) of mass M / n in the shells of the nearest level (module
    docstring)."""
    keep = profile.r > 0
    seagen = importlib.import_module("seagen")

    def gen(n_des: int):
        try:
            return seagen.GenSphere(n_des, profile.r[keep], profile.rho[keep], profile.mat_id[keep], profile.u[keep],
                                    profile.T[keep], profile.p[keep], verbosity=0, seed=seed)
        except (ValueError, AssertionError, ZeroDivisionError, RuntimeError, IndexError) as exc:
            raise ConfigError(None, key, n_des, f"SEAGen could not place particles: {exc}") from None

    if mass_per_particle is not None:
        n = max(int(round(profile.mass / mass_per_particle)), 20)
    g = gen(n)
    if mass_per_particle is None:
        x = np.stack([g.A1_x, g.A1_y, g.A1_z], axis=1).astype(float)
        return {"x": x, "v": np.zeros_like(x), "m": np.asarray(g.A1_m, dtype=float),
                "rho": np.asarray(g.A1_rho, dtype=float), "u": np.asarray(g.A1_u, dtype=float),
                "T": np.asarray(g.A1_T, dtype=float), "p": np.asarray(g.A1_P, dtype=float),
                "mat_id": np.asarray(g.A1_mat, dtype=np.int64)}
    # SEAGen's count comes in levels (module docstring), n_SEAGen >= n_des: the level below n is reached from
    # a smaller n_des; take the level nearest to n in log, then recount its shells to the asked mass
    if g.N_picle > 1.05 * n:
        for f in (0.8, 0.65, 0.5):
            lower = gen(max(int(f * n), 20))
            if lower.N_picle < g.N_picle:
                if abs(math.log(lower.N_picle / n)) < abs(math.log(g.N_picle / n)):
                    g = lower
                break
    return _recount_shells(g, mass_per_particle, seagen)


def _recount_shells(g, m_req: float, seagen) -> dict[str, np.ndarray]:
    """SEAGen's shells of ``g`` refilled with n = round(M / m_req) particles of mass M / n (module
    docstring); M is SEAGen's (its shells' masses integrate the profile: the profile's mass to ~10⁻³)."""
    radii, first = np.unique(g.A1_r, return_index=True)     # SEAGen writes its shells from the centre out
    shell_mass = np.array([g.A1_m[g.A1_r == r].sum() for r in radii])
    mass = float(shell_mass.sum())
    m_req = mass / max(int(round(mass / m_req)), 1)
    counts = np.empty(radii.size, dtype=np.int64)
    n_cum = 0
    for i, m_enc in enumerate(np.cumsum(shell_mass)):
        n_new = max(n_cum + 4, int(round(m_enc / m_req)))
        counts[i] = n_new - n_cum
        n_cum = n_new
    rng = np.random.default_rng(g.rng.integers(2**32))
    xs = []
    for r, c in zip(radii, counts, strict=True):
        if c == 4:   # as SEAGen's centre: a tetrahedron
            xs.append(np.stack(g.get_tetrahedron_points(r), axis=1))
        else:
            sh = seagen.GenShell(int(c), float(r), rng=rng, verbosity=0)
            xs.append(np.stack([sh.A1_x, sh.A1_y, sh.A1_z], axis=1))
    x = np.concatenate(xs).astype(float)
    idx = np.repeat(first, counts)   # each new particle takes its shell's values
    return {"x": x, "v": np.zeros_like(x), "m": np.full(x.shape[0], mass / x.shape[0]),
            "rho": np.asarray(g.A1_rho, dtype=float)[idx], "u": np.asarray(g.A1_u, dtype=float)[idx],
            "T": np.asarray(g.A1_T, dtype=float)[idx], "p": np.asarray(g.A1_P, dtype=float)[idx],
            "mat_id": np.asarray(g.A1_mat, dtype=np.int64)[idx]}


def _cache_path(s: PlanetSpec):
    files = sorted({name for name, (wm, _) in WOMA_TABLES.items() if wm in {ly.woma_material for ly in s.layers}})
    data_dir = woma_data_dir()
    spec = dataclasses.asdict(s)
    spec.pop("particle_mass")
    key = {"spec": spec, "woma": importlib.metadata.version("woma"),
           "tables": {f: file_sha256(data_dir / f) for f in files}}
    if s.spin_period:
        key["spheroid_potential"] = POTENTIAL_VERSION
    key_text = json.dumps(key, sort_keys=True)
    return cache_root() / "planets" / f"{hashlib.sha256(key_text.encode()).hexdigest()[:24]}.npz"


def _cached_profile(s: PlanetSpec, prefix: str) -> PlanetProfile:
    """The profile of ``s`` from the cache, or built by WoMa (spherical or spinning) and cached.  Key: the
    spec (without particle_mass, which does not change the profile), WoMa's version and the SHA-256 of
    the layers' table files; WoMa's loading of the tables and its numba compilation cost minutes."""
    path = _cache_path(s)
    if s.spin_period and not path.is_file():   # refuse a too fast spin before WoMa if the sphere is cached
        sphere = _cache_path(dataclasses.replace(s, spin_period=None))
        try:
            with np.load(sphere) as z:
                radius, mass = float(z["radius"]), float(z["mass"])
        except (OSError, KeyError, ValueError):
            pass
        else:
            _check_kepler(s.spin_period, radius, mass, prefix)
    if not path.is_file():   # to be built: cached where it can be written (taisph.caches)
        path = caches.writable_dir(path.parent, "the planet profile cache", "planets") / path.name
    if path.is_file():
        try:
            with np.load(path) as z:
                kw = {k: z[k] for k in _PROFILE_ARRAYS} | {k: float(z[k]) for k in _PROFILE_SCALARS}
                if s.spin_period:
                    kw |= {k: float(z[k]) for k in _SPIN_SCALARS}
                    kw["spheroids"] = {k: z[f"spheroid_{k}"] for k in _SPHEROID_ARRAYS}
                else:
                    kw |= {"spin_period": None, "polar_radius": kw["radius"]}
                return PlanetProfile(**kw)
        except (OSError, KeyError, ValueError):
            pass   # unreadable: build again
    profile, _ = planet_profile(s, prefix)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    data = {k: getattr(profile, k) for k in _PROFILE_ARRAYS + _PROFILE_SCALARS}
    if s.spin_period:
        data |= {k: getattr(profile, k) for k in _SPIN_SCALARS}
        data |= {f"spheroid_{k}": profile.spheroids[k] for k in _SPHEROID_ARRAYS}
    np.savez(tmp, **data)
    os.replace(tmp, path)
    return profile
