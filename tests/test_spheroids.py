"""The nested-spheroid potential of spinning planets (taisph.setup.spheroids): the polar radii of the
spheroids, and the potential of a homogeneous spheroid against the Maclaurin spheroid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taisph.setup.spheroids import polar_radii, spheroid_potential

G = 6.67408e-11   # WoMa's G (woma.misc.glob_vars): the test compares with its own constant


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.01, 1.0), min_size=3, max_size=40), st.floats(0.05, 0.99))
def test_polar_radii_invert_a_strictly_decreasing_profile(steps, q):
    """On a strictly decreasing polar profile Z_i is the inverse interpolation of ρ_po at ρ_eq,i
    (np.interp on the increasing, reversed arrays): here ρ_po(z) = ρ_eq(z / q), so Z_i = q R_i."""
    rho = 1000.0 + np.cumsum(steps[::-1])[::-1]          # strictly decreasing, > 0
    r_eq = np.linspace(0.0, 1.0, rho.size)
    r_po = q * r_eq
    z = polar_radii(rho, r_po, rho)
    assert np.allclose(z, r_po, rtol=0, atol=1e-12)
    # off-grid densities: the same as np.interp on the reversed arrays
    mid = 0.5 * (rho[1:] + rho[:-1])
    assert np.allclose(polar_radii(mid, r_po, rho), np.interp(mid, rho[::-1], r_po[::-1]), atol=1e-12)


def test_polar_radii_plateaus_and_edges():
    r_po = np.linspace(0.0, 1.0, 11)
    rho_po = np.where(r_po <= 0.6 + 1e-12, 3000.0, 0.0)
    # a uniform body: the spheroid of density 3000 ends at the plateau's outer end
    assert polar_radii(np.array([3000.0]), r_po, rho_po)[0] == pytest.approx(0.6)
    # denser than the whole polar profile: no polar extent; at/below its outer value: the grid's edge
    assert polar_radii(np.array([4000.0]), r_po, rho_po)[0] == 0.0
    assert polar_radii(np.array([1500.0]), r_po, rho_po)[0] == pytest.approx(0.6 + 0.05)   # linear in the step
    positive = np.full(11, 10.0)
    assert polar_radii(np.array([5.0]), r_po, positive)[0] == 1.0


def _maclaurin_omega2(e: float, rho: float) -> float:
    """Ω² of the Maclaurin spheroid of eccentricity e (Chandrasekhar 1969, ch. 5, eq. 3)."""
    return math.pi * G * rho * (2.0 * math.sqrt(1 - e**2) * (3 - 2 * e**2) * math.asin(e) / e**3
                                - 6.0 * (1 - e**2) / e**2)


@pytest.mark.parametrize("e", [0.3, 0.6, 0.8])
def test_maclaurin_spheroid_has_a_constant_surface_potential(e):
    """A homogeneous oblate spheroid spinning at its Maclaurin Ω is a figure of equilibrium: the
    effective potential at the equator (r = R) equals the one at the pole (z = Z = R √(1 − e²)).  The
    tolerance 1e-7: WoMa's closed form takes its integral's upper limit at x = 10³⁰ (measured: 3e-9 of V);
    10 % off Ω the two differ by ≥ 1e-3 of V."""
    pytest.importorskip("woma")
    rho, radius, n = 3000.0, 2.0e6, 241
    r_eq = np.linspace(0.0, 1.2 * radius, n)
    k = int(np.argmin(np.abs(r_eq - radius)))
    radius = r_eq[k]
    z_semi = radius * math.sqrt(1 - e**2)
    r_po = np.linspace(0.0, 1.2 * radius, n)
    r_po[k] = z_semi                                   # the pole on the polar grid (grid stays increasing)
    r_po[:k] = np.linspace(0.0, z_semi, k + 1)[:-1]
    rho_eq = np.where(np.arange(n) <= k, rho, 0.0)
    rho_po = np.where(np.arange(n) <= k, rho, 0.0)
    omega = math.sqrt(_maclaurin_omega2(e, rho))
    period_h = 2.0 * math.pi / omega / 3600.0
    v_eq, v_po = spheroid_potential(r_eq, rho_eq, r_po, rho_po, period_h)
    scale = abs(v_po[k])
    assert abs(v_eq[k] - v_po[k]) < 1e-7 * scale
    # outside, on the equator: −G M / r [1 + (J₂ / 2)(R / r)²] with M = 4π/3 ρ R² Z and J₂ = e² / 5 for a
    # homogeneous spheroid; the J₄ term left out is < e⁴ / 20 (R / r)⁴ of it
    mass = 4.0 * math.pi / 3.0 * rho * radius**2 * z_semi
    r_out = r_eq[-1]
    v_grav_out = v_eq[-1] + 0.5 * (omega * r_out) ** 2
    v_j2 = -G * mass / r_out * (1.0 + e**2 / 10.0 * (radius / r_out) ** 2)
    assert v_grav_out == pytest.approx(v_j2, rel=e**4 / 20 * (radius / r_out) ** 4 + 1e-9)
    for f in (0.9, 1.1):
        v_eq2, v_po2 = spheroid_potential(r_eq, rho_eq, r_po, rho_po, period_h / f)
        assert abs(v_eq2[k] - v_po2[k]) > 1e-3 * scale
