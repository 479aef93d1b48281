r"""XSPH (Monaghan 1989): the transport velocity  dx_i/dt = v_i + ε Σ_j 2 m_j/(ρ_i + ρ_j) (v_j − v_i) W_ij.

Two checks that do not trust the code's own output:

* the right-hand side of a small random particle set (random x, v, m, ρ and h, so every factor of the
  pair term matters) against the formula summed over all pairs in numpy, to round-off;
* its physics on a uniform 1D lattice: for a velocity mode v = A sin(k x) the pair sum is a discrete
  convolution, and by Poisson summation Σ_j Δx W(x_i − x_j) e^{ik x_j} = e^{ik x_i} S(k) with
  S(k) = Σ_m Ŵ(k + 2π m/Δx).  So XSPH multiplies the mode by 1 − ε (S(0) − S(k)) < 1: it damps the
  transport velocity of short waves toward the neighbourhood mean.  For the cubic B-spline (the M4
  spline of knot spacing h) Ŵ(k) = sinc⁴(k h/2), so the factor is known in closed form;
  and in 2D the dispersion of the transport velocity of a noisy velocity field decreases with ε > 0.
"""

import numpy as np
import pytest

from taisph.config import validate_scenario
from taisph.simulation import Simulation
from taisph.sph.kernels import evaluate_kernel


def _sim(dim: int, xsph: float, kernel: str = "cubic_spline", length: float = 1.0,
         spacing: float | None = None) -> Simulation:
    shape = {1: {"type": "interval", "length": length}, 2: {"type": "box", "size": [length, length]},
             3: {"type": "box", "size": [length] * 3}}[dim]
    data = {
        "simulation": {"dim": dim, "end_time": 1.0, "seed": 7},
        "sph": {"xsph": xsph, "kernel": kernel},
        "bodies": [{"material": "ideal_gas", "shape": shape, "spacing": spacing or {1: 0.1, 2: 0.2, 3: 0.25}[dim],
                    "u": 1.0}],
    }
    return Simulation(validate_scenario(data))


def _xsph_brute_force(x, v, m, rho, h, eps, kernel, dim):
    """v_i + ε Σ_{j≠i} 2 m_j/(ρ_i + ρ_j) (v_j − v_i) W(r_ij, (h_i + h_j)/2), every pair, in numpy."""
    n = len(m)
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    r = np.linalg.norm(x[i] - x[j], axis=1)
    w, _ = evaluate_kernel(kernel, dim, r, 0.5 * (h[i] + h[j]))
    term = (2.0 * m[j] / (rho[i] + rho[j]) * w)[:, None] * (v[j] - v[i])
    corr = np.zeros_like(v)
    np.add.at(corr, i, term)
    scale = np.zeros(n)
    np.add.at(scale, i, np.linalg.norm(term, axis=1))
    return v + eps * corr, eps * corr, np.linalg.norm(v, axis=1) + eps * scale


@pytest.mark.parametrize("dim,kernel", [(1, "cubic_spline"), (2, "cubic_spline"), (3, "cubic_spline"),
                                        (2, "wendland_c2")])
def test_xsph_velocity_is_the_pair_sum_formula(dim: int, kernel: str) -> None:
    """Random positions, velocities, masses, densities and smoothing lengths: dx/dt from the code's right-hand
    side equals the XSPH formula summed over all pairs, to round-off (1e-13 of Σ|terms|)."""
    eps = 0.37
    sim = _sim(dim, eps, kernel)
    n = sim.n
    rng = np.random.default_rng(100 + dim)
    side = n ** (1.0 / dim) * 0.1
    x = rng.uniform(0.0, side, (n, dim))
    v = rng.normal(size=(n, dim))
    m = rng.uniform(0.5, 2.0, n) * 0.1**dim
    rho = rng.uniform(0.5, 2.0, n)
    h = rng.uniform(0.1, 0.25, n)
    for key, val in (("x", x), ("v", v), ("m", m), ("rho", rho), ("sml", h)):
        sim.state.set(key, val)
    sim.rhs()
    expected, corr, scale = _xsph_brute_force(x, v, m, rho, h, eps, kernel, dim)
    # the XSPH term is a sizeable part of dx/dt (the test could not miss it) and each particle has neighbours
    assert np.median(np.linalg.norm(corr, axis=1) / np.linalg.norm(v, axis=1)) > 0.05
    assert np.all(np.linalg.norm(corr, axis=1) > 0.0)
    err = np.linalg.norm(sim.state.get("dxdt") - expected, axis=1)
    assert np.all(err <= 1e-13 * scale)


def test_no_xsph_means_dxdt_is_v() -> None:
    sim = _sim(2, 0.0)
    rng = np.random.default_rng(1)
    v = rng.normal(size=(sim.n, 2))
    sim.state.set("v", v)
    sim.rhs()
    assert np.array_equal(sim.state.get("dxdt"), v)


def _cubic_lattice_transfer(k: float, h: float, dx: float, terms: int = 200) -> float:
    """S(k) = Σ_m Ŵ(k + 2πm/Δx) with Ŵ(q) = sinc⁴(q h/2) (cubic B-spline), |m| ≤ terms."""
    q = k + 2.0 * np.pi * np.arange(-terms, terms + 1) / dx
    return float(np.sum(np.sinc(q * h / (2.0 * np.pi)) ** 4))   # np.sinc(y) = sin(πy)/(πy)


@pytest.mark.parametrize("kh", [0.5, 1.0, 2.0])
def test_xsph_damps_a_velocity_mode_by_the_kernel_transfer_function(kh: float) -> None:
    """1D lattice, v = A sin(kx): away from the ends dx/dt = [1 − ε (S(0) − S(k))] v, S the lattice transfer
    function of the cubic spline from Poisson summation (truncation error of S < 1e-9); the factor is < 1 for
    ε > 0, i.e. XSPH smooths particle velocities toward the neighbourhood mean."""
    eps, dx, amp = 0.5, 0.005, 0.3
    sim = _sim(1, eps, length=2.0, spacing=dx)
    x = sim.state.get("x")[:, 0]
    h = float(sim.state.get("sml")[0])
    assert np.ptp(np.diff(np.sort(x))) < 1e-12 and np.ptp(sim.state.get("sml")) == 0.0
    assert np.allclose(sim.state.get("m"), sim.state.get("rho") * dx, rtol=1e-14, atol=0.0)
    k = kh / h
    v = amp * np.sin(k * x)
    sim.state.set("v", v[:, None])
    sim.rhs()
    factor = 1.0 - eps * (_cubic_lattice_transfer(0.0, h, dx) - _cubic_lattice_transfer(k, h, dx))
    assert factor < 1.0 - 0.01 * kh**2 * eps      # the mode is damped, more for shorter waves
    interior = np.abs(x - x.mean()) < x.max() - x.mean() - 2.0 * h
    got = sim.state.get("dxdt")[interior, 0]
    assert np.max(np.abs(got - factor * v[interior])) < 1e-9 * amp


def test_xsph_reduces_the_dispersion_of_a_noisy_velocity_field() -> None:
    """2D lattice with a mean flow plus white velocity noise: the spread of dx/dt about the mean flow shrinks
    as ε grows from 0 to 1 (XSPH averages each particle's velocity with its neighbours'), and the mean flow
    itself (a uniform velocity) is left untouched."""
    spreads = []
    for eps in (0.0, 0.25, 0.5, 1.0):
        sim = _sim(2, eps, length=1.0, spacing=0.05)
        n = sim.n
        v = np.array([1.0, -0.5]) + 0.1 * np.random.default_rng(5).normal(size=(n, 2))   # same noise each ε
        sim.state.set("v", v)
        sim.rhs()
        x = sim.state.get("x")
        h = sim.state.get("sml")[0]
        interior = np.all(np.abs(x - x.mean(0)) < 0.5 - 2.0 * h, axis=1)
        spreads.append(float(np.std(sim.state.get("dxdt")[interior] - [1.0, -0.5])))
        # a uniform flow has no XSPH correction: (v_j − v_i) = 0 for every pair
        sim.state.set("v", np.tile([1.0, -0.5], (n, 1)))
        sim.rhs()
        assert np.allclose(sim.state.get("dxdt"), [1.0, -0.5], rtol=0.0, atol=1e-15)
    assert spreads[0] == pytest.approx(0.1, rel=0.2)
    assert np.all(np.diff(spreads) < 0.0)
    assert spreads[-1] < 0.6 * spreads[0]
