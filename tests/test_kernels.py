"""Kernel normalisation ∫W dV = 1 and consistency of dW/dr with W, in 1, 2 and 3 dimensions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from taisph.sph.kernels import KERNEL_NAMES, evaluate_gradient_factor, evaluate_kernel

KINDS = list(KERNEL_NAMES)


def _shell(dim: int, r: np.ndarray) -> np.ndarray:
    """Surface of the unit-radius shell in d dimensions times r^(d-1): 2, 2πr, 4πr²."""
    return {1: 2.0 * np.ones_like(r), 2: 2.0 * math.pi * r, 3: 4.0 * math.pi * r**2}[dim]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_normalisation(kind: str, dim: int) -> None:
    h = 0.7
    r = np.linspace(0.0, 2.0 * h, 20001)
    w, _ = evaluate_kernel(kind, dim, r, h)
    total = integrate.simpson(w * _shell(dim, r), x=r)
    # Simpson on 20001 points of a piecewise polynomial: error ~1e-9; 1e-7 leaves margin.
    assert abs(total - 1.0) < 1e-7


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_consistent(kind: str, dim: int) -> None:
    h = 1.3
    r = np.linspace(0.01, 2.0 * h - 0.01, 400)
    eps = 1e-6
    w_plus, _ = evaluate_kernel(kind, dim, r + eps, h)
    w_minus, _ = evaluate_kernel(kind, dim, r - eps, h)
    _, dw = evaluate_kernel(kind, dim, r, h)
    fd = (w_plus - w_minus) / (2 * eps)
    # central difference error ~ eps² W''' ~ 1e-12 relative to max|dW|
    assert np.max(np.abs(fd - dw)) < 1e-7 * np.max(np.abs(dw))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_compact_support_and_sign(kind: str, dim: int) -> None:
    h = 0.5
    r = np.linspace(0.0, 3.0 * h, 301)
    w, dw = evaluate_kernel(kind, dim, r, h)
    assert np.all(w[r >= 2 * h] == 0.0) and np.all(dw[r >= 2 * h] == 0.0)
    assert np.all(w[r < 2 * h] > 0.0)
    assert np.all(dw[(r > 0) & (r < 2 * h)] < 0.0)  # monotonically decreasing
    assert abs(dw[0]) < 1e-12  # smooth at the origin


@pytest.mark.parametrize("kind", KINDS)
def test_lattice_sum_3d(kind: str) -> None:
    """On a cubic lattice with h = 1.3 dx the SPH sum Σ_j V_j W_ij reproduces 1 within a few per mille."""
    dx = 1.0
    g = np.arange(-4, 5) * dx
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    r = np.sqrt(X**2 + Y**2 + Z**2).ravel()
    w, _ = evaluate_kernel(kind, 3, r, 1.3 * dx)
    assert abs(w.sum() * dx**3 - 1.0) < 0.02


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_factor_is_dwdr_over_r(kind: str, dim: int) -> None:
    """The neighbour loops' form (W, (1/r) dW/dr from 1/h, with selects) is the same function as W, dW/dr."""
    h = 0.8
    r = np.linspace(0.0, 2.5 * h, 1001)
    w, dw = evaluate_kernel(kind, dim, r, h)
    w2, f = evaluate_gradient_factor(kind, dim, r, h)
    np.testing.assert_allclose(w2, w, rtol=0.0, atol=1e-14 * w.max())
    np.testing.assert_allclose(f * r, dw, rtol=0.0, atol=1e-14 * np.abs(dw).max())
    assert np.all(f[r >= 2 * h] == 0.0) and np.all(w2[r >= 2 * h] == 0.0)
    # finite at r = 0: the limit of (1/r) dW/dr is d²W/dr²(0), estimated from the next points
    assert np.isfinite(f[0]) and f[0] < 0.0
    assert abs(f[0] - f[1]) < 1e-2 * abs(f[0])
