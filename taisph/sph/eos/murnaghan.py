"""Murnaghan  p = (K₀/n) [(ρ/ρ₀)^n − 1],  c² = (K₀/ρ₀) (ρ/ρ₀)^(n−1)  (e.g. Melosh 1989, eq. 3.3.3)."""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.params import BULK_K0, RHO0, Block, EosModel, Param


def _check(v, ctx):
    if v.get("bulk_modulus", 0.0) <= 0.0:
        raise ctx.err("bulk_modulus", v.get("bulk_modulus"), "Murnaghan EOS needs bulk_modulus > 0")
    if v.get("murnaghan_n", 0.0) <= 0.0:
        raise ctx.err("murnaghan_n", v.get("murnaghan_n"), "Murnaghan EOS needs n > 0")


PARAMS = Block("murnaghan", first=8, check=_check, params=(
    Param("MURN_N", "murnaghan_n", "pressure derivative of the bulk modulus, n"),
))
(MURN_N,) = PARAMS.columns


@ti.func
def murnaghan_derivatives(rho, u, mid, mp: ti.template()):
    """Murnaghan p = (K₀/n)[(ρ/ρ₀)^n − 1] (e.g. Melosh 1989, eq. 3.3.3); returns (p, ∂p/∂ρ, ∂p/∂u).

    ∂p/∂ρ = (K₀/ρ₀)(ρ/ρ₀)^(n−1), independent of u.
    """
    rho0 = mp[mid, RHO0]
    k0 = mp[mid, BULK_K0]
    n = mp[mid, MURN_N]
    eta = rho / rho0
    etan1 = eta ** (n - 1.0)
    return ti.Vector([k0 / n * (etan1 * eta - 1.0), k0 / rho0 * etan1, 0.0 * u])


MODEL = EosModel("murnaghan", id=1, params=PARAMS, derivatives=murnaghan_derivatives, condensed=True)
