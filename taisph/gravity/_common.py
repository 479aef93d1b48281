"""Argument checks and array plumbing shared by the tree and the direct solver."""

from __future__ import annotations

import math

import numpy as np
import taichi as ti

from taisph import runtime
from taisph.errors import ConfigError, TaisphError
from taisph.gravity.softening import KERNEL, SOFTENINGS


def check_common(capacity: int, G: float, softening: str, eps: float) -> int:
    """Validate the constructor arguments common to both solvers; return the softening mode id."""
    if not isinstance(capacity, (int, np.integer)) or capacity < 1:
        raise ConfigError(None, "gravity.capacity", capacity, "must be an integer >= 1")
    if not math.isfinite(G):
        raise ConfigError(None, "gravity.G", G, "must be a finite number")
    if softening not in SOFTENINGS:
        raise ConfigError(None, "gravity.softening", softening,
                          f"must be one of {', '.join(SOFTENINGS)}")
    if not (math.isfinite(eps) and eps >= 0.0):
        raise ConfigError(None, "gravity.eps", eps, "must be a finite length >= 0")
    return SOFTENINGS[softening]


def _length(a) -> int:
    return int(a.shape[0])


def resolve_n(capacity: int, x, n: int | None) -> int:
    n = _length(x) if n is None else int(n)
    if n < 0 or n > _length(x):
        raise TaisphError(f"gravity: n = {n} outside 0..{_length(x)} (length of x)")
    if n > capacity:
        raise TaisphError(f"gravity: n = {n} exceeds the solver capacity {capacity}")
    return n


def as_input(a, name: str, n: int, ncomp: int = 0):
    """A kernel-ready input array: Taichi ndarrays pass through, numpy is made contiguous in the run's real."""
    if isinstance(a, ti.Ndarray):
        arr = a
    else:
        arr = np.ascontiguousarray(a, dtype=runtime.current().np_real)
    _check_shape(arr, name, n, ncomp)
    return arr


def as_output(a, name: str, n: int, ncomp: int = 0):
    """An output array written in place: a Taichi ndarray or a C-contiguous numpy array of the run's real."""
    if not isinstance(a, ti.Ndarray):
        if not isinstance(a, np.ndarray):
            raise TaisphError(f"gravity: {name} must be a taichi ndarray or a numpy array, got {type(a)}")
        if a.dtype != runtime.current().np_real or not a.flags.c_contiguous or not a.flags.writeable:
            raise TaisphError(f"gravity: output {name} must be a writeable C-contiguous "
                              f"{np.dtype(runtime.current().np_real).name} numpy array")
    _check_shape(a, name, n, ncomp)
    return a


def _check_shape(a, name: str, n: int, ncomp: int) -> None:
    shape = tuple(a.shape)
    ok = len(shape) == (2 if ncomp else 1) and shape[0] >= n and (not ncomp or shape[1] == ncomp)
    if not ok:
        want = f"({n}+, {ncomp})" if ncomp else f"({n}+,)"
        raise TaisphError(f"gravity: {name} has shape {shape}, expected {want} (3-D only)")


def prepare_inputs(capacity: int, mode: int, x, m, h, n: int | None):
    """Resolve n and check x (n, 3), m (n,) and, for kernel softening, h (n,): (n, x, m, h).

    In Plummer mode h is not read; m stands in for it so that the kernels get an array of the right shape."""
    n = resolve_n(capacity, x, n)
    x = as_input(x, "x", n, 3)
    m = as_input(m, "m", n)
    if mode == KERNEL:
        if h is None:
            raise TaisphError("gravity: softening='kernel' needs the smoothing lengths h")
        h = as_input(h, "h", n)
    else:
        h = m
    return n, x, m, h
