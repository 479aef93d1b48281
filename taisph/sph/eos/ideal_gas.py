"""Ideal gas  p = (γ − 1) ρ u,  c² = γ (γ − 1) u."""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.params import Block, EosModel, Param


def _check(v, ctx):
    if v.get("gamma", 0.0) <= 1.0:
        raise ctx.err("gamma", v.get("gamma"), "ideal gas needs gamma > 1")


PARAMS = Block("ideal_gas", first=6, check=_check, params=(
    Param("GAMMA", "gamma", "adiabatic index"),
))
(GAMMA,) = PARAMS.columns


@ti.func
def ideal_gas_derivatives(rho, u, mid, mp: ti.template()):
    """Ideal gas p = (γ − 1) ρ u; returns (p, ∂p/∂ρ|_u, ∂p/∂u|_ρ)."""
    g1 = mp[mid, GAMMA] - 1.0
    return ti.Vector([g1 * rho * u, g1 * u, g1 * rho])


MODEL = EosModel("ideal_gas", id=0, params=PARAMS, derivatives=ideal_gas_derivatives, condensed=False)
