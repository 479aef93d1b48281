"""The ``sph`` collision outcome of the N-body loop: a collision measured in REBOUND becomes an ordinary
scenario file, is run by SPH and comes back as remnants in the heliocentric axes.

    outcome = resolve_sph(collision, "runs/evolve/collisions", {"n_particles": 1500})

It is a plain function of a dict and paths, so it runs as one Dask task (:class:`taisph.parallel.Engine`).

Scenario generation (the rules; every number is written into the generated file's comments)
------------------------------------------------------------------------------------------
* **Bodies**: each is a layered sphere, from the centre out: an iron core (mass fraction ``core_fraction``),
  a basalt mantle (``1 - core_fraction - water_fraction``) and a water-ice mantle (``water_fraction``), as
  ``mass_fraction`` layers (:mod:`taisph.setup.bodies`), a layer of zero mass left out.  Materials are the
  library's ``iron``, ``basalt`` and ``ice`` at their reference densities ρ₀, so the body mass is the
  collision's mass exactly and its SPH radius is R = (3 M / (4π ρ̄))^(1/3) with 1/ρ̄ = Σ_k f_k / ρ₀,k.  That
  radius can differ from the N-body radius (which comes from an assumed bulk density); the SPH bodies are not
  compressed or stretched to match it, which would put them out of pressure equilibrium.
* **Sub-resolution water** (when a layer becomes a tracer): a water-ice mantle thinner than
  ``TRACER_THICKNESS`` = 0.1 lattice spacings Δ (its thickness R − R_in at ρ₀, Δ the spacing the fully
  layered bodies would get) is not made of particles: a shell that thin holds particles of ≲ 1/10 of their
  neighbours' mass (m = ρ V_k/n_k ≈ ρ t Δ² for t < Δ), a mass contrast SPH handles badly, or no particle at
  all (e.g. a dry embryo with 1e-5 of its mass in water).  Such a body is built without the ice layer (its
  rock mantle takes the water's mass) and with ``water_tracer = water_fraction``: the particles of its
  outermost layer carry the passive water mass fraction w = f M / M_out (:mod:`taisph.setup.scene`), so the
  water is conserved to round-off and counted in every remnant, debris and hand-off as Σ m_i w_i.  Thicker
  water layers stay resolved (the existing 0.3 Δ shells of 10 %-water bodies at 150–400 particles do).
* **Impact**: ``[impact]`` with the collision's ``v_imp`` and ``angle_deg`` at contact of the SPH spheres;
  self-gravity on (exact direct summation up to ``direct_gravity_max`` = 1500 particles, Barnes–Hut with
  θ = 0.6 above).  Per evaluation, on one thread, the tree (RMS force error ~7e-4) is the cheaper above
  ~1500 particles in the cell order of a running simulation (~1100 in random order;
  ``python benchmarks/bench_direct.py``), and the tree's walk kernel takes ~4 s to compile (front end and
  LLVM code generation; the offline cache does not keep machine code) against ~1 s for the direct sum,
  paid by every process that runs a collision (once per Dask worker, or once per collision with
  ``--sph-isolation process``: :mod:`taisph.evolve.sph_task`).  The
  bodies start ``separation`` = one particle
  spacing apart on the two-body orbit that reaches contact with that speed and angle
  (:func:`taisph.setup.impact.impact_geometry`; a pair too slow to have been one spacing apart on that
  orbit, v_imp² < 2GM (1/(R_t + R_p) − 1/(R_t + R_p + Δ)), starts at contact instead, with
  ``setup.allow_overlap``).
* **Resolution**: ``n_particles`` (default 1000) in total, split by volume, so both bodies have the same
  cubic-lattice spacing Δ = ((V_t + V_p) / N)^(1/3); if that leaves the projectile fewer than
  ``min_projectile_particles`` (20) the spacing is refined to give it that many, up to a total of
  4 × ``n_particles`` (beyond, the projectile keeps fewer particles; its mass is still exact).
* **End time**: t_end = t_contact + f (t_cross + t_ff), with the crossing time t_cross = (R_t + R_p) / v_imp,
  the free-fall (re-accretion) time t_ff = sqrt((R_t + R_p)³ / (G (M_t + M_p))), t_contact the time to
  cover the initial separation and f = ``end_time_factor`` (default 1).  Material that is still separated
  but bound at t_end is counted in its aggregate by the binding test, which is why one t_ff suffices for
  the mass budget; raise the factor to see re-accretion happen.  ``output_interval`` = t_end / 10: a retried
  task loses at most a tenth of the run (it resumes from the last checkpoint).
* **Strength** (``strength = "auto"``): strength and Grady–Kipp fracture (the library basalt and ice, with
  Weibull flaws) are on only when gravity does not overwhelm the stresses the material holds, i.e. when the
  target's central pressure P_c = 3 G M_t² / (8 π R_t⁴) (uniform sphere) is below 10 σ_t of its outermost
  material, σ_t its tensile strength: basalt 10 MPa, ice 1 MPa (Petrovic 2003), iron 100 MPa (order of
  magnitude).  For basalt that is R ≲ 300 km, a limit well above the ~1 km at which the catastrophic
  disruption threshold becomes gravity dominated (Benz & Asphaug 1999) because shear strength still changes
  outcomes of 2–50 km bodies (Leinhardt & Stewart 2009).  Otherwise the bodies are strengthless
  (``has_strength = false``) with a tension cut-off p_min = −σ_t and a sound-speed floor √(A / 4ρ₀), as in
  ``scenarios/wet_planetesimals.toml``.  ``strength = true/false`` forces the choice.
* **Time integration** (``scheme = "auto"``): the kick–drift–kick leapfrog (one right-hand side per step,
  :mod:`taisph.integrate.leapfrog`) for strengthless bodies — shocked, viscous flow, for which it gives the
  outcome of the default Heun scheme (``scenarios/wet_planetesimals.toml`` to every printed digit; the four
  collisions of ``benchmarks/bench_loop_collision.py`` the same remnants, benchmarks/README.md) at half the
  right-hand sides — and ``rk2_adaptive`` with strength, whose undamped elastic waves it suits better.
  ``"rk2_adaptive"`` or ``"leapfrog"`` forces one.
* **Relaxation** (``relax``, default ``"hydrostatic"``): ``false`` builds uniform lattices at zero pressure
  (the bodies then self-compress during the collision); ``"hydrostatic"`` places each body on its layered
  hydrostatic profile (``hydrostatic = true`` with its layers, :mod:`taisph.setup.profiles`: each layer's own
  EOS, p continuous across interfaces); ``true`` adds ``[relax] per_body = true`` (each body relaxed alone
  in its own frame before ``[impact]`` places it, :func:`taisph.setup.relax.relax_bodies`; damping 0.01 for
  strengthless bodies, 0.05 with strength; at most ``relax_max_steps`` = 1000 steps per body).  The default
  is chosen by measurement, for a 3.7e23 + 1.85e23 kg embryo pair (30 % iron, 10 % and 1e-5 water, 1000
  particles, 1.3 v_esc, 40°; the target alone over the collision's t_end, and the whole collision):

  ==============  ======================================  ==================  ==========================
  relax           target alone: max drift of the inner    collision steps     largest remnant (regime)
                  density / of the rms radius             (+ relax steps)
  ==============  ======================================  ==================  ==========================
  false           21 % / 7.2 %                            291                 0.675 M (partial accretion)
  "hydrostatic"   4.3 % / 0.9 %                           316                 0.9895 M (merging)
  true            0.07 % / 0.05 %                         315 (+276 target)   0.9892 M (merging)
  ==============  ======================================  ==================  ==========================

  So the profile removes most of the set-up error and changes the outcome; the per-body damping removes
  the rest (a further ×60) but changes the outcome by 3e-4 of the mass (0.5 % of the remnant's water) at
  ~1.5–2 times the cost of the collision (the relaxation steps of both bodies; solving a profile costs
  ~0.1 s).  Hence ``"hydrostatic"`` by default and ``true`` for a study.  The profile makes a body smaller
  than its uncompressed radius R (by 4 % for the embryo above), while ``[impact]`` sets speed and angle at
  contact of the uncompressed spheres, so the compressed bodies touch a little later and faster (there
  v² gains 2GM (1/(R_t + R_p − δ) − 1/(R_t + R_p)): 1.3 % in speed for the pair above).
* **Identity**: the scenario file holds only the physical inputs (no collision id or time), and its directory
  is ``collisions_dir/<first 16 hex digits of the SHA-256 of the file's text>/``: the same collision (the
  same masses, compositions, speed, angle and settings) reuses a finished run and resumes a half-run one.
  A run that another process computes now (two campaigns sharing ``--collisions-dir``) is waited for
  (:func:`taisph.io.lock.exclusive` on its ``run`` folder), then reused.

Outcome
-------
The last snapshot is analysed by :func:`taisph.analysis.fragments.analyse_run` (friends-of-friends with
``linking_length`` × h, then gravitationally bound aggregates).  Aggregates of at least ``min_particles`` (10)
particles are remnants; smaller ones (single particles, tiny clumps below the resolution mass) are debris,
accounted and not integrated.  Remnant and debris positions and velocities are relative to the centre of mass
of all particles (so Σ m x = Σ m v = 0 over remnants and debris to round-off: the debris carries the residual
as its own centre of mass, ``debris_x``/``debris_v``); masses, water (ice plus tracer water Σ m_i w_i) and
core (iron) masses are sums over particles, so they add up to the collision's to round-off.  A remnant's
radius is that of its material at reference density, R = (3/(4π) Σ_k m_k / ρ₀,k)^(1/3).

Frame.  The set-up's frame has the relative velocity of the start along +x and the orbit in the xy plane.
The rotation R to the heliocentric axes maps the set-up's orthonormal triad at contact (û along the relative
velocity v_p − v_t, n̂ along the part of the relative position x_p − x_t perpendicular to û, û × n̂) onto the
same triad built from the collision dict's positions and velocities; every vector of the outcome (positions,
velocities, spins) is rotated by R.  A head-on collision (no perpendicular part) takes n̂ perpendicular to û
and to the heliocentric z axis (or x, if û is along z).

Regime labels (from the SPH result): ``merging`` (largest remnant ≥ 95 % of the total mass), ``partial
accretion`` (larger than the target), ``hit-and-run`` (the largest not larger than the target and a second
remnant of ≥ half the projectile), ``erosion`` (largest ≥ 10 % of the total), ``super-catastrophic``.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np
import tomli_w

from taisph.analysis.fragments import analyse_run
from taisph.errors import ConfigError
from taisph.io.atomic import atomic_write_text
from taisph.io.lock import exclusive
from taisph.materials.library import load_material
from taisph.parallel.tasks import run_scenario
from taisph.setup.impact import impact_geometry

G_SI = 6.674e-11          # m^3 kg^-1 s^-2, as the scenario default gravity.G
CORE, ROCK, ICE = "iron", "basalt", "ice"
TENSILE_STRENGTH = {"basalt": 1.0e7, "ice": 1.0e6, "iron": 1.0e8}   # Pa, sigma_t (module docstring)
STRENGTH_FACTOR = 10.0
RELAX_DAMPING_FLUID, RELAX_DAMPING_STRENGTH = 0.01, 0.05   # [relax] damping (taisph.setup.relax's advice)
TRACER_THICKNESS = 0.1    # a water layer thinner than this many lattice spacings is a tracer (module docstring)

DEFAULTS = {
    "n_particles": 1000,            # per collision, both bodies
    "min_projectile_particles": 20,
    "end_time_factor": 1.0,         # f in t_end = t_contact + f (t_cross + t_ff)
    "strength": "auto",             # "auto" | True | False
    "relax": "hydrostatic",         # False | "hydrostatic" | True (module docstring)
    "relax_max_steps": 1000,        # per body
    "max_steps": 20000,
    "linking_length": 1.0,          # friends-of-friends b, units of h
    "min_particles": 10,            # aggregates with fewer particles are debris
    "theta": 0.6,                   # Barnes-Hut opening angle (above direct_gravity_max particles)
    "direct_gravity_max": 1500,     # direct summation up to this many particles (module docstring: why)
    "scheme": "auto",               # integrator.scheme: "auto" (leapfrog if strengthless) | "rk2_adaptive" | "leapfrog"
}
SCHEMES = ("auto", "rk2_adaptive", "leapfrog")
BODY_KEYS = ("mass", "radius", "water_fraction", "core_fraction", "x", "v")


# ---------------------------------------------------------------------------------------------- inputs
def _settings(settings: dict | None) -> dict:
    s = dict(DEFAULTS)
    for k, v in (settings or {}).items():
        if k not in DEFAULTS:
            raise ConfigError(None, f"settings.{k}", v, f"unknown key; known: {', '.join(DEFAULTS)}")
        s[k] = v
    for k in ("n_particles", "min_projectile_particles", "max_steps", "min_particles", "relax_max_steps",
              "direct_gravity_max"):
        if isinstance(s[k], bool) or not isinstance(s[k], int) or s[k] < 1:
            raise ConfigError(None, f"settings.{k}", s[k], "must be an integer >= 1")
    for k in ("end_time_factor", "linking_length", "theta"):
        if not (isinstance(s[k], int | float) and math.isfinite(s[k]) and s[k] > 0):
            raise ConfigError(None, f"settings.{k}", s[k], "must be a finite number > 0")
    if s["strength"] not in ("auto", True, False):
        raise ConfigError(None, "settings.strength", s["strength"], 'must be "auto", true or false')
    if s["scheme"] not in SCHEMES:
        raise ConfigError(None, "settings.scheme", s["scheme"], f"must be one of {', '.join(SCHEMES)}")
    if s["relax"] not in (False, True, "hydrostatic"):
        raise ConfigError(None, "settings.relax", s["relax"], 'must be false, "hydrostatic" or true')
    return s


def _body(collision: dict, which: str) -> dict:
    cid = collision.get("id", "?")
    b = collision.get(which)
    if not isinstance(b, dict):
        raise ConfigError(None, f"collision[{cid}].{which}", b, "missing or not a table")
    out = {}
    for k in BODY_KEYS:
        if k not in b:
            raise ConfigError(None, f"collision[{cid}].{which}.{k}", None, "missing")
        out[k] = np.asarray(b[k], dtype=float) if k in ("x", "v") else float(b[k])
    if not (out["mass"] > 0 and math.isfinite(out["mass"])):
        raise ConfigError(None, f"collision[{cid}].{which}.mass", b["mass"], "must be a finite number > 0")
    for k in ("water_fraction", "core_fraction"):
        if not 0.0 <= out[k] <= 1.0:
            raise ConfigError(None, f"collision[{cid}].{which}.{k}", b[k], "must be in [0, 1]")
    if out["water_fraction"] + out["core_fraction"] > 1.0 + 1e-12:
        raise ConfigError(None, f"collision[{cid}].{which}.water_fraction", b["water_fraction"],
                          f"water_fraction + core_fraction = {out['water_fraction'] + out['core_fraction']:.6g} > 1")
    for k in ("x", "v"):
        if out[k].shape != (3,) or not np.all(np.isfinite(out[k])):
            raise ConfigError(None, f"collision[{cid}].{which}.{k}", b[k], "must be 3 finite numbers")
    out["name"] = str(b.get("name", which))
    return out


def layer_fractions(core_fraction: float, water_fraction: float) -> list[tuple[str, float]]:
    """(material, mass fraction) from the centre out, zero-mass layers left out."""
    rock = max(0.0, 1.0 - core_fraction - water_fraction)
    return [(m, f) for m, f in ((CORE, core_fraction), (ROCK, rock), (ICE, water_fraction)) if f > 0.0]


def water_layer_thickness(mass: float, layers: list[tuple[str, float]]) -> float:
    """Thickness of the outermost layer if it is water ice (0 otherwise), materials at ρ₀: R − R_in."""
    if not layers or layers[-1][0] != ICE:
        return 0.0
    inner = layers[:-1]
    f_in = sum(f for _, f in inner)
    r_in = sph_radius(mass * f_in, [(m, f / f_in) for m, f in inner]) if f_in > 0.0 else 0.0
    return sph_radius(mass, layers) - r_in


def _spacing(r_t: float, r_p: float, s: dict) -> float:
    """Δ = ((V_t + V_p)/N)^(1/3), refined for ``min_projectile_particles`` up to 4 N (module docstring)."""
    vol_t, vol_p = 4.0 / 3.0 * math.pi * r_t**3, 4.0 / 3.0 * math.pi * r_p**3
    n = s["n_particles"]
    spacing = ((vol_t + vol_p) / n) ** (1.0 / 3.0)
    fine = (vol_p / s["min_projectile_particles"]) ** (1.0 / 3.0)
    if fine < spacing:
        spacing = max(fine, ((vol_t + vol_p) / (4 * n)) ** (1.0 / 3.0))
    return spacing


def sph_radius(mass: float, layers: list[tuple[str, float]]) -> float:
    """R = (3 M / (4 π ρ̄))^(1/3), 1/ρ̄ = Σ f_k / ρ₀,k (materials at their reference density)."""
    inv_rho = sum(f / load_material(m).rho0 for m, f in layers)
    return (3.0 * mass * inv_rho / (4.0 * math.pi)) ** (1.0 / 3.0)


def central_pressure(mass: float, radius: float, G: float = G_SI) -> float:
    """P_c = 3 G M² / (8 π R⁴), the central pressure of a uniform self-gravitating sphere."""
    return 3.0 * G * mass * mass / (8.0 * math.pi * radius**4)


def strength_on(target_mass: float, target_radius: float, outer_material: str) -> bool:
    """The ``strength = "auto"`` rule: P_c(target) < STRENGTH_FACTOR × σ_t(outer material)."""
    return central_pressure(target_mass, target_radius) < STRENGTH_FACTOR * TENSILE_STRENGTH[outer_material]


# ---------------------------------------------------------------------------------------------- scenario
def _fmt(x: float) -> str:
    return f"{x:.6g}"


def collision_scenario(collision: dict, settings: dict | None = None) -> tuple[str, dict]:
    """The scenario TOML text of a collision and what was derived (radii, spacing, times, strength)."""
    s = _settings(settings)
    t, p = _body(collision, "target"), _body(collision, "projectile")
    cid = collision.get("id", "?")
    v_imp = float(collision.get("v_imp", float("nan")))
    angle = float(collision.get("angle_deg", float("nan")))
    if not (math.isfinite(v_imp) and v_imp > 0):
        raise ConfigError(None, f"collision[{cid}].v_imp", collision.get("v_imp"), "must be a finite number > 0")
    if not (math.isfinite(angle) and 0.0 <= angle < 90.0):
        raise ConfigError(None, f"collision[{cid}].angle_deg", collision.get("angle_deg"), "must be in [0, 90)")
    lay_t = layer_fractions(t["core_fraction"], t["water_fraction"])
    lay_p = layer_fractions(p["core_fraction"], p["water_fraction"])
    r_t, r_p = sph_radius(t["mass"], lay_t), sph_radius(p["mass"], lay_p)
    # a water layer thinner than TRACER_THICKNESS spacings becomes a tracer (module docstring)
    spacing0 = _spacing(r_t, r_p, s)
    tracer = {}
    for key, b, lay in (("target", t, lay_t), ("projectile", p, lay_p)):
        thick = water_layer_thickness(b["mass"], lay)
        if 0.0 < thick < TRACER_THICKNESS * spacing0 and len(lay) > 1:
            tracer[key] = b["water_fraction"]
    if "target" in tracer:
        lay_t = layer_fractions(t["core_fraction"], 0.0)
        r_t = sph_radius(t["mass"], lay_t)
    if "projectile" in tracer:
        lay_p = layer_fractions(p["core_fraction"], 0.0)
        r_p = sph_radius(p["mass"], lay_p)
    vol_t, vol_p = 4.0 / 3.0 * math.pi * r_t**3, 4.0 / 3.0 * math.pi * r_p**3
    n = s["n_particles"]
    spacing = _spacing(r_t, r_p, s)
    n_est = (vol_t + vol_p) / spacing**3   # particles of the cubic lattices, to within the surface layer
    m_tot = t["mass"] + p["mass"]
    contact = r_t + r_p
    separation = spacing
    mu = G_SI * (t["mass"] + p["mass"])
    if v_imp**2 - 2.0 * mu / (r_t + r_p) + 2.0 * mu / (r_t + r_p + separation) <= 0.0:
        separation = 0.0    # a slow, bound approach that does not reach one spacing apart: start at contact
    t_cross = contact / v_imp
    t_ff = math.sqrt(contact**3 / (G_SI * m_tot))
    t_contact = separation / v_imp          # an upper bound: gravity speeds up the approach
    end_time = t_contact + s["end_time_factor"] * (t_cross + t_ff)
    outer = lay_t[-1][0]
    strength = strength_on(t["mass"], r_t, outer) if s["strength"] == "auto" else bool(s["strength"])
    scheme = s["scheme"] if s["scheme"] != "auto" else ("rk2_adaptive" if strength else "leapfrog")

    materials = {}
    for m in sorted({m for m, _ in lay_t + lay_p}):
        mat = load_material(m)
        if strength and mat.has_strength:
            continue
        a = getattr(mat, "till_A", 0.0) or mat.K
        materials[m] = {"has_strength": False, "p_min": -TENSILE_STRENGTH[m],
                        "cs_min": float(f"{math.sqrt(a / (4.0 * mat.rho0)):.6g}")}

    def body(name, lay, radius):
        d = {"name": name, "material": lay[0][0] if len(lay) == 1 else lay[-1][0],
             "shape": {"type": "sphere", "radius": radius}, "flaws": bool(strength)}
        if s["relax"]:
            d["hydrostatic"] = True
        if len(lay) > 1:
            d["layers"] = [{"material": m, "mass_fraction": f} for m, f in lay[:-1]] + [{"material": lay[-1][0]}]
        if name in tracer:
            d["water_tracer"] = tracer[name]
        return d

    data = {
        "simulation": {"name": "collision", "dim": 3, "end_time": end_time, "output_interval": end_time / 10.0,
                       "max_steps": s["max_steps"]},
        "sph": {"kernel": "cubic_spline", "density": "continuity", "sml_factor": 1.3},
        "integrator": {"scheme": scheme},
        "gravity": {"enabled": True, "method": "direct" if n_est <= s["direct_gravity_max"] else "tree",
                    "theta": float(s["theta"]), "G": G_SI},
        "setup": {"spacing": spacing, "allow_overlap": separation == 0.0},
        "materials": materials,
        "bodies": [body("target", lay_t, r_t), body("projectile", lay_p, r_p)],
        "impact": {"projectile": "projectile", "target": "target", "speed": v_imp, "angle_deg": angle,
                   "separation": separation},
    }
    if s["relax"] is True:
        data["relax"] = {"per_body": True, "damping": RELAX_DAMPING_STRENGTH if strength else RELAX_DAMPING_FLUID,
                         "max_steps": int(s["relax_max_steps"])}
    derived = {"r_target": r_t, "r_projectile": r_p, "spacing": spacing, "separation": separation,
               "t_cross": t_cross, "t_ff": t_ff, "end_time": end_time, "strength": strength, "scheme": scheme,
               "central_pressure_target": central_pressure(t["mass"], r_t), "layers_target": lay_t,
               "layers_projectile": lay_p, "water_tracer": tracer, "settings": s}
    v_esc = math.sqrt(2.0 * G_SI * m_tot / contact)
    head = [
        "# SPH collision generated by taisph.parallel.sph_collision.resolve_sph (rules in its docstring).",
        f"# target:     M = {_fmt(t['mass'])} kg, layers {lay_t} (mass fractions), SPH radius {_fmt(r_t)} m",
        f"# projectile: M = {_fmt(p['mass'])} kg, layers {lay_p}, SPH radius {_fmt(r_p)} m",
        *([f"# water as a tracer on the outermost layer (thinner than {TRACER_THICKNESS:g} spacing): "
           + ", ".join(f"{k} {_fmt(v)}" for k, v in tracer.items())] if tracer else []),
        f"# impact: v_imp = {_fmt(v_imp)} m/s = {_fmt(v_imp / v_esc)} v_esc (v_esc = {_fmt(v_esc)} m/s of the SPH "
        f"radii), angle {_fmt(angle)} deg",
        *([f"# bodies: {RELAX_TEXT[s['relax']]}"] if s["relax"] else []),
        f"# resolution: spacing {_fmt(spacing)} m (about {n} particles split by volume)",
        f"# end time: t_contact + {s['end_time_factor']} (t_cross + t_ff) = {_fmt(end_time)} s "
        f"(t_cross = {_fmt(t_cross)} s, t_ff = {_fmt(t_ff)} s)",
        f"# strength: {'on' if strength else 'off'} (target central pressure {_fmt(derived['central_pressure_target'])}"
        f" Pa vs {STRENGTH_FACTOR:g} x tensile strength of {outer}, {_fmt(TENSILE_STRENGTH[outer])} Pa; "
        f"setting {s['strength']!r})",
        f"# time integration: {scheme} (setting {s['scheme']!r})",
        "",
    ]
    return "\n".join(head) + tomli_w.dumps(data), derived


RELAX_TEXT = {False: "uniform lattices at zero pressure (settings.relax = false)",
              "hydrostatic": "on their layered hydrostatic profiles (settings.relax = \"hydrostatic\")",
              True: "on their layered hydrostatic profiles, each relaxed alone ([relax] per_body = true)"}


def scenario_hash(text: str) -> str:
    """The directory name of a generated scenario: the first 16 hex digits of SHA-256 of its text."""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------------------------- geometry
def contact_state(m_p: float, m_t: float, r_p: float, r_t: float, v_imp: float, angle_deg: float,
                  separation: float, G: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Relative position x_p − x_t and velocity v_p − v_t at contact, in the set-up's frame.

    The set-up (:func:`impact_geometry`) starts the pair on the two-body orbit at centre distance
    r_p + r_t + separation; the contact point is the same conic at r = r_p + r_t, reached before
    pericentre: with the eccentricity vector e = (u × h)/μ − d̂, the semi-latus rectum p = |h|²/μ and
    cos f = (p/r − 1)/|e| (f < 0 on the way in), r = r (cos f ê + sin f q̂) and
    u = √(μ/p) (−sin f ê + (|e| + cos f) q̂), q̂ = ĥ × ê (perifocal frame, e.g. Murray & Dermott 1999 §2.5).
    """
    x_p, v_p, x_t, v_t = impact_geometry(m_p, m_t, r_p, r_t, v_imp, angle_deg=angle_deg, separation=separation,
                                         dim=3, G=G)
    d0, u0 = x_p - x_t, v_p - v_t
    contact = r_p + r_t
    h = np.cross(d0, u0)
    hn = float(np.linalg.norm(h))
    if G is None or separation == 0.0:
        return d0, u0
    if hn <= 1e-12 * np.linalg.norm(d0) * max(np.linalg.norm(u0), 1e-300):   # head-on: a straight line
        dhat = d0 / np.linalg.norm(d0)
        return contact * dhat, -v_imp * dhat
    mu = G * (m_p + m_t)
    evec = np.cross(u0, h) / mu - d0 / np.linalg.norm(d0)
    e = float(np.linalg.norm(evec))
    p = hn * hn / mu
    ehat = evec / e
    qhat = np.cross(h / hn, ehat)
    cos_f = min(1.0, max(-1.0, (p / contact - 1.0) / e))
    f = -math.acos(cos_f)
    d = contact * (math.cos(f) * ehat + math.sin(f) * qhat)
    u = math.sqrt(mu / p) * (-math.sin(f) * ehat + (e + math.cos(f)) * qhat)
    return d, u


def _triad(d: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rows û, n̂, û × n̂ (module docstring)."""
    uhat = u / np.linalg.norm(u)
    n = d - (d @ uhat) * uhat
    if np.linalg.norm(n) <= 1e-9 * np.linalg.norm(d):
        ref = np.array([0.0, 0.0, 1.0]) if abs(uhat[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        n = np.cross(ref, uhat)
    n = n / np.linalg.norm(n)
    return np.array([uhat, n, np.cross(uhat, n)])


def frame_rotation(d_setup: np.ndarray, u_setup: np.ndarray, d_helio: np.ndarray, u_helio: np.ndarray
                   ) -> np.ndarray:
    """The rotation matrix R with R @ a_setup = a_helio: the contact triads of both frames matched."""
    return _triad(d_helio, u_helio).T @ _triad(d_setup, u_setup)


# ---------------------------------------------------------------------------------------------- outcome
def _regime(masses: list[float], m_t: float, m_p: float) -> str:
    m_tot = m_t + m_p
    m1 = masses[0] if masses else 0.0
    m2 = masses[1] if len(masses) > 1 else 0.0
    if m1 >= 0.95 * m_tot:
        return "merging"
    if m1 > m_t:
        return "partial accretion"
    if m2 >= 0.5 * m_p:
        return "hit-and-run"
    if m1 >= 0.1 * m_tot:
        return "erosion"
    return "super-catastrophic"


def resolve_sph(collision: dict, collisions_dir: str | Path, settings: dict | None = None) -> dict:
    """Generate, run (or reuse / resume) and analyse the SPH run of one collision; the outcome dict of the
    loop's contract (module docstring), in the heliocentric axes, relative to the pair's centre of mass."""
    wall0 = time.perf_counter()
    text, derived = collision_scenario(collision, settings)
    s = derived["settings"]
    folder = Path(collisions_dir) / scenario_hash(text)
    folder.mkdir(parents=True, exist_ok=True)
    scen = folder / "scenario.toml"
    if not scen.is_file() or scen.read_text() != text:
        atomic_write_text(scen, text)
    with exclusive(folder / "run", wait=True):   # the run, its analysis and the outcome file: one process
        return _outcome(collision, folder, scen, derived, s, wall0)


def _outcome(collision: dict, folder: Path, scen: Path, derived: dict, s: dict, wall0: float) -> dict:
    run = run_scenario(scen, folder / "run", require_end=False)
    res = analyse_run(folder / "run", "last", float(s["linking_length"]))
    agg, tot = res.aggregates, res.fragments.totals
    names = list(agg.material_names)
    core_col = names.index(CORE) if CORE in names else None
    rho0 = np.array([load_material(m).rho0 for m in names])

    t, p = _body(collision, "target"), _body(collision, "projectile")
    d_setup, u_setup = contact_state(p["mass"], t["mass"], derived["r_projectile"], derived["r_target"],
                                     float(collision["v_imp"]), float(collision["angle_deg"]),
                                     derived["separation"], G_SI)
    rot = frame_rotation(d_setup, u_setup, p["x"] - t["x"], p["v"] - t["v"])
    x_com, v_com = tot.x[0], tot.v[0]

    def core(row):
        return float(row[core_col]) if core_col is not None else 0.0

    remnants, debris = [], []
    for a in range(len(agg)):
        if int(agg.n_particles[a]) >= s["min_particles"]:
            mm = agg.material_mass[a]
            remnants.append({"mass": float(agg.mass[a]), "x": (rot @ (agg.x[a] - x_com)).tolist(),
                             "v": (rot @ (agg.v[a] - v_com)).tolist(), "water_mass": float(agg.water_mass[a]),
                             "core_mass": core(mm), "radius": (3.0 / (4.0 * math.pi) * float((mm / rho0).sum()))
                             ** (1.0 / 3.0), "spin": (rot @ agg.spin[a]).tolist(),
                             "particles": int(agg.n_particles[a])})
        else:
            debris.append(a)
    m_all = float(tot.mass[0])
    m_rem = sum(r["mass"] for r in remnants)
    debris_mass = m_all - m_rem if debris else 0.0
    d_idx = np.asarray(debris, dtype=int)
    if debris:
        md = agg.mass[d_idx]
        dmm = agg.material_mass[d_idx].sum(axis=0)
        d_water = float(agg.water_mass[d_idx].sum())
        debris_x = rot @ ((md[:, None] * (agg.x[d_idx] - x_com)).sum(axis=0) / md.sum())
        debris_v = rot @ ((md[:, None] * (agg.v[d_idx] - v_com)).sum(axis=0) / md.sum())
    else:
        dmm = np.zeros(len(names))
        d_water = 0.0
        debris_x = debris_v = np.zeros(3)
    remnants.sort(key=lambda r: -r["mass"])
    outcome = {
        "model": "sph", "regime": _regime([r["mass"] for r in remnants], t["mass"], p["mass"]),
        "remnants": remnants,
        "debris_mass": debris_mass, "debris_water": d_water, "debris_core": core(dmm),
        "debris_x": debris_x.tolist(), "debris_v": debris_v.tolist(),
        "run_dir": str(folder / "run"), "scenario": str(scen), "particles": int(run["n_particles"]),
        "wall_s": time.perf_counter() - wall0, "sph_wall_s": float(run["sph_wall_s"]) if "sph_wall_s" in run
        else 0.0, "state": run["state"], "steps": int(run["steps"]), "t_end_s": float(run["t_end"]),
        "complete": bool(run["complete"]), "strength": derived["strength"], "spacing": derived["spacing"],
        "r_target": derived["r_target"], "r_projectile": derived["r_projectile"],
        "n_fragments": int(res.summary["n_fragments"]), "energy_error": float(run["conservation"]["energy"]),
    }
    atomic_write_text(folder / "outcome_setup_frame.json",
                      json.dumps({"summary": res.summary, "run": run, "derived": {
                          k: v for k, v in derived.items() if k != "settings"}}, indent=1, default=str))
    return outcome


__all__ = ["DEFAULTS", "collision_scenario", "contact_state", "frame_rotation", "resolve_sph", "scenario_hash",
           "strength_on"]
