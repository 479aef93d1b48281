"""The gravitational potential of a spinning planet's nested spheroids (the corrected step of WoMa's
spinning-profile iteration).

WoMa's SpinPlanet (Ruiz-Bonilla et al. 2021, MNRAS 500, 2861, Sect. 2.2) describes an axisymmetric body
by its equatorial and polar density profiles ρ_eq(r), ρ_po(z) and writes it as a sum of concentric
homogeneous oblate spheroids: spheroid i has the equatorial semi-axis R_i = r_eq,i, the density step
Δρ_i = ρ_eq,i − ρ_eq,i+1 and the polar semi-axis Z_i where the polar profile reaches the same density,

    Z_i = max { z : ρ_po(z) ≥ ρ_eq,i }        (ρ_po linear between its grid points),

so that the density at a point is the sum of the steps of the spheroids that contain it.  The
effective potential on the two axes is then

    V_eq(r) = Σ_i V_sph(r, 0; R_i, Z_i, Δρ_i) − ½ Ω² r²,      V_po(z) = Σ_i V_sph(0, z; R_i, Z_i, Δρ_i),

with V_sph the potential of a homogeneous oblate spheroid (Kellogg 1929, *Foundations of Potential
Theory*, ch. VII; Chandrasekhar 1969, *Ellipsoidal Figures of Equilibrium*, ch. 3), which WoMa
evaluates in ``woma.spin_funcs.utils_spin.V_grav_eq`` / ``V_grav_po``, and Ω = 2π / period.  WoMa then
finds the densities for which p(ρ) balances V on each axis, and iterates.

Why taisph replaces WoMa's step.  WoMa 1.5.0's ``spin_funcs.L1_spin.V_eq_po_from_rho`` (used for 1, 2
and 3 layers) finds Z_i with ``np.interp(rho_eq, rho_po, r_po)``.  ρ_po decreases outwards and np.interp
needs increasing abscissae: every Z_i comes out as the grid's edge (1.2 R), which V_grav_eq clips to
Z_i = R_i, so WoMa balances the pressure against the potential of *spherical* shells (the body's own
flattening does not enter its gravity).  The result is the flattening of a centrally condensed (Roche)
body, f ≈ m/2 with m = Ω² R³/(G M): 0.097 for the 10²³ kg test planet at 4 h, where the corrected
potential gives 0.202 — and the SPH body, which feels its real shape, went on flattening (measured in
tests/test_planet_spin.py).  :func:`polar_radii` is the interpolation done on the monotone profile;
:func:`corrected_spin` installs it for the duration of a SpinPlanet call, with a fix of WoMa's
3-layer bookkeeping (:func:`_sorted_boundaries`).  The potential of one
spheroid is checked in tests/test_spheroids.py against the Maclaurin spheroid, the exact figure of
equilibrium of a homogeneous rotating fluid: Ω² / (π G ρ) = 2 √(1 − e²) (3 − 2e²) asin(e) / e³ − 6 (1 − e²) / e²
(Chandrasekhar 1969, ch. 5, eq. 3), on whose surface the effective potential is constant.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import warnings

import numpy as np

#: Part of the profile cache key of spinning planets: profiles built with WoMa's uncorrected step differ.
POTENTIAL_VERSION = "taisph-spheroids-2"


def polar_radii(rho_eq: np.ndarray, r_po: np.ndarray, rho_po: np.ndarray) -> np.ndarray:
    """Z_i = max{z : ρ_po(z) ≥ ρ_eq,i} (module docstring) for a polar profile ``rho_po`` that does not
    increase along ``r_po``; linear between grid points; a plateau at ρ_eq,i gives its outer end.
    0 where ρ_eq,i exceeds the whole polar profile, the grid's edge where no grid density is below it."""
    rho_eq = np.asarray(rho_eq, dtype=float)
    x = np.asarray(rho_po, dtype=float)[::-1]            # non-decreasing
    z = np.asarray(r_po, dtype=float)[::-1]
    k = np.searchsorted(x, rho_eq, side="left")          # first index with x[k] >= rho_eq
    out = np.empty_like(rho_eq)
    inside = (k > 0) & (k < x.size)
    kk = k[inside]
    x0, x1, z0, z1 = x[kk - 1], x[kk], z[kk - 1], z[kk]
    w = np.where(x1 > x0, (rho_eq[inside] - x0) / np.where(x1 > x0, x1 - x0, 1.0), 1.0)
    out[inside] = z0 + w * (z1 - z0)
    out[k == 0] = z[0]
    out[k >= x.size] = 0.0
    return out


_COMPILED: dict[int, object] = {}


def _summed_potential(us):
    """The double sum of the module docstring, compiled with numba (WoMa's dependency) against ``us``'s
    single-spheroid potentials (WoMa recompiles, i.e. reloads, its modules when it loads new tables)."""
    key = id(us.V_grav_eq)
    if key not in _COMPILED:
        from numba import njit

        v_grav_eq, v_grav_po = us.V_grav_eq, us.V_grav_po

        @njit(cache=False)
        def summed(r_eq, rho_eq, r_po, z_semi, omega):   # pragma: no cover - numba-compiled
            v_eq = np.zeros(r_eq.shape[0])
            v_po = np.zeros(r_po.shape[0])
            for i in range(rho_eq.shape[0] - 1):
                if rho_eq[i] == 0.0:
                    break
                d_rho = rho_eq[i] - rho_eq[i + 1]
                if d_rho == 0.0:
                    continue
                for j in range(r_eq.shape[0]):
                    v_eq[j] += v_grav_eq(r_eq[j], r_eq[i], z_semi[i], d_rho)
                for j in range(r_po.shape[0]):
                    v_po[j] += v_grav_po(r_po[j], r_eq[i], z_semi[i], d_rho)
            for j in range(r_eq.shape[0]):
                v_eq[j] -= 0.5 * (omega * r_eq[j]) ** 2
            return v_eq, v_po

        _COMPILED.clear()
        _COMPILED[key] = summed
    return _COMPILED[key]


def spheroid_potential(r_eq, rho_eq, r_po, rho_po, period_h: float):
    """(V_eq, V_po) of the module docstring on the grids ``r_eq`` and ``r_po`` (m) of the profiles
    ``rho_eq``, ``rho_po`` (kg/m³); ``period_h`` in hours (WoMa's unit); J/kg.  Same signature and
    meaning as WoMa's ``V_eq_po_from_rho``."""
    us = importlib.import_module("woma.spin_funcs.utils_spin")
    r_eq, rho_eq = np.ascontiguousarray(r_eq, dtype=float), np.ascontiguousarray(rho_eq, dtype=float)
    r_po, rho_po = np.ascontiguousarray(r_po, dtype=float), np.ascontiguousarray(rho_po, dtype=float)
    if r_eq.shape != rho_eq.shape or r_po.shape != rho_po.shape:
        raise ValueError("each radius grid needs one density per point")
    omega = 2.0 * math.pi / (float(period_h) * 3600.0)
    return _summed_potential(us)(r_eq, rho_eq, r_po, polar_radii(rho_eq, r_po, rho_po), omega)


def _sorted_boundaries(find):
    """WoMa 1.5.0's ``SpinPlanet._find_boundary_indices`` lists a 3-layer body's layer boundaries in the
    order (2, 1, surface) where everything after it expects (1, 2, surface): the layer masses came out
    as 7.8, −6.0, 9.1·10²² kg and the middle layer took the outer layer's material.  The indices of
    the outermost element of each layer increase outwards, so sorting them is the fix (a no-op for 1–2
    layers)."""
    def found(self):
        eq, po = find(self)
        return np.sort(eq), np.sort(po)
    return found


@contextlib.contextmanager
def corrected_spin(woma, materials):
    """Inside the block, WoMa's SpinPlanet uses :func:`spheroid_potential` for its potential step and
    sorted layer boundaries (:func:`_sorted_boundaries`).

    WoMa reloads all its modules when it loads EOS tables it has not loaded yet, which would drop the
    replacements: the layers' ``materials`` (WoMa names) are loaded first.  Warns if WoMa never called
    the potential step (its code path changed), so a profile is never silently built without it."""
    woma.load_eos_tables(list(materials))
    l1 = importlib.import_module("woma.spin_funcs.L1_spin")
    spin_planet = importlib.import_module("woma.main").SpinPlanet
    original, find = l1.V_eq_po_from_rho, spin_planet._find_boundary_indices
    calls = [0]

    def step(r_eq, rho_eq, r_po, rho_po, period):
        calls[0] += 1
        return spheroid_potential(r_eq, rho_eq, r_po, rho_po, period)

    l1.V_eq_po_from_rho = step
    spin_planet._find_boundary_indices = _sorted_boundaries(find)
    try:
        yield calls
    finally:
        l1.V_eq_po_from_rho = original
        spin_planet._find_boundary_indices = find
    if calls[0] == 0:
        warnings.warn("WoMa's spinning profile did not call taisph's spheroid potential (WoMa's code path "
                      "changed?): check the profile's flattening", RuntimeWarning, stacklevel=3)
