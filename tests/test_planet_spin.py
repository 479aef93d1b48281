"""Spinning planets (taisph.setup.planet, ``spin_period``): WoMa's SpinPlanet profile and its spheroidal
particle placement, the body in rigid rotation v = Ω × r.

All need WoMa (tables, numba compilation, the spin iteration: minutes on a busy 2-core machine) and are
``slow``; the module's profiles are built once into its own cache (``table_cache``) and reused.  The
body: the small SESAME planet of tests/test_planet.py (iron core 3·10²² kg under a basalt mantle
7·10²² kg, R ≈ 1890 km, Keplerian period at its surface 1.75 h), spun with a 4 h period.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from taisph.errors import ConfigError
from taisph.materials import load_material
from taisph.setup.bodies import rotation_matrix
from taisph.setup.planet import build_planet
from taisph.simulation import Simulation

from .helpers import planet_toml

pytestmark = pytest.mark.slow

M_CORE, M_MANTLE = 3.0e22, 7.0e22
PERIOD = 4.0 * 3600.0
SPEC = {"type": "planet", "surface_temperature": 1500.0,
        "layers": [{"material": "iron_sesame", "mass": M_CORE, "T_rho": "power=0"},
                   {"material": "basalt_sesame", "mass": M_MANTLE, "T_rho": "power=0"}]}


def _mats():
    return [load_material("basalt_sesame"), load_material("iron_sesame")]


def test_spinning_planet_profile_and_particles(table_cache):
    pytest.importorskip("woma")
    sphere = build_planet(SPEC, 1000, _mats(), "basalt_sesame", h_factor=1.3, seed=3)
    pb = build_planet(dict(SPEC, spin_period=PERIOD), 2000, _mats(), "basalt_sesame", h_factor=1.3, seed=3)
    prof, body = pb.profile, pb.particles
    R = sphere.profile.radius
    print(f"R {R:.5g}  R_eq {prof.equatorial_radius:.5g}  R_po {prof.polar_radius:.5g}  M {prof.mass:.5g} "
          f"layers {prof.layer_masses}  L {prof.angular_momentum:.5g}  n {body.n}")
    # WoMa keeps the layer masses of the spherical planet to its tolerance (1 %)
    np.testing.assert_allclose(prof.layer_masses, [M_CORE, M_MANTLE], rtol=0.015)
    np.testing.assert_allclose(body.layer_masses(), [M_CORE, M_MANTLE], rtol=0.02)
    assert body.mass == pytest.approx(prof.mass, rel=2e-3)
    # oblate: equatorial > spherical > polar radius (profile), and the particles fill the spheroid
    assert prof.equatorial_radius > 1.02 * R and prof.polar_radius < 0.97 * R
    x = body.x - body.com
    s = np.hypot(x[:, 0], x[:, 1])
    assert s.max() < prof.equatorial_radius and np.abs(x[:, 2]).max() < prof.polar_radius
    assert s.max() > 0.9 * prof.equatorial_radius and np.abs(x[:, 2]).max() > 0.9 * prof.polar_radius
    assert np.quantile(s, 0.99) > np.quantile(np.abs(x[:, 2]), 0.99) * 1.05
    # the flattening of a centrally condensed spinning body (Darwin-Radau, first order in f): with
    # C = I/(M R_eq²) and q = Ω² R_eq³/(G M), C = 2/3 (1 - 2/5 sqrt(5q/(2f) - 1)).  At f ≈ 0.2 the first order
    # overestimates f: by 18 % for the Maclaurin spheroid of f = 0.2 (exact figure against 5q/4).  Measured
    # f = 0.202 = 0.82 f_DR; WoMa's uncorrected spheroid potential gave 0.097 = 0.40 f_DR (taisph.setup.spheroids)
    f = 1 - prof.polar_radius / prof.equatorial_radius
    q = (2 * math.pi / PERIOD) ** 2 * prof.equatorial_radius**3 / (6.674e-11 * prof.mass)
    c = prof.moment_of_inertia / (prof.mass * prof.equatorial_radius**2)
    f_dr = 2.5 * q / (1 + 6.25 * (1 - 1.5 * c) ** 2)
    print(f"f {f:.4f}  f_DR {f_dr:.4f}  q {q:.4f}  C {c:.4f}")
    assert 0.7 < f / f_dr < 1.0
    # equal masses (taisph's recount of WoMa's spheroidal shells; WoMa's own had rms 1.4 %), n as asked
    assert np.ptp(body.m) == 0.0 and body.n == pytest.approx(2000, rel=0.01)
    # rigid rotation about z, and L = I Ω as WoMa's profile's to the placement's error (measured -0.6 %)
    omega = 2 * math.pi / PERIOD
    np.testing.assert_allclose(body.v, np.cross([0.0, 0.0, omega], x), rtol=0, atol=1e-9 * omega * R)
    L = (body.m[:, None] * np.cross(x, body.v)).sum(0)
    inertia = (body.m * s**2).sum()
    assert L[2] == pytest.approx(inertia * omega, rel=1e-10)
    assert L[2] == pytest.approx(prof.angular_momentum, rel=0.02)
    assert np.hypot(L[0], L[1]) < 1e-3 * L[2]
    assert np.linalg.norm((body.m[:, None] * body.v).sum(0) / body.mass) < 1e-9 * omega * R
    # a rotation turns the spin axis with the body
    tilted = build_planet(dict(SPEC, spin_period=PERIOD), 2000, _mats(), "basalt_sesame", h_factor=1.3, seed=3,
                          rotation=[0.0, 90.0, 0.0])
    xt = tilted.particles.x - tilted.particles.com
    Lt = (tilted.particles.m[:, None] * np.cross(xt, tilted.particles.v)).sum(0)
    np.testing.assert_allclose(Lt, rotation_matrix([0.0, 90.0, 0.0], 3) @ L, rtol=0, atol=1e-9 * L[2])
    assert Lt[0] == pytest.approx(L[2], rel=1e-9)


def test_spin_too_fast_is_refused(table_cache):
    pytest.importorskip("woma")
    build_planet(SPEC, 1000, _mats(), "basalt_sesame", h_factor=1.3, seed=3)   # the sphere, cached
    with pytest.raises(ConfigError, match=r"shape.spin_period.*too fast to be bound.*Keplerian"):
        build_planet(dict(SPEC, spin_period=3000.0), 1000, _mats(), "basalt_sesame", h_factor=1.3)
    # above the Keplerian period at the spherical radius, but WoMa's spinning body cannot hold its mass
    with pytest.raises(ConfigError, match=r"shape.spin_period.*too fast to be bound"):
        build_planet(dict(SPEC, spin_period=2.5 * 3600.0), 1000, _mats(), "basalt_sesame", h_factor=1.3)
    with pytest.raises(ConfigError, match=r"spin_period.*not both"):
        build_planet(dict(SPEC, spin_period=PERIOD), 1000, _mats(), "basalt_sesame", h_factor=1.3,
                     spin=[0.0, 0.0, 1e-4])


def test_cli_refuses_a_bad_spin_period_in_one_line(table_cache, tmp_path):
    pytest.importorskip("woma")
    build_planet(SPEC, 1000, _mats(), "basalt_sesame", h_factor=1.3, seed=3)   # the sphere, cached
    for period, reason in (("-3600.0", "must be > 0"), ("3000.0", "too fast to be bound")):
        path = tmp_path / "spin.toml"
        path.write_text(planet_toml("planet_spin", 1.0, period))
        r = subprocess.run([sys.executable, "-m", "taisph", "run", str(path), "--out", str(tmp_path / "run"),
                            "--threads", "1", "--quiet"], capture_output=True, text=True, timeout=900)
        assert r.returncode == 2, r.stderr
        lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("[Taichi]")]
        assert len(lines) == 1 and "bodies.0.shape.spin_period" in lines[0] and reason in lines[0], r.stderr
        assert "Traceback" not in r.stderr


def _shape(a):
    """Mass-weighted 90 % quantiles of the cylindrical radius and of |z| about the centre of mass, the
    central density (mean of the 20 innermost particles) and L_z."""
    m = a["m"]
    x = a["x"] - (m[:, None] * a["x"]).sum(0) / m.sum()
    v = a["v"] - (m[:, None] * a["v"]).sum(0) / m.sum()

    def q90(y):
        o = np.argsort(y)
        return float(np.interp(0.9, np.cumsum(m[o]) / m.sum(), y[o]))

    r = np.linalg.norm(x, axis=1)
    return (q90(np.hypot(x[:, 0], x[:, 1])), q90(np.abs(x[:, 2])), float(a["rho"][np.argsort(r)[:20]].mean()),
            float((m * np.cross(x, v)[:, 2]).sum()))


def test_spinning_planet_stays_near_equilibrium(table_cache, tmp_path):
    """Three sound-crossing times 2R/c̄ of a 1000-particle planet spun at 4 h (no relaxation): L_z is kept,
    and the central density, the equatorial and the polar extent (90 % mass quantiles of the cylindrical
    radius and of |z|) drift little, as the same planet's do without spin (measured -0.8 % and -0.7 % for
    the extents: SEAGen's unrelaxed shells settling).  Measured with spin: +0.3 %, -0.45 %, ρ_c +1.2 %
    (with WoMa's unequal particle masses: +0.2 %, -1.1 %, +1.7 %); bound 3 %.  With WoMa's uncorrected spheroid potential (taisph.setup.spheroids) the profile was that
    of a point-mass (Roche) body, flattening 0.097 instead of 0.202, and the SPH body went on flattening:
    polar extent -10.5 %, equatorial +4.1 % in the same time."""
    pytest.importorskip("woma")
    path = tmp_path / "planet.toml"
    path.write_text(planet_toml("planet_spin", 1.0, PERIOD))
    sim = Simulation.from_file(path)
    a0 = sim.arrays()
    s0, z0, rhoc0, L0 = _shape(a0)
    R = np.linalg.norm(a0["x"] - a0["x"].mean(0), axis=1).max()
    t_cross = 2 * R / float(np.average(a0["soundspeed"], weights=a0["m"]))
    sim.advance_to(3.0 * t_cross)
    s1, z1, rhoc1, L1 = _shape(sim.arrays())
    print(f"t_cross {t_cross:.0f} s; s90 {s0:.4g} -> {s1:.4g}, z90 {z0:.4g} -> {z1:.4g}, "
          f"rho_c {rhoc0:.4g} -> {rhoc1:.4g}, L_z {L0:.4g} -> {L1:.4g}")
    assert s0 > 1.05 * z0
    assert abs(L1 / L0 - 1) < 1e-3                      # measured 3e-6
    assert abs(rhoc1 / rhoc0 - 1) < 0.05                # measured +1.2 %
    assert abs(s1 / s0 - 1) < 0.03                      # measured +0.3 %
    assert abs(z1 / z0 - 1) < 0.03                      # measured -0.45 %
    assert abs((s1 / z1) / (s0 / z0) - 1) < 0.03        # measured +0.7 %


# the three-layer body of tests/test_planet.py (iron core, basalt mantle, water ocean; 10²³ kg), spun at 6 h
SPEC3 = {"type": "planet", "surface_temperature": 300.0, "surface_pressure": 1.0e8, "mass": 1.0e23,
         "layers": [{"material": "iron_sesame", "radius": 8.0e5, "T_rho": "power=0"},
                    {"material": "basalt_sesame", "radius": 1.7e6, "T_rho": "power=0"},
                    {"material": "water_sesame", "T_rho": "power=0"}]}


def test_spinning_three_layer_planet(table_cache):
    """WoMa 1.5 spins three layers without keeping their masses, and mislabels them (taisph.setup.
    spheroids._sorted_boundaries); taisph iterates the spherical radii until the spun layers have the
    spherical planet's masses (to SPIN_MASS_TOL, 0.5 %).  The flattening lies between the first-order
    limits of a point-mass (q/2) and a homogeneous (5q/4) body, q = Ω² R_eq³ / (G M)."""
    pytest.importorskip("woma")
    mats = [load_material("water_sesame"), load_material("basalt_sesame"), load_material("iron_sesame")]
    sphere = build_planet(SPEC3, 1000, mats, "water_sesame", h_factor=1.3, seed=3).profile
    period = 6.0 * 3600.0
    pb = build_planet(dict(SPEC3, spin_period=period), 2000, mats, "water_sesame", h_factor=1.3, seed=3)
    prof, body = pb.profile, pb.particles
    f = 1 - prof.polar_radius / prof.equatorial_radius
    q = (2 * math.pi / period) ** 2 * prof.equatorial_radius**3 / (6.674e-11 * prof.mass)
    print(f"3 layers spun: R {sphere.radius:.5g} R_eq {prof.equatorial_radius:.5g} R_po {prof.polar_radius:.5g} "
          f"f {f:.4f} q {q:.4f} layers {prof.layer_masses} sphere {sphere.layer_masses} "
          f"particles {body.layer_masses()} R_layer {prof.layer_radii}")
    np.testing.assert_allclose(prof.layer_masses, sphere.layer_masses, rtol=0.005)
    np.testing.assert_allclose(body.layer_masses(), prof.layer_masses, rtol=0.01)
    assert np.ptp(body.m) == 0.0
    assert [mats[int(np.unique(body.material[body.layer == k])[0])].name for k in range(3)] == \
        ["iron_sesame", "basalt_sesame", "water_sesame"]
    assert np.all(np.diff(prof.layer_radii) > 0) and prof.layer_radii[-1] == pytest.approx(prof.equatorial_radius)
    assert prof.equatorial_radius > sphere.radius > prof.polar_radius
    assert q / 2 < f < 1.25 * q
