"""The hydrostatic profile solver of :mod:`taisph.setup.profiles` (enclosed mass as the variable, secant and
chord iteration on p_c) against closed forms and against an independent solve with the radius as the variable.

Tolerances.  Incompressible layers: the right-hand sides are smooth, so the ODE meets its rtol (1e-11):
measured 1e-11 of p_c in p(r), 4e-12 of M in M(r), 5e-13 in the radii; bounds 1e-9 (the existing
closed-form test's) for all three.  A Tillotson basalt/ice body: the tabulated ρ(p) is piecewise linear,
and its kinks (~170 table points crossed here) make every adaptive solution noisy at ~1e-10 to 1e-9 (of
p_c, of M); the reference below (radius as the variable, DOP853 at rtol 1e-12, Brent on M(R) = M) and the
solver were measured 5e-10 apart in p_c, 6e-11 in the radii, 4e-10 of M in M(r), 1.2e-9 of p_c in p(r);
bounds 1e-8.  The mass errors in the message of an unbracketed p_c: for one incompressible layer
M(p = 0)/M − 1 = (p_c/p_c,0)^(3/2) − 1 exactly, and the solver interpolates p linearly in τ = m^(2/3), in
which p is linear here, so the three printed digits are exact.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from taisph.materials.library import load_material
from taisph.setup.profiles import TabulatedDensity, _rho_of_p_table, layered_profile_from_rho_of_p

G = 6.674e-11


def test_two_incompressible_layers_with_surface_pressure_closed_form():
    """ρ₁ inside r = a, ρ₂ out to R, held by p_surface at R: the module docstring's p(r) plus p_surface, and
    M(r) = (4π/3) ρ₁ r³ in the core, M₁ + (4π/3) ρ₂ (r³ − a³) in the mantle."""
    rho1, rho2, a, R, p_s = 8000.0, 3000.0, 1.0e6, 2.0e6, 1.0e8
    m1 = 4.0 / 3.0 * math.pi * rho1 * a**3
    m2 = 4.0 / 3.0 * math.pi * rho2 * (R**3 - a**3)
    prof = layered_profile_from_rho_of_p([lambda p: rho1, lambda p: rho2], [m1, m2], G, p_surface=p_s)
    r, core = prof.r, prof.layer == 0
    p_a = 4.0 / 3.0 * math.pi * G * rho2 * ((rho1 - rho2) * a**3 * (1.0 / a - 1.0 / R) + rho2 * (R**2 - a**2) / 2)
    p_mantle = 4.0 / 3.0 * math.pi * G * rho2 * ((rho1 - rho2) * a**3 * (1.0 / np.maximum(r, a) - 1.0 / R)
                                                 + rho2 * (R**2 - r**2) / 2.0)
    exact_p = p_s + np.where(core, p_a + 2.0 / 3.0 * math.pi * G * rho1**2 * (a**2 - r**2), p_mantle)
    exact_m = np.where(core, 4.0 / 3.0 * math.pi * rho1 * r**3, m1 + 4.0 / 3.0 * math.pi * rho2 * (r**3 - a**3))
    assert np.abs(prof.p - exact_p).max() < 1e-9 * prof.central_pressure
    assert np.abs(prof.m - exact_m).max() < 1e-9 * (m1 + m2)
    assert prof.radius == pytest.approx(R, rel=1e-9) and prof.interface_radii[0] == pytest.approx(a, rel=1e-9)
    assert prof.p[-1] == p_s and prof.m[-1] == m1 + m2


def test_unbracketed_central_pressure_reports_the_mass_errors():
    """One incompressible layer, p_c,0 = (2π/3) G ρ² R²: a p_c ≠ p_c,0 reaches p = 0 where it encloses
    (p_c/p_c,0)^(3/2) M, and the message gives those mass errors at both ends of the given range."""
    rho, R = 3000.0, 1.0e6
    mass = 4.0 / 3.0 * math.pi * rho * R**3
    p0 = 2.0 * math.pi / 3.0 * G * rho**2 * R**2
    with pytest.raises(ValueError, match=r"gives the mass .* \(mass errors -0\.875, -0\.646\)"):
        layered_profile_from_rho_of_p([lambda p: rho], [mass], G, p_range=(0.25 * p0, 0.5 * p0))
    with pytest.raises(ValueError, match=r"\(mass errors 1\.83, 4\.2\)"):
        layered_profile_from_rho_of_p([lambda p: rho], [mass], G, p_range=(2.0 * p0, 3.0 * p0))


def _radius_variable_reference(tables, layer_mass, p_guess, rtol=1e-12):
    """An independent solve: r as the variable, dp/dr = −G m ρ/r², dm/dr = 4π r² ρ (solve_ivp DOP853, ρ by
    np.interp in the same tables), the layers switched at the events m = M_≤k, the surface at the event
    p = 0; p_c by Brent's method on M(R) = M.  Returns p_c and the dense solution of every layer."""
    m_out = np.cumsum(layer_mass)
    mass = float(m_out[-1])
    laws = [lambda p, t=t: float(np.interp(p, t[0], t[1])) for t in tables]

    def surface(r, y):
        return y[0]

    surface.terminal, surface.direction = True, -1

    def integrate(p_c):
        rho_c = laws[0](p_c)
        r = 1e-7 * (3.0 * mass / (4.0 * math.pi * rho_c)) ** (1.0 / 3.0)
        y = [p_c - 2.0 * math.pi / 3.0 * G * rho_c**2 * r**2, 4.0 / 3.0 * math.pi * r**3 * rho_c]
        sols = []
        for k, law in enumerate(laws):
            def rhs(rr, yy, law=law):
                rho = law(yy[0])
                return [-G * yy[1] * rho / rr**2, 4.0 * math.pi * rr**2 * rho]

            def boundary(rr, yy, mk=m_out[k]):
                return yy[1] - mk

            boundary.terminal, boundary.direction = True, 1
            sol = solve_ivp(rhs, (r, 1e9 * r), y, method="DOP853", rtol=rtol,
                            atol=[1e-3 * rtol * p_c, 1e-3 * rtol * mass], dense_output=True,
                            events=[surface, boundary] if k < len(laws) - 1 else [surface])
            sols.append(sol)
            if len(sol.t_events[0]):
                return sols, float(sol.y_events[0][0][1])
            r, y = float(sol.t_events[1][0]), sol.y_events[1][0]
        raise AssertionError("the reference reached no surface")  # pragma: no cover

    p_c = brentq(lambda pc: integrate(pc)[1] / mass - 1.0, 0.5 * p_guess, 2.0 * p_guess, rtol=1e-14)
    return p_c, integrate(p_c)[0]


def test_tillotson_basalt_ice_body_against_the_radius_variable_solve():
    """A 1e22 kg body, 70 % basalt under 30 % water ice (Tillotson, u = 0, compressed to p_c/A ≈ 0.03):
    p_c, the interface and surface radii, M(r) and p(r) on the profile's radii agree with the reference."""
    basalt, ice = load_material("basalt"), load_material("ice")
    mass = 1.0e22
    layer_mass = np.array([0.7 * mass, 0.3 * mass])
    vol = layer_mass[0] / basalt.rho0 + layer_mass[1] / ice.rho0
    r_s = (3.0 * vol / (4.0 * math.pi)) ** (1.0 / 3.0)
    p_guess = 2.0 * math.pi / 3.0 * G * (mass / vol) ** 2 * r_s**2
    tables = [_rho_of_p_table(m, 0.0, 0.0, 40.0 * p_guess, 4001) for m in (basalt, ice)]
    prof = layered_profile_from_rho_of_p([TabulatedDensity(*t) for t in tables], layer_mass, G)
    p_c, sols = _radius_variable_reference(tables, layer_mass, p_guess)
    assert prof.central_pressure == pytest.approx(p_c, rel=1e-8)
    assert prof.interface_radii[0] == pytest.approx(sols[0].t_events[1][0], rel=1e-8)
    assert prof.radius == pytest.approx(sols[1].t_events[0][0], rel=1e-8)
    for k, sol in enumerate(sols):
        rows = prof.layer == k
        ref = sol.sol(np.clip(prof.r[rows], sol.t[0], sol.t[-1]))
        assert np.abs(prof.m[rows] - ref[1]).max() < 1e-8 * mass
        assert np.abs(prof.p[rows] - ref[0]).max() < 1e-8 * p_c
