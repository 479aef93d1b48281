"""Layered hydrostatic bodies (taisph.setup.profiles.layered_hydrostatic_profile and its placement) and the
per-body relaxation (taisph.setup.relax.relax_bodies, ``[relax] per_body = true``).

Tolerances.  Two incompressible layers: the solver (shooting in the enclosed mass, LSODA at rtol 1e-11,
tables integrated in r; tests/test_profile_solver.py) against the closed form, measured 1e-11 of p_c; bound
1e-9.  One layer against hydrostatic_profile: both run the same shooting on the same EOS table, so p_c, ρ_c
and the radius agree exactly (measured 0) and ρ(r) differs by the linear interpolation between their
radial grids of 2001 and 1001 rows (measured 6e-7); bounds 1e-7 (radius, ρ_c), 1e-6 (p_c) and 3e-6 (ρ(r)),
set for the former solver, whose two root findings on a mass made noisy at ~1e-8 by the kinks of the
tabulated, piecewise-linear EOS were 1e-7 apart in p_c for this compressible 3.7e23 kg basalt body.
Set-up masses are exact (the placement only moves particles): 1e-12.  Equilibrium and per-body relaxation:
see each test.
"""

import math

import numpy as np
import pytest

from taisph.config import validate_scenario
from taisph.errors import ConfigError
from taisph.materials.evaluate import evaluate_eos_derivatives
from taisph.materials.library import load_material
from taisph.setup.profiles import hydrostatic_profile, layered_hydrostatic_profile, layered_profile_from_rho_of_p
from taisph.setup.relax import relax_if_requested
from taisph.simulation import Simulation

G = 6.674e-11


def test_two_incompressible_layers_closed_form():
    rho1, rho2, a, R = 8000.0, 3000.0, 1.0e6, 2.0e6
    m1 = 4.0 / 3.0 * math.pi * rho1 * a**3
    m2 = 4.0 / 3.0 * math.pi * rho2 * (R**3 - a**3)
    prof = layered_profile_from_rho_of_p([lambda p: rho1, lambda p: rho2], [m1, m2], G)
    r = prof.r
    p_mantle = 4.0 / 3.0 * math.pi * G * rho2 * ((rho1 - rho2) * a**3 * (1.0 / np.maximum(r, a) - 1.0 / R)
                                                 + rho2 * (R**2 - r**2) / 2.0)
    p_a = 4.0 / 3.0 * math.pi * G * rho2 * ((rho1 - rho2) * a**3 * (1.0 / a - 1.0 / R) + rho2 * (R**2 - a**2) / 2)
    exact = np.where(prof.layer == 0, p_a + 2.0 / 3.0 * math.pi * G * rho1**2 * (a**2 - r**2), p_mantle)
    assert np.abs(prof.p - exact).max() < 1e-9 * prof.central_pressure
    assert prof.radius == pytest.approx(R, rel=1e-9)
    assert prof.interface_radii[0] == pytest.approx(a, rel=1e-9)
    assert prof.mass == pytest.approx(m1 + m2, rel=1e-9)
    # the density jumps at the interface, the pressure does not
    k = np.flatnonzero(np.diff(prof.layer))[0]
    assert prof.r[k] == prof.r[k + 1] and prof.p[k] == prof.p[k + 1]
    assert (prof.rho[k], prof.rho[k + 1]) == (rho1, rho2)


def test_one_layer_is_the_hydrostatic_profile():
    basalt = load_material("basalt")
    mass = 3.7e23
    one = hydrostatic_profile(basalt, mass, G)
    lay = layered_hydrostatic_profile([basalt], [mass], G)
    assert lay.radius == pytest.approx(one.radius, rel=1e-7)
    assert lay.central_density == pytest.approx(one.central_density, rel=1e-7)
    assert lay.central_pressure == pytest.approx(one.central_pressure, rel=1e-6)
    np.testing.assert_allclose(lay.density_at(one.r[:-1]), one.rho[:-1], rtol=3e-6)


def test_iron_core_basalt_mantle_profile():
    """p continuous, ρ on each side the inverse of its own EOS at that pressure, layer masses kept."""
    iron, basalt = load_material("iron"), load_material("basalt")
    mass = 3.7e23
    prof = layered_hydrostatic_profile([iron, basalt], [0.3 * mass, 0.7 * mass], G)
    k = np.flatnonzero(np.diff(prof.layer))[0]
    assert prof.p[k] == prof.p[k + 1] > 0.0
    for rho, mat in ((prof.rho[k], iron), (prof.rho[k + 1], basalt)):
        assert float(evaluate_eos_derivatives(rho, 0.0, mat)[0]) == pytest.approx(prof.p[k], rel=1e-4)
    assert prof.m[k] == pytest.approx(0.3 * mass, rel=1e-12)
    assert prof.mass == pytest.approx(mass, rel=1e-7)
    assert prof.rho[-1] == pytest.approx(basalt.rho0, rel=1e-12) and prof.rho[0] > iron.rho0
    assert np.all(np.diff(prof.p) <= 0.0)


def _layered(radius=5.0e5, spacing=1.0e5, strength=False, relax=None, **extra) -> dict:
    mats = {} if strength else {"basalt": {"has_strength": False, "p_min": -1.0e7, "cs_min": 1000.0},
                                "iron": {"has_strength": False, "p_min": -1.0e8, "cs_min": 1000.0}}
    cfg = {"simulation": {"dim": 3, "end_time": 1.0}, "gravity": {"enabled": True, "method": "direct", "G": G},
           "materials": mats,
           "bodies": [{"name": "ball", "material": "basalt", "shape": {"type": "sphere", "radius": radius},
                       "spacing": spacing, "hydrostatic": True, "flaws": False,
                       "layers": [{"material": "iron", "mass_fraction": 0.3}, {"material": "basalt"}], **extra}]}
    if relax is not None:
        cfg["relax"] = relax
    return cfg


def test_layered_placement_keeps_layers_and_masses():
    uniform = _layered()
    uniform["bodies"][0]["hydrostatic"] = False
    flat = Simulation(validate_scenario(uniform))
    sim = Simulation(validate_scenario(_layered()))
    m, mat, x, rho = (sim.state.get(k) for k in ("m", "mat", "x", "rho"))
    assert np.array_equal(m, flat.state.get("m")) and np.array_equal(mat, flat.state.get("mat"))
    names = [mt.name for mt in sim.materials]
    core = mat == names.index("iron")
    r = np.linalg.norm(x, axis=1)
    assert r[core].max() < r[~core].min()                      # nobody left its layer
    prof = layered_hydrostatic_profile([sim.materials[names.index("iron")], sim.materials[names.index("basalt")]],
                                       [m[core].sum(), m[~core].sum()], G)
    a = prof.interface_radii[0]
    assert r[core].max() <= a * (1 + 1e-9) and r[~core].max() <= prof.radius * (1 + 1e-9)
    np.testing.assert_allclose(rho[core], prof.density_at(r[core], 0), rtol=1e-9)
    np.testing.assert_allclose(rho[~core], prof.density_at(r[~core], 1), rtol=1e-9)
    assert rho[core].min() > sim.materials[names.index("iron")].rho0


def test_layered_hydrostatic_refuses_a_mixed_layer():
    cfg = _layered()
    cfg["bodies"][0]["layers"][0].update(mix_material="basalt", mix_fraction=0.2)
    with pytest.raises(ConfigError, match="layers.0"):
        Simulation(validate_scenario(cfg))


def _com(sim, b):
    st = {k: sim.state.get(k) for k in ("x", "v", "m", "body", "pid")}
    sel = st["body"] == b
    m = st["m"][sel]
    return (m[:, None] * st["x"][sel]).sum(0) / m.sum(), (m[:, None] * st["v"][sel]).sum(0) / m.sum()


def test_per_body_relaxation_keeps_centres_of_mass_and_impact():
    """Two small layered bodies (25 and 15 km, uniform layers, strength on, ~330 particles) on an [impact] course, relaxed
    each alone (30 damped steps: the test is of the bookkeeping, not of settling): the centres of mass and
    their velocities, so the impact speed and angle, are those of the unrelaxed set-up to round-off, and
    the bodies carry no internal motion beyond the damped residual."""
    cfg = _layered(radius=25e3, spacing=6e3, strength=True)
    ball = cfg["bodies"][0]
    ball["hydrostatic"] = False     # uniform layers: the same bookkeeping, without solving profiles
    small = dict(ball, name="small", shape={"type": "sphere", "radius": 15e3})
    cfg["bodies"] = [ball, small]
    cfg["impact"] = {"projectile": "small", "target": "ball", "speed": 200.0, "angle_deg": 45.0,
                     "separation": 6e3}
    plain = Simulation(validate_scenario(cfg))
    cfg["relax"] = {"per_body": True, "max_steps": 30}
    sim = Simulation(validate_scenario(cfg))
    report = relax_if_requested(sim)
    assert set(report.bodies) == {"ball", "small"} and report.steps == 60, report.summary()
    assert sim.t == 0.0 and sim.step_count == 0
    for b in (0, 1):
        x0, v0 = _com(plain, b)
        x1, v1 = _com(sim, b)
        np.testing.assert_allclose(x1, x0, rtol=0, atol=1e-12 * np.abs(x0).max())
        np.testing.assert_allclose(v1, v0, rtol=0, atol=1e-12 * 200.0)
    # internal motion about the body's centre of mass: the settled residual, ≪ the impact speed
    v = sim.state.get("v")
    body = sim.state.get("body")
    for b in (0, 1):
        assert np.abs(v[body == b] - _com(sim, b)[1]).max() < 1e-3 * 200.0
    # the particles moved (they relaxed) but every one stayed in its own body
    assert not np.array_equal(sim.state.get("x"), plain.state.get("x"))
    assert np.array_equal(sim.state.get("m"), plain.state.get("m"))


def _inner_and_rms(sim):
    x, m, rho = sim.state.get("x"), sim.state.get("m"), sim.state.get("rho")
    c = (m[:, None] * x).sum(0) / m.sum()
    r = np.linalg.norm(x - c, axis=1)
    inner = r < 0.35 * r.max()
    return float((m[inner] * rho[inner]).sum() / m[inner].sum()), float(np.sqrt((m * r**2).sum() / m.sum()))


@pytest.mark.slow
def test_relaxed_layered_body_stays_in_equilibrium():
    """A 25 km iron/basalt body (strength on, 268 particles) placed on its layered hydrostatic profile and
    relaxed alone (measured: settled after 221 steps): over 3 sound-crossing times R/c its inner density and
    rms radius stay put, while the same body from the uniform lattice, unrelaxed, rings with its whole
    self-compression.  (At 515 particles the iron/basalt interface, a 3x density jump, keeps a residual
    motion of ~0.5 v_ref that the damping does not remove: standard SPH's interface error.)"""
    radius = 25e3
    sim = Simulation(validate_scenario(_layered(radius=radius, spacing=6250.0, strength=True,
                                                relax={"per_body": True})))
    report = relax_if_requested(sim)
    assert report.settled, report.summary()
    c = math.sqrt(load_material("basalt").till_A / load_material("basalt").rho0)

    def drift(s):
        rho0, rms0 = _inner_and_rms(s)
        dev_rho = dev_r = 0.0
        for k in range(1, 7):
            s.advance_to(0.5 * k * radius / c)
            rho, rms = _inner_and_rms(s)
            dev_rho, dev_r = max(dev_rho, abs(rho / rho0 - 1.0)), max(dev_r, abs(rms / rms0 - 1.0))
        return dev_rho, dev_r

    relaxed = drift(sim)
    cfg = _layered(radius=radius, spacing=6250.0, strength=True)
    cfg["bodies"][0]["hydrostatic"] = False
    lattice = drift(Simulation(validate_scenario(cfg)))
    print(f"layered 25 km: relax {report.steps} steps; drift (inner rho, rms radius) relaxed {relaxed}, "
          f"lattice {lattice}")
    assert relaxed[0] < 0.1 * lattice[0] and relaxed[1] < 0.1 * lattice[1], (relaxed, lattice)
