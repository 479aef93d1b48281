"""The vectorised direct-summation kernel against an independent numpy O(N^2) sum of the same softened law."""

from __future__ import annotations

import numpy as np
import pytest

from taisph.gravity import DirectGravity
from taisph.gravity import direct as direct_mod
from tests.helpers import outputs_by_thread_count


def _numpy_law(r: np.ndarray, hij: np.ndarray, mode: str, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """(phi'(r)/r, phi(r)) per pair: M4 spline softening inside r < 2 h_ij (Hernquist & Katz 1989, A1-A2),
    1/r^3 and -1/r beyond; Plummer (r^2 + eps^2)^(-3/2) and -(r^2 + eps^2)^(-1/2).  A pair with nothing to
    soften it at r = 0 gives (0, 0)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if mode == "plummer":
            s = np.sqrt(r * r + eps * eps)
            ok = s > 0
            return np.where(ok, 1.0 / s ** 3, 0.0), np.where(ok, -1.0 / s, 0.0)
        q = r / hij
        f_in = (4.0 / 3.0 - 6.0 / 5.0 * q ** 2 + 0.5 * q ** 3) / hij ** 3
        p_in = (2.0 / 3.0 * q ** 2 - 3.0 / 10.0 * q ** 4 + q ** 5 / 10.0 - 7.0 / 5.0) / hij
        f_out = (8.0 / 3.0 - 3.0 * q + 6.0 / 5.0 * q ** 2 - q ** 3 / 6.0 - 1.0 / (15.0 * q ** 3)) / hij ** 3
        p_out = (4.0 / 3.0 * q ** 2 - q ** 3 + 3.0 / 10.0 * q ** 4 - q ** 5 / 30.0 - 8.0 / 5.0
                 + 1.0 / (15.0 * q)) / hij
        inside = r < 2.0 * hij
        f = np.where(inside, np.where(q < 1, f_in, f_out), np.where(r > 0, 1.0 / r ** 3, 0.0))
        p = np.where(inside, np.where(q < 1, p_in, p_out), np.where(r > 0, -1.0 / r, 0.0))
    return f, p


def _numpy_direct(x, m, h, G, mode, eps):
    dx = x[:, None, :] - x[None, :, :]
    r = np.sqrt((dx ** 2).sum(axis=2))
    hij = 0.5 * (h[:, None] + h[None, :]) if mode == "kernel" else None
    f, p = _numpy_law(r, hij, mode, eps)
    np.fill_diagonal(f, 0.0)
    np.fill_diagonal(p, 0.0)
    acc = -G * np.einsum("ij,j,ijk->ik", f, m, dx)
    pot = G * p @ m
    return acc, pot


def _clumpy_set(rng, n):
    """Three clumps far apart (whole j tiles without a pair inside 2 h_ij), h spread over x10, a few
    coincident pairs with different h, a zero-h particle sitting on another particle, unsorted."""
    centres = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0], [0.0, -40.0, 5.0]])
    x = centres[rng.integers(0, 3, n)] + rng.normal(size=(n, 3))
    h = 0.1 * 10.0 ** rng.uniform(0.0, 1.0, n)
    m = rng.uniform(0.2, 2.0, n)
    x[5] = x[17]                  # coincident, different h
    x[40] = x[41]
    x[n - 1] = x[3]
    h[n - 1] = 0.0                # on top of particle 3 with h_ij = h_3/2 > 0: the spline at q = 0
    perm = rng.permutation(n)
    return x[perm], m[perm], h[perm]


def _solve(g, x, m, h, n=None):
    acc = np.zeros((len(x), 3))
    pot = np.zeros(len(x))
    g.compute(x, m, h, acc, pot, n=n)
    return acc, pot


@pytest.mark.parametrize("n", [1, 2, 7, direct_mod.TILE, direct_mod.TILE + 1, 397])
@pytest.mark.parametrize("soft,eps", [("kernel", 0.0), ("plummer", 0.3), ("plummer", 0.0)])
@pytest.mark.parametrize("order", ["random", "sorted"])
def test_equals_numpy_sum(rng, n, soft, eps, order):
    """Random order: most j tiles span the clumps; sorted along x: compact tiles, most of them far from
    a given particle (the Newtonian tile loop) and some of them straddling 2 h_ij (the spline loop)."""
    x, m, h = _clumpy_set(rng, max(n, 50))
    x, m, h = x[:n], m[:n], h[:n]
    if order == "sorted":
        k = np.argsort(x[:, 0] + 1e-3 * x[:, 1], kind="stable")
        x, m, h = x[k], m[k], h[k]
    if soft == "plummer" and eps == 0.0:
        x = x + 1e-9 * np.arange(n)[:, None]      # eps = 0: keep the pairs apart (r = 0 then gives nothing)
    G = 6.674e-11
    acc, pot = _solve(DirectGravity(n, G=G, softening=soft, eps=eps), x, m, h if soft == "kernel" else None)
    a_ref, p_ref = _numpy_direct(x, m, h, G, soft, eps)
    scale_a = np.abs(a_ref).max() if n > 1 else 1.0
    scale_p = np.abs(p_ref).max() if n > 1 else 1.0
    assert np.all(np.isfinite(acc)) and np.all(np.isfinite(pot))
    assert np.abs(acc - a_ref).max() <= 1e-13 * scale_a
    assert np.abs(pot - p_ref).max() <= 1e-13 * scale_p
    if n == 1:
        assert np.all(acc == 0.0) and np.all(pot == 0.0)


def test_coincident_and_zero_h_cases(rng):
    """Coincident different particles: the spline at q = 0 (phi = -7/(5 h_ij), no force); a pair with
    h_i = h_j = 0 on one point contributes nothing; h = 0 apart is exactly Newtonian."""
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    h = np.array([0.2, 0.6, 0.0, 0.0, 0.0])
    m = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    acc, pot = _solve(DirectGravity(5, G=1.0), x, m, h)
    a_ref, p_ref = _numpy_direct(x, m, h, 1.0, "kernel", 0.0)
    assert np.allclose(acc, a_ref, rtol=1e-14, atol=0.0)
    assert np.allclose(pot, p_ref, rtol=1e-14, atol=0.0)
    # particle 0: particle 1 on top (h_01 = 0.4), 2 and 3 at r = 1 > 2 h_ij, 4 at r = 3
    assert np.isclose(pot[0], 2.0 * (-1.4 / 0.4) - 3.0 - 4.0 - 5.0 / 3.0, rtol=1e-14)
    # particles 2 and 3 coincide with h = 0: nothing from each other
    assert np.isclose(pot[2], -1.0 - 2.0 - 5.0 / 2.0, rtol=1e-14)
    assert np.isclose(acc[2, 0], -(1.0 + 2.0) + 5.0 / 4.0, rtol=1e-14)


def test_prefix_n_energy_and_repeatable(rng):
    """compute(n=...) uses the first n particles only; W = 1/2 sum m_i pot_i; two calls give the same bits."""
    x, m, h = _clumpy_set(rng, 300)
    g = DirectGravity(300, G=1.0)
    acc, pot = _solve(g, x, m, h, n=123)
    a_ref, p_ref = _numpy_direct(x[:123], m[:123], h[:123], 1.0, "kernel", 0.0)
    assert np.abs(acc[:123] - a_ref).max() <= 1e-13 * np.abs(a_ref).max()
    assert np.all(acc[123:] == 0.0) and np.all(pot[123:] == 0.0)
    w = g.potential_energy()
    assert np.isclose(w, 0.5 * np.sum(m[:123] * p_ref), rtol=1e-13)
    acc2, pot2 = _solve(g, x, m, h, n=123)
    assert np.array_equal(acc, acc2) and np.array_equal(pot, pot2) and g.potential_energy() == w


_THREADS_SCRIPT = """
import sys
import numpy as np
import taisph.runtime as runtime
runtime.init("cpu", "f64", threads=int(sys.argv[1]))
from taisph.gravity import DirectGravity
from tests.test_gravity_direct_sum import _clumpy_set
x, m, h = _clumpy_set(np.random.default_rng(3), 1001)
out = {}
for soft in ("kernel", "plummer"):
    g = DirectGravity(len(x), G=1.0, softening=soft, eps=0.05)
    acc, pot = np.zeros((len(x), 3)), np.zeros(len(x))
    g.compute(x, m, h, acc, pot)
    out[soft + "_acc"], out[soft + "_pot"], out[soft + "_w"] = acc, pot, g.potential_energy()
np.savez(sys.argv[2], **out)
"""


def test_bit_identical_with_one_and_two_threads(tmp_path):
    """Forces, potentials and W are the same bits with 1 and 2 CPU threads (each i summed by one thread in
    a fixed order; W by a serial loop)."""
    out = outputs_by_thread_count(_THREADS_SCRIPT, tmp_path)
    for key in out[1].files:
        assert np.array_equal(out[1][key], out[2][key]), key
