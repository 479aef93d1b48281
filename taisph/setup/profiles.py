"""Radial density profiles of spherical bodies: a power law ρ ∝ r^a (Evrard's gas sphere, a = −1) and
hydrostatic equilibrium under self-gravity with the body's own EOS.

Both place the particles of a *uniform* lattice body (built by :func:`taisph.setup.bodies.build_body`, equal
masses m) by a radial stretch r₀ → r that maps enclosed mass onto enclosed mass: a lattice particle at r₀
encloses the mass fraction f = (r₀/R)^d of the uniform sphere of radius R, and goes to the radius r where the
target profile encloses the same fraction, M(r) = f M.  Equal-mass particles then sample the profile, the
body mass is unchanged and a spherically symmetric lattice stays centred.  Each particle gets the profile's
density ρ(r) and the smoothing length from its local spacing, h = h_factor (m/ρ)^(1/d).

Power law (``density_exponent = a``, a > −d): M(r) = M (r/R)^(d+a), so r = R (r₀/R)^(d/(d+a)) and
ρ(r) = (d+a)/d ρ̄ (r/R)^a with ρ̄ = M/V the mean density; a = −1 in 3D is the Evrard (1988, MNRAS 235, 911)
set-up r = R (r₀/R)^(3/2).  The central particle (r = 0, where ρ → ∞ for a < 0) and any particle inside the
radius r_c of one particle volume get the mean density of the sphere r_c, ρ̄ (r_c/R)^a.

Hydrostatic (``hydrostatic = true``, 3D): dp/dr = −G M(r) ρ/r², dM/dr = 4π r² ρ, with ρ(p) from the
material's EOS at the body's (constant) specific internal energy u, from the centre, where p = p_c, out to
the surface, where p falls to the surface pressure (0), with the central pressure that makes the profile
hold the body's mass M = ρ₀ V of its lattice.  They are solved with the enclosed mass as the variable
(:class:`_MassShooting`: dr/dm = 1/(4π r² ρ), dp/dm = −G m/(4π r⁴), scipy ``odeint``), shooting on p_c until
p(M) = p_surface, and the tables are then integrated in r on equally spaced radii.  The hydrostatic body is
therefore a little smaller than its ``shape`` (by the compression).  Needs a condensed EOS (Tillotson,
Murnaghan) that has p = 0 at a finite density; an ideal gas at constant u has no surface.

Layered hydrostatic (``layers = [...]`` with ``hydrostatic = true``): the same two equations, integrated
outwards with ρ(p) from the EOS of the layer the enclosed mass is in (each layer's own material at the body's
u); the material switches where M(r) passes the outer mass M_≤k of layer k, so p is continuous across every
interface and ρ jumps there; with m as the variable the interfaces are the fixed masses M_≤k
(:func:`layered_hydrostatic_profile`).  A lattice particle of layer k at r₀ in (r_in,k, r_out,k] of the
uniform layered body encloses M_<k + M_k (r₀³ − r_in³)/(r_out³ − r_in³); it goes to the radius where the
profile encloses that mass, which lies in layer k of the profile, and gets layer k's density there.  The
check of the layered profile is the closed form of two incompressible layers (ρ₁ inside r = a, ρ₂ out to R):
p(r) = (4π/3) G ρ₂ [(ρ₁ − ρ₂) a³ (1/r − 1/R) + ρ₂ (R² − r²)/2] in the mantle and
p(r) = p(a) + (2π/3) G ρ₁² (a² − r²) in the core.
"""

from __future__ import annotations

import bisect
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from taisph.errors import ConfigError
from taisph.materials.evaluate import evaluate_eos_derivatives
from taisph.setup.bodies import BodyParticles, _axial
from taisph.setup.shapes import Shape, Sphere, _unit_ball_volume

CONDENSED_EOS = ("tillotson", "murnaghan")


# ---------------------------------------------------------------------------------------------- power law
def power_law_radius(r0: np.ndarray, radius: float, exponent: float, dim: int = 3) -> np.ndarray:
    """Stretched radius r = R (r₀/R)^(d/(d+a)) of a uniform-lattice radius r₀ for ρ ∝ r^a."""
    return radius * (np.asarray(r0, dtype=float) / radius) ** (dim / (dim + exponent))


def power_law_density(r: np.ndarray, mean_rho: float, radius: float, exponent: float, dim: int = 3,
                      r_core: float = 0.0) -> np.ndarray:
    """ρ(r) = (d+a)/d ρ̄ (r/R)^a; inside r_core the mean density of that sphere, ρ̄ (r_core/R)^a."""
    r = np.asarray(r, dtype=float)
    rho = (dim + exponent) / dim * mean_rho * (np.maximum(r, 1e-300) / radius) ** exponent
    if r_core > 0.0:
        rho = np.where(r < r_core, mean_rho * (r_core / radius) ** exponent, rho)
    return rho


# ---------------------------------------------------------------------------------------------- hydrostatic
@dataclass
class HydrostaticProfile:
    """A self-gravitating sphere in hydrostatic equilibrium, tabulated from the centre to the surface."""

    r: np.ndarray        # m, increasing, r[0] ≈ 0, r[-1] = radius
    rho: np.ndarray      # kg/m^3
    p: np.ndarray        # Pa
    m: np.ndarray        # kg, enclosed mass M(r)
    u: float             # J/kg, the constant specific internal energy of the EOS evaluation
    G: float

    @property
    def radius(self) -> float:
        return float(self.r[-1])

    @property
    def mass(self) -> float:
        return float(self.m[-1])

    @property
    def central_density(self) -> float:
        return float(self.rho[0])

    @property
    def central_pressure(self) -> float:
        return float(self.p[0])

    @property
    def surface_density(self) -> float:
        return float(self.rho[-1])

    def density_at(self, r: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(r, dtype=float), self.r, self.rho)

    def radius_of_mass(self, mass: np.ndarray) -> np.ndarray:
        """The radius enclosing ``mass`` (inverse of M(r))."""
        return np.interp(np.asarray(mass, dtype=float), self.m, self.r)

    def potential_energy(self) -> float:
        """W = −∫ G M(r) dM / r (trapezoidal on the table)."""
        r = np.maximum(self.r, 1e-300)
        integrand = self.G * self.m / r * 4.0 * math.pi * self.r**2 * self.rho
        return -float(np.trapezoid(integrand, self.r))


ODE_RTOL = 1e-11              # relative tolerance of the LSODA integrations that make the profile
CENTRAL_PRESSURE_RTOL = 3e-9  # the iteration on p_c stops when its next correction is below this × p_c
SEARCH_RTOL = 1e-7            # the relative tolerance of the shots of the secant search ...
SEARCH_SWITCH = 1e-5          # ... until its correction is below this × p_c
_MAX_SHOTS = 30               # of the secant and chord iteration, before Brent's method takes over


class TabulatedDensity:
    """ρ(p) by linear interpolation in a table (p_j, ρ_j), p_j increasing, constant beyond its ends.

    Calling it gives ``np.interp(p, p_t, rho_t)``; :meth:`scalar` gives the same value for one pressure
    without numpy (bisection in a list, then ρ_j + s_j (p − p_j) with the precomputed segment slope
    s_j = (ρ_{j+1} − ρ_j)/(p_{j+1} − p_j)), which is what the ODE's right-hand side calls.
    """

    def __init__(self, p_t: np.ndarray, rho_t: np.ndarray) -> None:
        self.p_t = np.asarray(p_t, dtype=float)
        self.rho_t = np.asarray(rho_t, dtype=float)
        self._p = self.p_t.tolist()
        self._rho = self.rho_t.tolist()
        self._slope = (np.diff(self.rho_t) / np.diff(self.p_t)).tolist()

    def __call__(self, p):
        return np.interp(p, self.p_t, self.rho_t)

    def scalar(self, p: float) -> float:
        ps = self._p
        if p <= ps[0]:
            return self._rho[0]
        if p >= ps[-1]:
            return self._rho[-1]
        j = bisect.bisect_right(ps, p) - 1
        return self._rho[j] + self._slope[j] * (p - ps[j])


def _scalar_law(f):
    """A float → float version of a density law (its ``scalar`` method if it has one)."""
    scalar = getattr(f, "scalar", None)
    return scalar if scalar is not None else (lambda p: float(f(p)))


def _density_rows(f, p: np.ndarray) -> np.ndarray:
    if isinstance(f, TabulatedDensity):
        return f(p)
    return np.array([float(f(pp)) for pp in p])


def _odeint(rhs, y0, t, what: str, rtol: float = ODE_RTOL, atol=None):
    """scipy ``odeint`` (LSODA) on O(1) variables (atol 10⁻³ rtol unless given); ValueError naming ``what`` if
    it fails."""
    from scipy.integrate import odeint

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol, info = odeint(rhs, y0, t, tfirst=True, rtol=rtol, atol=1e-3 * rtol if atol is None else atol,
                           mxstep=200000, full_output=True)
    if info["message"] != "Integration successful." or not np.all(np.isfinite(sol)):
        raise ValueError(f"{what} ({info['message']})")
    return sol


class _MassShooting:
    """A layered hydrostatic sphere integrated in the enclosed mass, and its central pressure.

    With τ = m^(2/3) as the independent variable, the equations dr/dm = 1/(4π r² ρ), dp/dm = −G m/(4π r⁴)
    (the Lagrangian form of hydrostatic equilibrium, as in Kippenhahn, Weigert & Weiss 2012, *Stellar
    Structure and Evolution*, 2nd ed., chs. 1–2) become, for r² and p (dm/dτ = (3/2) τ^(1/2)),

        d(r²)/dτ = 3/(4π ρ(p)) (τ/r²)^(1/2),     dp/dτ = −(3G/(8π)) (τ/r²)².

    At the centre τ/r² → (4π ρ_c/3)^(2/3) (m = (4π/3) ρ_c r³), so both right-hand sides are finite and, for
    a smooth ρ(p), (r², p) are power series in τ (p and m are series in r², r³ × series in r²).  The
    integration therefore starts at τ = 0 with r² = 0, p = p_c, without a series start.  Layer k is
    integrated from M_<k to M_≤k with its own ρ_k(p) (the interfaces are fixed τ: no events, no root
    finding), p carried across.  The shooting condition is p(M; p_c) = p_surface.  ρ_k(p) below p_surface is
    held at ρ_k(p_surface), so that a p_c too low still reaches M (beyond the mass where p fell to p_surface
    the body goes on at its surface densities, r stays bounded) and p(M; p_c) is continuous in p_c (and
    increasing: measured slope 0.5–1).  Variables are scaled: τ/M^(2/3), r²/r_s², p/p_scale.
    """

    def __init__(self, rho_of_p, layer_mass: np.ndarray, G: float, p_surface: float, r_scale: float,
                 p_scale: float,
                 failure: str = "hydrostatic integration of layer {k} reached neither the surface nor the "
                                "layer's mass") -> None:
        self.laws = list(rho_of_p)
        self.failure = failure
        self.G, self.p_surface = float(G), float(p_surface)
        self.mass = float(layer_mass.sum())
        self.m_out = np.cumsum(layer_mass)
        self.m_out[-1] = self.mass
        self.tau_out = [0.0] + [(mk / self.mass) ** (2.0 / 3.0) for mk in self.m_out[:-1]] + [1.0]
        self.r_scale, self.p_scale = float(r_scale), float(p_scale)

    def _rhs(self, k: int):
        rho_of = _scalar_law(self.laws[k])
        p_s, ps = self.p_surface, self.p_scale
        a = self.mass ** (2.0 / 3.0) / self.r_scale**2          # τ/r² = a τ̂/ŵ
        c_w = 3.0 / (4.0 * math.pi) * a
        c_p = 3.0 * self.G / (8.0 * math.pi) * self.mass ** (2.0 / 3.0) / ps
        c_0 = 4.0 * math.pi / 3.0

        def rhs(tau, y):
            w, p = y[0], y[1] * ps
            rho = rho_of(p if p > p_s else p_s)
            q = a * tau / w if w > 0.0 else (c_0 * rho) ** (2.0 / 3.0)
            return (c_w / rho * math.sqrt(q), -c_p * q * q)

        return rhs

    def shoot(self, p_c: float, rows: int = 2, extend: np.ndarray | None = None, rtol: float = ODE_RTOL
              ) -> list[np.ndarray]:
        """(τ̂, r², p) at ``rows`` equally spaced τ of every layer, and at the τ̂ of ``extend`` (> 1) beyond M
        with the last layer's ρ(p)."""
        y = [0.0, p_c / self.p_scale]
        out = []
        n_l = len(self.laws)
        for k in range(n_l):
            tau = np.linspace(self.tau_out[k], self.tau_out[k + 1], rows)
            if k == n_l - 1 and extend is not None:
                tau = np.concatenate([tau, extend])
            sol = _odeint(self._rhs(k), y, tau, self.failure.format(k=k), rtol)
            y = sol[rows - 1].tolist()
            out.append(np.column_stack([tau, sol[:, 0] * self.r_scale**2, sol[:, 1] * self.p_scale]))
        return out

    def residual(self, p_c: float, rtol: float = ODE_RTOL) -> tuple[float, list[np.ndarray]]:
        rows = self.shoot(p_c, rtol=rtol)
        return float(rows[-1][1, 2]) - self.p_surface, rows

    def mass_error(self, p_c: float) -> float:
        """M(R)/M − 1 with R where p falls to p_surface, beyond M on the last layer's ρ(p) if need be (for the
        message of an unbracketed p_c; p linear in τ between 257 rows a layer)."""
        rows = np.concatenate(self.shoot(p_c, 257, np.geomspace(1.0, 1e4, 257)[1:]))
        below = np.flatnonzero(rows[:, 2] <= self.p_surface)
        if below.size == 0:
            return math.inf
        i = int(below[0])
        if i == 0:
            return -1.0
        (t0, _, p0), (t1, _, p1) = rows[i - 1], rows[i]
        tau = t0 + (t1 - t0) * (p0 - self.p_surface) / (p0 - p1)
        return tau**1.5 - 1.0

    def central_pressure(self, lo: float, hi: float) -> tuple[float, list[np.ndarray]] | None:
        """p_c with p(M; p_c) = p_surface in [lo, hi] and its shot; None if p(M) − p_surface has one sign there.

        Secant iteration from p_surface (where every ρ_k is ρ_k(p_surface), so that the first correction,
        with slope 1, gives the incompressible sphere's p_c, exact for incompressible layers), its shots at
        SEARCH_RTOL, until the correction is below SEARCH_SWITCH p_c; then Newton steps with that secant slope
        (the chord method), the shots at ODE_RTOL, whose error would spoil a secant slope over so short an
        interval.  An iterate is taken when the correction it asks for is below CENTRAL_PRESSURE_RTOL p_c, from
        the second shot at ODE_RTOL on (the first is only as good as the SEARCH_RTOL shot before it).  If that
        fails or leaves [lo, hi], Brent's method on [lo, hi]."""
        from scipy.optimize import brentq

        rtol, tight = SEARCH_RTOL, 0
        p0 = self.p_surface
        f0, _ = self.residual(p0, rtol)
        slope, p1 = 1.0, p0 - f0
        for _ in range(_MAX_SHOTS):
            try:
                f1, rows = self.residual(p1, rtol)
            except ValueError:      # a wild iterate: Brent's method, in [lo, hi], says what is wrong
                break
            if rtol == SEARCH_RTOL and f1 != f0:
                slope = (f1 - f0) / (p1 - p0)
            step = -f1 / slope
            if rtol == ODE_RTOL:
                tight += 1
            if tight >= 2 and abs(step) <= CENTRAL_PRESSURE_RTOL * abs(p1):
                if lo <= p1 <= hi:
                    return p1, rows
                break
            if abs(step) <= SEARCH_SWITCH * abs(p1):
                rtol = ODE_RTOL
            if not self.p_surface < p1 + step < 10.0 * hi:
                break
            p0, f0, p1 = p1, f1, p1 + step
        f_lo, f_hi = self.residual(lo)[0], self.residual(hi)[0]
        if f_lo * f_hi > 0.0:
            return None
        p_c = brentq(lambda pc: self.residual(pc)[0], lo, hi, rtol=CENTRAL_PRESSURE_RTOL)
        return p_c, self.residual(p_c)[1]

    def radial_rows(self, p_c: float, r_grids: list[np.ndarray], r_start: float) -> list[tuple]:
        """(p, m) of every layer on its radii ``r_grids[k]`` (the first from r = 0, the layer's outer radius
        last), integrated outwards in r, dp/dr = −G m ρ/r², dm/dr = 4π r² ρ (LSODA, scaled p/p_scale,
        m/M, r/r_s), from r_start ≪ r_s with the central series p = p_c − (2π/3) G ρ_c² r²,
        m = (4π/3) ρ_c r³; the last row of a layer has m = M_≤k exactly, the surface p_surface."""
        G, ps, ms, rs = self.G, self.p_scale, self.mass, self.r_scale
        c_p, c_m = G * ms / (ps * rs), 4.0 * math.pi * rs**3 / ms
        rho_c = _scalar_law(self.laws[0])(p_c)
        y = [(p_c - 2.0 * math.pi / 3.0 * G * rho_c**2 * r_start**2) / ps,
             4.0 / 3.0 * math.pi * r_start**3 * rho_c / ms]
        # m grows from ~1e-18 M at r_start: its error is held relative from there on (an absolute tolerance
        # of 1e-3 rtol M lets its relative error near the centre, and so p's error, grow to ~1e-9 p_c)
        atol = [1e-3 * ODE_RTOL, 1e-3 * ODE_RTOL * y[1]]
        out = []
        for k, r in enumerate(r_grids):
            rho_of = _scalar_law(self.laws[k])

            def rhs(x, yy, rho_of=rho_of):
                rho = rho_of(yy[0] * ps)
                return (-c_p * yy[1] * rho / (x * x), c_m * x * x * rho)

            x = r / rs
            if k == 0:
                x = np.concatenate([[r_start / rs], x[1:]])
            sol = _odeint(rhs, y, x, f"hydrostatic integration of layer {k} did not reach its outer radius",
                          atol=atol)
            p, m = sol[:, 0] * ps, np.maximum(sol[:, 1] * ms, 0.0)
            if k == 0:
                p[0], m[0] = p_c, 0.0
            m[-1] = self.m_out[k]
            if k == len(r_grids) - 1:
                p[-1] = self.p_surface
            y = [p[-1] / ps, m[-1] / ms]
            out.append((p, m))
        return out


def _eos_table(material, u: float, rho_lo: float, rho_hi: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    rho = np.linspace(rho_lo, rho_hi, n)
    p, _, _ = evaluate_eos_derivatives(rho, u, material)
    return rho, np.asarray(p, dtype=float)


def _table_top(material, u: float, rho_s: float, p_surface: float, p_need: float) -> float | None:
    """The smallest ε = 10⁻⁷ × 2^j ≤ 20 (j = 0, 1, ...) with p(ρ_s (1 + ε), u) − p_surface > p_need, None if
    there is none: the top ρ_s (1 + ε) of an EOS table (all candidates in one EOS evaluation)."""
    eps = 1e-7 * 2.0 ** np.arange(28)          # 1e-7 × 2^27 = 13.4; × 2^28 = 26.8 > 20
    p, _, _ = evaluate_eos_derivatives(rho_s * (1.0 + eps), u, material)
    ok = np.flatnonzero(np.asarray(p, dtype=float) - p_surface > p_need)
    return float(eps[ok[0]]) if ok.size else None


def surface_density(material, u: float = 0.0, p_surface: float = 0.0) -> float:
    """The density at which the EOS gives p(ρ, u) = p_surface (ρ₀ for a cold Tillotson/Murnaghan solid)."""
    from scipy.optimize import brentq

    def f(rho: float) -> float:
        return float(evaluate_eos_derivatives(rho, u, material)[0]) - p_surface

    rho0 = float(material.rho0)
    if f(rho0) == 0.0:
        return rho0
    lo, hi = 0.2 * rho0, 3.0 * rho0
    if f(lo) * f(hi) > 0:
        raise ValueError(f"no density in [{lo:.4g}, {hi:.4g}] gives p = {p_surface:g} at u = {u:g}")
    return float(brentq(f, lo, hi, xtol=1e-14 * rho0, rtol=1e-14))


def hydrostatic_profile(material, mass: float, G: float, u: float = 0.0, p_surface: float = 0.0,
                        n_table: int = 4001, n_out: int = 2001) -> HydrostaticProfile:
    """Hydrostatic self-gravitating sphere of the given mass (module docstring).

    dp/dr = −G M(r) ρ(p) / r², dM/dr = 4π r² ρ(p), from p(0) = p_c to p(R) = p_surface, with ρ(p) the
    inverse of the material's EOS at constant u (the simulation's own EOS kernel, tabulated and
    interpolated linearly, so the profile and the SPH pressures agree); p_c is chosen so that M(R) = mass.
    """
    if material.eos not in CONDENSED_EOS or getattr(material, "porous", False):
        raise ValueError(f"a hydrostatic profile needs a non-porous material with a condensed EOS "
                         f"{CONDENSED_EOS}; {material.name} has eos {material.eos!r}"
                         + (" and is porous" if getattr(material, "porous", False) else ""))
    rho_s = surface_density(material, u, p_surface)
    r_s = (3.0 * mass / (4.0 * math.pi * rho_s)) ** (1.0 / 3.0)
    p_est = 2.0 * math.pi / 3.0 * G * rho_s**2 * r_s**2    # central pressure of the incompressible sphere
    # tabulate p(ρ) on [ρ_s, ρ_hi] with p(ρ_hi) well above every central pressure the search may try
    eps = _table_top(material, u, rho_s, p_surface, 40.0 * p_est)
    if eps is None:
        raise ValueError(f"the EOS of {material.name} does not reach the central pressure "
                         f"~{p_est:.3g} Pa below 20 times the surface density")
    rho_t, p_t = _eos_table(material, u, rho_s, rho_s * (1.0 + eps), n_table)
    if np.any(np.diff(p_t) <= 0.0):
        raise ValueError(f"the EOS of {material.name} is not monotonic in ρ at u = {u:g} between "
                         f"{rho_s:.4g} and {rho_t[-1]:.4g} kg/m^3")

    lo, hi = 0.3 * p_est, 3.0 * p_est
    if hi > p_t[-1]:  # pragma: no cover - guarded by the table construction above
        hi = 0.99 * p_t[-1]
    shooting = _MassShooting([TabulatedDensity(p_t, rho_t)], np.array([float(mass)]), G, p_surface, r_s, p_est,
                             failure="hydrostatic integration did not reach the surface")
    found = shooting.central_pressure(lo, hi)
    if found is None:
        raise ValueError(f"no central pressure in [{lo:.3g}, {hi:.3g}] Pa gives the mass {mass:.4g} kg")
    p_c, rows = found
    r0 = 1e-6 * r_s
    r = np.concatenate([[0.0], np.linspace(r0, math.sqrt(rows[-1][-1, 1]), n_out)[1:]])
    [(p, m)] = shooting.radial_rows(p_c, [r], r0)
    rho = np.interp(p, p_t, rho_t)
    return HydrostaticProfile(r=r, rho=rho, p=p, m=m, u=float(u), G=float(G))


@dataclass
class LayeredHydrostaticProfile(HydrostaticProfile):
    """A layered hydrostatic sphere: the table rows of every layer, from the centre out; an interface
    radius appears twice (the last row of the inner layer, the first of the outer), with one pressure and
    the two densities.  ``layer[i]`` is the layer of table row i."""

    layer: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    layer_mass: np.ndarray = field(default_factory=lambda: np.zeros(0))   # kg, per layer

    @property
    def n_layers(self) -> int:
        return int(self.layer_mass.size)

    @property
    def interface_radii(self) -> np.ndarray:
        """Outer radius of every layer but the last (m)."""
        return np.array([self.r[self.layer == k][-1] for k in range(self.n_layers - 1)])

    def density_at(self, r: np.ndarray, layer: np.ndarray | None = None) -> np.ndarray:
        """ρ at r, from the table of each point's own ``layer`` (default: the layer r falls in)."""
        r = np.asarray(r, dtype=float)
        if layer is None:
            layer = np.searchsorted(np.append(self.interface_radii, np.inf), r, side="left")
        layer = np.broadcast_to(np.asarray(layer), r.shape)
        out = np.empty(r.shape)
        for k in range(self.n_layers):
            sel = layer == k
            rows = self.layer == k
            out[sel] = np.interp(r[sel], self.r[rows], self.rho[rows])
        return out

    def pressure_at(self, r: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(r, dtype=float), self.r, self.p)


def _rho_of_p_table(material, u: float, p_surface: float, p_need: float, n_table: int):
    """ρ(p) of a material at constant u as a monotonic table (p_t, ρ_t) from p_surface to above p_need."""
    if material.eos not in CONDENSED_EOS or getattr(material, "porous", False):
        raise ValueError(f"a hydrostatic profile needs a non-porous material with a condensed EOS "
                         f"{CONDENSED_EOS}; {material.name} has eos {material.eos!r}"
                         + (" and is porous" if getattr(material, "porous", False) else ""))
    rho_s = surface_density(material, u, p_surface)
    eps = _table_top(material, u, rho_s, p_surface, p_need)
    if eps is None:
        raise ValueError(f"the EOS of {material.name} does not reach the pressure ~{p_need:.3g} Pa "
                         "below 20 times its surface density")
    rho_t, p_t = _eos_table(material, u, rho_s, rho_s * (1.0 + eps), n_table)
    if np.any(np.diff(p_t) <= 0.0):
        raise ValueError(f"the EOS of {material.name} is not monotonic in ρ at u = {u:g} between "
                         f"{rho_s:.4g} and {rho_t[-1]:.4g} kg/m^3")
    return p_t, rho_t


def layered_profile_from_rho_of_p(rho_of_p, layer_mass, G: float, p_surface: float = 0.0,
                                  p_range: tuple[float, float] | None = None, n_out: int = 1001
                                  ) -> LayeredHydrostaticProfile:
    """Layered hydrostatic sphere for given density laws ρ_k(p), one per layer from the centre out.

    dp/dr = −G M ρ_k(p)/r², dM/dr = 4π r² ρ_k(p), with k the layer whose mass range [M_<k, M_≤k) holds M(r),
    from p(0) = p_c to p(R) = p_surface at M(R) = Σ M_k: p_c by shooting in the enclosed mass
    (:class:`_MassShooting`, layer k from M_<k to M_≤k, p carried over: p continuous), then each layer's
    n_out rows, equally spaced in r from its inner to its outer radius, integrated in r.  ``p_range`` is where
    p_c must lie (default: 0.1 to 10 times the central pressure of a uniform sphere of the mean surface
    density).  A law that is a :class:`TabulatedDensity` is evaluated without numpy in the ODE.
    """
    layer_mass = np.asarray(layer_mass, dtype=float)
    n_l = layer_mass.size
    if n_l < 1 or np.any(layer_mass <= 0.0):
        raise ValueError(f"every layer needs a mass > 0, got {layer_mass.tolist()}")
    mass = float(layer_mass.sum())
    m_out = np.cumsum(layer_mass)
    m_out[-1] = mass
    rho_s = [float(f(p_surface)) for f in rho_of_p]
    vol_s = float(sum(mk / rk for mk, rk in zip(layer_mass, rho_s, strict=True)))
    r_s = (3.0 * vol_s / (4.0 * math.pi)) ** (1.0 / 3.0)
    rho_mean = mass / vol_s
    p_est = 2.0 * math.pi / 3.0 * G * rho_mean**2 * r_s**2
    lo, hi = p_range if p_range is not None else (p_surface + 0.1 * p_est, p_surface + 10.0 * p_est)

    shooting = _MassShooting(rho_of_p, layer_mass, G, p_surface, r_s, p_est)
    found = shooting.central_pressure(lo, hi)
    if found is None:
        e_lo, e_hi = shooting.mass_error(lo), shooting.mass_error(hi)
        raise ValueError(f"no central pressure in [{lo:.3g}, {hi:.3g}] Pa gives the mass {mass:.4g} kg "
                         f"(mass errors {e_lo:.3g}, {e_hi:.3g})")
    p_c, rows = found
    r_out = [math.sqrt(float(seg[-1, 1])) for seg in rows]
    r_grids = [np.linspace(r_in, r_o, n_out) for r_in, r_o in zip([0.0, *r_out[:-1]], r_out, strict=True)]
    rs, ps, ms, rhos, ls = [], [], [], [], []
    for k, (r, (p, m)) in enumerate(zip(r_grids, shooting.radial_rows(p_c, r_grids, 1e-6 * r_s), strict=True)):
        rs.append(r)
        ps.append(p)
        ms.append(m)
        rhos.append(_density_rows(rho_of_p[k], p))
        ls.append(np.full(n_out, k, np.int64))
    return LayeredHydrostaticProfile(r=np.concatenate(rs), rho=np.concatenate(rhos), p=np.concatenate(ps),
                                     m=np.concatenate(ms), u=0.0, G=float(G), layer=np.concatenate(ls),
                                     layer_mass=layer_mass.copy())


def layered_hydrostatic_profile(materials, layer_mass, G: float, u: float = 0.0, p_surface: float = 0.0,
                                n_table: int = 4001, n_out: int = 1001) -> LayeredHydrostaticProfile:
    """Layered self-gravitating sphere in hydrostatic equilibrium (module docstring): ``materials`` and
    ``layer_mass`` (kg) per layer from the centre out, every layer at the specific internal energy u.

    ρ_k(p) is the inverse of layer k's EOS at u (the simulation's own EOS, tabulated from p_surface up to 40
    times the largest central pressure tried, interpolated linearly).  One layer gives
    :func:`hydrostatic_profile`'s sphere.
    """
    layer_mass = np.asarray(layer_mass, dtype=float)
    if len(materials) != layer_mass.size:
        raise ValueError(f"{len(materials)} materials for {layer_mass.size} layers")
    rho_s = [surface_density(mt, u, p_surface) for mt in materials]
    vol_s = float(sum(mk / rk for mk, rk in zip(layer_mass, rho_s, strict=True)))
    r_s = (3.0 * vol_s / (4.0 * math.pi)) ** (1.0 / 3.0)
    p_est = 2.0 * math.pi / 3.0 * G * (layer_mass.sum() / vol_s) ** 2 * r_s**2
    hi = p_surface + 10.0 * p_est
    tables = [_rho_of_p_table(mt, u, p_surface, 4.0 * hi, n_table) for mt in materials]

    prof = layered_profile_from_rho_of_p([TabulatedDensity(*t) for t in tables], layer_mass, G, p_surface,
                                         (p_surface + 0.1 * p_est, hi), n_out)
    prof.u = float(u)
    return prof


# ---------------------------------------------------------------------------------------------- placement
def _shift_spin_velocity(body: BodyParticles, x_old: np.ndarray, spin, dim: int) -> None:
    """Keep v = v_bulk + ω × (x − centre) rigid after the particles moved from x_old to body.x."""
    omega = _axial(spin, dim, "spin")
    if omega is None:
        return
    dx = body.x - x_old
    if dim == 3:
        body.v += np.cross(omega, dx)
    else:
        body.v += omega * np.stack([-dx[:, 1], dx[:, 0]], axis=1)


def _stretch(body: BodyParticles, center: np.ndarray, r_new_of_r0, spin, dim: int) -> np.ndarray:
    """Move every particle radially from r₀ to r_new_of_r0(r₀); returns the new radii."""
    rel = body.x - center
    r0 = np.linalg.norm(rel, axis=1)
    r_new = r_new_of_r0(r0)
    scale = np.where(r0 > 0.0, r_new / np.maximum(r0, 1e-300), 0.0)
    x_old = body.x.copy()
    body.x = center + rel * scale[:, None]
    _shift_spin_velocity(body, x_old, spin, dim)
    return r_new


def apply_power_law(body: BodyParticles, radius: float, exponent: float, h_factor: float,
                    center=None, spin=None) -> None:
    """Stretch a uniform lattice sphere of radius R (in place) to ρ = (d+a)/d ρ̄ (r/R)^a (module doc)."""
    dim = body.dim
    if not exponent > -dim:
        raise ValueError(f"density exponent must be > -{dim} (finite mass at the centre)")
    c = np.zeros(dim) if center is None else np.asarray(center, dtype=float)
    mean_rho = body.mass / body.volume
    r = _stretch(body, c, lambda r0: power_law_radius(r0, radius, exponent, dim), spin, dim)
    # radius of the sphere of one particle volume, stretched like a lattice radius
    r_particle = (body.volume / body.n / _unit_ball_volume(dim)) ** (1.0 / dim)
    r_core = power_law_radius(r_particle, radius, exponent, dim)
    body.rho = power_law_density(r, mean_rho, radius, exponent, dim, r_core=r_core)
    body.h = h_factor * (body.m / body.rho) ** (1.0 / dim)


def apply_hydrostatic(body: BodyParticles, radius: float, profile: HydrostaticProfile, h_factor: float,
                      center=None, spin=None) -> None:
    """Place a uniform lattice sphere of radius R (in place) on a hydrostatic profile of the same mass."""
    dim = body.dim
    c = np.zeros(dim) if center is None else np.asarray(center, dtype=float)
    total = body.mass
    r = _stretch(body, c, lambda r0: profile.radius_of_mass(np.clip(r0 / radius, 0.0, 1.0) ** dim * total),
                 spin, dim)
    body.rho = profile.density_at(r)
    body.h = h_factor * (body.m / body.rho) ** (1.0 / dim)


def apply_layered_hydrostatic(body: BodyParticles, radius: float, profile: LayeredHydrostaticProfile,
                              h_factor: float, center=None, spin=None) -> None:
    """Place a uniform layered lattice sphere of radius R (in place) on a layered hydrostatic profile:
    each particle stays in its layer (module docstring); r_in,k, r_out,k from the body's layer volumes."""
    dim = body.dim
    c = np.zeros(dim) if center is None else np.asarray(center, dtype=float)
    n_l = profile.n_layers
    v_out = np.cumsum(body.layer_volumes)
    q3 = v_out / v_out[-1]                      # (r_out,k / R)^3 of the uniform lattice body
    q3_in = np.concatenate([[0.0], q3[:-1]])
    ends = np.array([profile.m[profile.layer == k][-1] for k in range(n_l)])   # the profile's M_≤k
    starts = np.concatenate([[0.0], ends[:-1]])
    lay = body.layer

    def r_new(r0):
        frac = np.clip(((np.clip(r0 / radius, 0.0, 1.0) ** 3) - q3_in[lay]) / (q3 - q3_in)[lay], 0.0, 1.0)
        target = starts[lay] + frac * (ends - starts)[lay]
        out = np.empty_like(r0)
        for k in range(n_l):
            sel = lay == k
            rows = profile.layer == k
            out[sel] = np.interp(target[sel], profile.m[rows], profile.r[rows])
        return out

    r = _stretch(body, c, r_new, spin, dim)
    body.rho = profile.density_at(r, lay)
    body.h = h_factor * (body.m / body.rho) ** (1.0 / dim)


def _layered(body: BodyParticles, bcfg, materials, gravity, key: str) -> LayeredHydrostaticProfile:
    """The layered hydrostatic profile of a built layered body (its layer masses and materials)."""
    mats = []
    for k in range(int(body.layer.max()) + 1):
        ids = np.unique(body.material[body.layer == k])
        if ids.size != 1:
            raise ConfigError(None, f"{key}.layers.{k}", "mixed layer",
                              "a layered hydrostatic profile needs one material per layer")
        mats.append(materials[int(ids[0])])
    try:
        return layered_hydrostatic_profile(mats, body.layer_masses(), gravity.G, u=float(bcfg.u))
    except ValueError as exc:
        raise ConfigError(None, f"{key}.hydrostatic", True, str(exc)) from None


def apply_profile(body: BodyParticles, shape: Shape, bcfg, material, gravity, h_factor: float, dim: int,
                  key: str, materials=None) -> HydrostaticProfile | None:
    """Apply a body's ``density_exponent`` or ``hydrostatic`` key (scene set-up); ConfigError for bad use.

    ``bcfg`` is the body's :class:`taisph.config.schema.BodyConfig`, ``gravity`` the scenario's
    GravityConfig, ``materials`` the run's materials (needed by a layered body).  Returns the hydrostatic
    profile, if one was solved.
    """
    which = "hydrostatic" if bcfg.hydrostatic else "density_exponent"
    value = getattr(bcfg, which)
    if bcfg.hydrostatic and bcfg.density_exponent is not None:
        raise ConfigError(None, f"{key}.density_exponent", bcfg.density_exponent,
                          "give density_exponent or hydrostatic = true, not both")
    if not isinstance(shape, Sphere):
        raise ConfigError(None, f"{key}.{which}", value,
                          f"a radial profile needs a sphere, not shape type {shape.type_name!r}")
    for k in ("layers", "pressure", "velocity_gradient"):
        if k == "layers" and bcfg.hydrostatic and materials is not None:
            continue
        if getattr(bcfg, k) is not None:
            raise ConfigError(None, f"{key}.{k}", getattr(bcfg, k), f"cannot be combined with {which}")
    if bcfg.density_exponent is not None:
        try:
            apply_power_law(body, shape.radius, float(bcfg.density_exponent), h_factor, bcfg.center,
                            bcfg.spin)
        except ValueError as exc:
            raise ConfigError(None, f"{key}.density_exponent", value, str(exc)) from None
        return None
    if dim != 3 or not gravity.enabled:
        raise ConfigError(None, f"{key}.hydrostatic", value,
                          "a hydrostatic profile needs simulation.dim = 3 and gravity.enabled = true")
    if bcfg.layers is not None:
        layered = _layered(body, bcfg, materials, gravity, key)
        apply_layered_hydrostatic(body, shape.radius, layered, h_factor, bcfg.center, bcfg.spin)
        return layered
    try:
        profile = hydrostatic_profile(material, body.mass, gravity.G, u=float(bcfg.u))
    except ValueError as exc:
        raise ConfigError(None, f"{key}.hydrostatic", value, str(exc)) from None
    apply_hydrostatic(body, shape.radius, profile, h_factor, bcfg.center, bcfg.spin)
    return profile
