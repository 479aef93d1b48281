"""The material models evaluated on numpy arrays: the EOS, its derivatives, the porous EOS and crush curve
of a :class:`taisph.materials.Material`, and the tabulation of an analytic EOS.

They build the material's parameter-table row and run the same Taichi functions as the simulation
(:mod:`taisph.sph.eos`, :mod:`taisph.sph.porosity`) once over the given points: for tests, set-up
(hydrostatic profiles), plots and checks of converted tables, never inside the time loop.  The Taichi
runtime must be initialised (:func:`taisph.runtime.init`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from taisph import runtime
from taisph.io import hdf5
from taisph.materials.library import Material, build_param_table
from taisph.sph.eos import eos_derivatives_kernel, eos_kernel
from taisph.sph.eos_table import fill_table
from taisph.sph.porosity import crush_curve_kernel, porous_eos_kernel


def _prepare(rho, u, material, mat):
    real = runtime.current().np_real
    mats = [material] if isinstance(material, Material) else list(material)
    mp = build_param_table(mats, dtype=real)
    rho_b, u_b = np.broadcast_arrays(np.asarray(rho, dtype=real), np.asarray(u, dtype=real))
    shape = rho_b.shape
    rho_f = np.ascontiguousarray(rho_b.ravel())
    u_f = np.ascontiguousarray(u_b.ravel())
    if mat is None:
        mat_f = np.zeros(rho_f.shape, dtype=np.int32)
    else:
        mat_f = np.ascontiguousarray(np.broadcast_to(np.asarray(mat, dtype=np.int32), shape).ravel())
        if mat_f.size and (mat_f.min() < 0 or mat_f.max() >= len(mats)):
            raise ValueError(f"material index out of range 0..{len(mats) - 1}")
    return rho_f, u_f, mat_f, mp, shape, real


def evaluate_eos(rho: np.ndarray | float, u: np.ndarray | float,
                 material: Material | Sequence[Material], mat: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(p, cs) for arrays (or scalars) of ρ and u, broadcast together, with the cut-offs applied.

    ``material`` is one :class:`taisph.materials.Material` or a list of them; ``mat`` gives each
    point's index into that list (default 0).  Runs the same EOS functions as the simulation
    (for a non-porous material; porous ones go through :func:`evaluate_porous_eos`).
    """
    rho_f, u_f, mat_f, mp, shape, real = _prepare(rho, u, material, mat)
    p = np.zeros_like(rho_f)
    cs = np.zeros_like(rho_f)
    if rho_f.size:
        eos_kernel(rho_f, u_f, mat_f, mp, p, cs)
    return p.reshape(shape), cs.reshape(shape)


def evaluate_eos_derivatives(rho: np.ndarray | float, u: np.ndarray | float,
                             material: Material | Sequence[Material], mat: np.ndarray | None = None
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p, ∂p/∂ρ|_u, ∂p/∂u|_ρ) without the cut-offs, same arguments as :func:`evaluate_eos`."""
    rho_f, u_f, mat_f, mp, shape, real = _prepare(rho, u, material, mat)
    p = np.zeros_like(rho_f)
    dr = np.zeros_like(rho_f)
    du = np.zeros_like(rho_f)
    if rho_f.size:
        eos_derivatives_kernel(rho_f, u_f, mat_f, mp, p, dr, du)
    return p.reshape(shape), dr.reshape(shape), du.reshape(shape)


def _table(material: Material) -> np.ndarray:
    return build_param_table([material], dtype=runtime.current().np_real)


def evaluate_crush_curve(p: np.ndarray | float, material: Material) -> tuple[np.ndarray, np.ndarray]:
    """(α(p), dα/dp) of a material's p–α crush curve (:mod:`taisph.sph.porosity`), with the kernel code."""
    p_f = np.atleast_1d(np.asarray(p, dtype=np.float64)).ravel().copy()
    alpha = np.zeros_like(p_f)
    dadp = np.zeros_like(p_f)
    crush_curve_kernel(p_f, np.zeros(p_f.size, np.int32), _table(material), alpha, dadp)
    return alpha.reshape(np.shape(p)), dadp.reshape(np.shape(p))


def evaluate_porous_eos(rho, u, alpha, material: Material) -> tuple[np.ndarray, np.ndarray]:
    """(p, c) of the porous EOS (:mod:`taisph.sph.porosity`) at bulk density ρ, energy u, distension α."""
    rho_b, u_b, a_b = np.broadcast_arrays(np.asarray(rho, float), np.asarray(u, float),
                                          np.asarray(alpha, float))
    shape = rho_b.shape
    rho_f, u_f, a_f = (np.ascontiguousarray(x.ravel()) for x in (rho_b, u_b, a_b))
    p = np.zeros_like(rho_f)
    cs = np.zeros_like(rho_f)
    porous_eos_kernel(rho_f, u_f, a_f, np.zeros(rho_f.size, np.int32), _table(material), p, cs)
    return p.reshape(shape), cs.reshape(shape)


def tabulate_material(material: Material, rho: np.ndarray, u: np.ndarray, path: str | Path,
                      with_cs: bool = True) -> Path:
    """Tabulate the analytic EOS of ``material`` on the grid ρ × u and write it to ``path``
    (the format of :mod:`taisph.sph.eos_table`, atomically): p uncut (the material's p_min still applies when the
    table is used), cs with the floor of the material."""
    rr, uu = np.meshgrid(np.asarray(rho, float), np.asarray(u, float), indexing="ij")
    p, _, _ = evaluate_eos_derivatives(rr, uu, material)
    cs = evaluate_eos(rr, uu, material)[1] if with_cs else None
    with hdf5.write_file(path) as f:
        fill_table(f, rho, u, p, cs, source=f"taisph.materials.evaluate.tabulate_material({material.name!r})",
                   eos=str(material.eos))
    return Path(path)
