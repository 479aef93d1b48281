"""Per-particle vectors and matrices in Taichi ndarrays: the small helpers the SPH kernels share.

A d-vector of particle i is stored as ``a[i, k]`` and a d×d matrix as ``a[i, r, c]`` (numpy shapes
(n, d) and (n, d, d)); these read and write them as ``ti.Vector`` / ``ti.Matrix`` with the dimension a
compile-time constant.
"""

import taichi as ti


@ti.func
def matrix_at(a: ti.template(), i, dim: ti.template()):
    """The dim×dim matrix ``a[i, :, :]``."""
    return ti.Matrix([[a[i, r, c] for c in ti.static(range(dim))] for r in ti.static(range(dim))])


@ti.func
def store_vector(a: ti.template(), i, val, dim: ti.template()):
    """``a[i, :] = val`` for a dim-vector."""
    for k in ti.static(range(dim)):
        a[i, k] = val[k]


@ti.func
def store_matrix(a: ti.template(), i, val, dim: ti.template()):
    """``a[i, :, :] = val`` for a dim×dim matrix."""
    for r in ti.static(range(dim)):
        for c in ti.static(range(dim)):
            a[i, r, c] = val[r, c]
