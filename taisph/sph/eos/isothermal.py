"""Isothermal gas  p = c₀² ρ,  c² = c₀² (test problems)."""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.params import Block, EosModel, Param


def _check(v, ctx):
    if v.get("cs0", 0.0) <= 0.0:
        raise ctx.err("cs0", v.get("cs0"), "isothermal EOS needs cs0 > 0")


PARAMS = Block("isothermal", first=7, check=_check, params=(
    Param("CS0", "cs0", "isothermal sound speed, m/s", nonneg=True),
))
(CS0,) = PARAMS.columns


@ti.func
def isothermal_derivatives(rho, u, mid, mp: ti.template()):
    """Isothermal gas p = c₀² ρ (no u dependence); returns (p, ∂p/∂ρ, ∂p/∂u)."""
    c0sq = mp[mid, CS0] * mp[mid, CS0]
    return ti.Vector([c0sq * rho, c0sq, 0.0 * u])


MODEL = EosModel("isothermal", id=3, params=PARAMS, derivatives=isothermal_derivatives, condensed=False)
