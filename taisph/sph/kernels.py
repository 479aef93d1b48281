r"""Smoothing kernels W(r, h) and dW/dr in 1, 2 and 3 dimensions.

Convention (all kernels): the smoothing length is ``h`` and the support radius is ``2h``, with
q = r/h in [0, 2].  For the Wendland kernels s = q/2 = r/(2h) in [0, 1].

* Cubic B-spline (Monaghan & Lattanzio 1985; Monaghan 1992, ARA&A 30, 543):
  W = σ_d / h^d · { 1 − 3/2 q² + 3/4 q³ (q < 1);  ¼ (2 − q)³ (1 ≤ q < 2) },
  σ₁ = 2/3, σ₂ = 10/(7π), σ₃ = 1/π.
* Wendland C2, C4, C6 (Wendland 1995; Dehnen & Aly 2012, MNRAS 425, 1068, table 1), with H = 2h:
  W = σ_d / H^d · ψ(s), where in 2D and 3D
  C2: ψ = (1−s)⁴(1+4s),           σ₂ = 7/π,      σ₃ = 21/(2π)
  C4: ψ = (1−s)⁶(1+6s+35/3 s²),   σ₂ = 9/π,      σ₃ = 495/(32π)
  C6: ψ = (1−s)⁸(1+8s+25s²+32s³), σ₂ = 78/(7π),  σ₃ = 1365/(64π)
  and in 1D
  C2: ψ = (1−s)³(1+3s),           σ₁ = 5/4
  C4: ψ = (1−s)⁵(1+5s+8s²),       σ₁ = 3/2
  C6: ψ = (1−s)⁷(1+7s+19s²+21s³), σ₁ = 55/32

The ``kind`` and ``dim`` arguments of the Taichi functions are compile-time constants
(``ti.template()`` in the calling kernel), so each kernel compiles to straight-line code.
"""


import math

import numpy as np
import taichi as ti

CUBIC_SPLINE = 0
WENDLAND_C2 = 1
WENDLAND_C4 = 2
WENDLAND_C6 = 3

KERNEL_NAMES = {
    "cubic_spline": CUBIC_SPLINE,
    "wendland_c2": WENDLAND_C2,
    "wendland_c4": WENDLAND_C4,
    "wendland_c6": WENDLAND_C6,
}

SUPPORT = 2.0  # support radius in units of h, for every kernel

_PI = math.pi


def sigma(kind: int, dim: int) -> float:
    """Normalisation constant σ_d of a kernel, for W = σ_d/h^d f(q) (cubic) or σ_d/(2h)^d ψ(s) (Wendland)."""
    if kind == CUBIC_SPLINE:
        return (2.0 / 3.0, 10.0 / (7.0 * _PI), 1.0 / _PI)[dim - 1]
    table = {
        WENDLAND_C2: (5.0 / 4.0, 7.0 / _PI, 21.0 / (2.0 * _PI)),
        WENDLAND_C4: (3.0 / 2.0, 9.0 / _PI, 495.0 / (32.0 * _PI)),
        WENDLAND_C6: (55.0 / 32.0, 78.0 / (7.0 * _PI), 1365.0 / (64.0 * _PI)),
    }
    return table[kind][dim - 1]


@ti.func
def _psi(s, kind: ti.template(), dim: ti.template()):
    """Wendland shape function ψ(s) and its derivative dψ/ds, for 0 ≤ s ≤ 1 (from :func:`_psi_dpsi_over_s`)."""
    f, g = _psi_dpsi_over_s(s, kind, dim)
    return f, s * g


@ti.func
def kernel_w_dwdr(r, h, kind: ti.template(), dim: ti.template()):
    """W(r, h) and ∂W/∂r at distance r ≥ 0 for smoothing length h (support 2h)."""
    w = 0.0
    dw = 0.0
    q = r / h
    if ti.static(kind == CUBIC_SPLINE):
        norm = ti.static(sigma(CUBIC_SPLINE, dim)) / h**dim
        if q < 1.0:
            w = norm * (1.0 - 1.5 * q * q + 0.75 * q**3)
            dw = norm / h * (-3.0 * q + 2.25 * q * q)
        elif q < 2.0:
            t = 2.0 - q
            w = norm * 0.25 * t**3
            dw = -norm / h * 0.75 * t * t
    else:
        if q < 2.0:
            big_h = 2.0 * h
            norm = ti.static(sigma(kind, dim)) / big_h**dim
            f, df = _psi(0.5 * q, kind, dim)
            w = norm * f
            dw = norm / big_h * df
    return w, dw


@ti.func
def _psi_dpsi_over_s(s, kind: ti.template(), dim: ti.template()):
    """Wendland ψ(s) and (1/s) dψ/ds, for 0 ≤ s ≤ 1 (every dψ/ds of :func:`_psi` carries a factor s)."""
    t = 1.0 - s
    f = 0.0
    g = 0.0
    if ti.static(dim == 1):
        if ti.static(kind == WENDLAND_C2):
            f = t**3 * (1.0 + 3.0 * s)
            g = -12.0 * t**2
        elif ti.static(kind == WENDLAND_C4):
            f = t**5 * (1.0 + 5.0 * s + 8.0 * s * s)
            g = -14.0 * (1.0 + 4.0 * s) * t**4
        else:
            f = t**7 * (1.0 + 7.0 * s + 19.0 * s * s + 21.0 * s**3)
            g = -6.0 * (3.0 + 18.0 * s + 35.0 * s * s) * t**6
    else:
        if ti.static(kind == WENDLAND_C2):
            f = t**4 * (1.0 + 4.0 * s)
            g = -20.0 * t**3
        elif ti.static(kind == WENDLAND_C4):
            f = t**6 * (1.0 + 6.0 * s + 35.0 / 3.0 * s * s)
            g = -56.0 / 3.0 * (1.0 + 5.0 * s) * t**5
        else:
            f = t**8 * (1.0 + 8.0 * s + 25.0 * s * s + 32.0 * s**3)
            g = -22.0 * (1.0 + 7.0 * s + 16.0 * s * s) * t**7
    return f, g


@ti.func
def kernel_w_gradient_factor(r, inv_h, kind: ti.template(), dim: ti.template()):
    """W(r, h) and F = (1/r) ∂W/∂r for ``inv_h`` = 1/h, so that ∇_i W_ij = F (x_i − x_j); (0, 0) for q ≥ 2.

    The same functions as :func:`kernel_w_dwdr`, written with 1/h and without dividing by r where the
    kernel allows: for the cubic spline (1/r) ∂W/∂r = σ_d/h^(d+2) (−3 + 9/4 q) for q < 1 (finite at r = 0)
    and −σ_d/h^(d+1) · ¾ (2 − q)²/r for 1 ≤ q < 2 (r ≥ h there); for the Wendland kernels
    (1/r) ∂W/∂r = σ_d/H^(d+2) (1/s) dψ/ds with H = 2h, a polynomial in s.  The neighbour loops use it:
    a pair then costs one division (1/r, outer shell of the cubic spline only) instead of four.  Written
    with selects instead of branches (every piece evaluated, the one of q = r/h chosen; the outer shell's
    1/r is taken of r where that piece is chosen and of 1 elsewhere, so that every piece is finite, also at
    r = 0), so that a neighbour loop whose iterations are interleaved has no branch per pair.
    """
    q = r * inv_h
    w = 0.0
    f = 0.0
    if ti.static(kind == CUBIC_SPLINE):
        norm = ti.static(sigma(CUBIC_SPLINE, dim)) * inv_h**dim
        inner = q < 1.0
        w_in = norm * (1.0 - 1.5 * q * q + 0.75 * q**3)
        f_in = norm * inv_h * inv_h * (-3.0 + 2.25 * q)
        t = ti.max(2.0 - q, 0.0)
        w_out = norm * 0.25 * t**3
        f_out = -norm * inv_h * 0.75 * t * t / ti.select(inner, 1.0, r)
        w = ti.select(inner, w_in, w_out)
        f = ti.select(inner, f_in, f_out)
    else:
        inv_big_h = 0.5 * inv_h
        norm = ti.static(sigma(kind, dim)) * inv_big_h**dim
        psi, g = _psi_dpsi_over_s(ti.min(0.5 * q, 1.0), kind, dim)
        w = norm * psi
        f = norm * inv_big_h * inv_big_h * g
    return w, f


@ti.func
def kernel_w(r, h, kind: ti.template(), dim: ti.template()):
    """W(r, h)."""
    w, _ = kernel_w_dwdr(r, h, kind, dim)
    return w


@ti.kernel
def _eval_kernel(r: ti.types.ndarray(), h: ti.types.ndarray(), w: ti.types.ndarray(),
                 dw: ti.types.ndarray(), kind: ti.template(), dim: ti.template()):
    for i in range(r.shape[0]):
        a, b = kernel_w_dwdr(r[i], h[i], kind, dim)
        w[i] = a
        dw[i] = b


@ti.kernel
def _eval_gradient_factor(r: ti.types.ndarray(), h: ti.types.ndarray(), w: ti.types.ndarray(),
                          f: ti.types.ndarray(), kind: ti.template(), dim: ti.template()):
    for i in range(r.shape[0]):
        a, b = kernel_w_gradient_factor(r[i], 1.0 / h[i], kind, dim)
        w[i] = a
        f[i] = b


def evaluate_gradient_factor(kind: str | int, dim: int, r: np.ndarray,
                             h: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W and (1/r) dW/dr of :func:`kernel_w_gradient_factor` on numpy arrays (tests)."""
    k = KERNEL_NAMES[kind] if isinstance(kind, str) else int(kind)
    r = np.ascontiguousarray(r, dtype=np.float64)
    hh = np.ascontiguousarray(np.broadcast_to(h, r.shape), dtype=np.float64)
    w = np.zeros_like(r)
    f = np.zeros_like(r)
    _eval_gradient_factor(r, hh, w, f, k, int(dim))
    return w, f


def evaluate_kernel(kind: str | int, dim: int, r: np.ndarray, h: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W and dW/dr on numpy arrays (for tests, plots and users); runs the Taichi functions."""
    k = KERNEL_NAMES[kind] if isinstance(kind, str) else int(kind)
    r = np.ascontiguousarray(r, dtype=np.float64)
    hh = np.ascontiguousarray(np.broadcast_to(h, r.shape), dtype=np.float64)
    w = np.zeros_like(r)
    dw = np.zeros_like(r)
    _eval_kernel(r, hh, w, dw, k, int(dim))
    return w, dw
