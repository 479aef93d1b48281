"""Stiffened gas  p = (γ − 1) ρ u − γ p∞  (Menikoff & Plohr 1989, Rev. Mod. Phys. 61, 75): a liquid
(e.g. water under shock) as an ideal gas under a constant attractive pressure p∞.

∂p/∂ρ|_u = (γ − 1) u,  ∂p/∂u|_ρ = (γ − 1) ρ,  so c² = (γ − 1)(u + p/ρ) = γ (p + p∞)/ρ.
γ is the ideal gas's ``gamma`` column; p∞ = 0 is the ideal gas.
"""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.eos.ideal_gas import GAMMA
from taisph.sph.params import Block, EosModel, Param


def _check(v, ctx):
    if v.get("gamma", 0.0) <= 1.0:
        raise ctx.err("gamma", v.get("gamma"), "stiffened gas needs gamma > 1")
    ctx.default("bulk_modulus", v["gamma"] * v["p_inf"], "bulk modulus K = gamma p_inf (rho c^2 at p = 0)")


PARAMS = Block("stiffened_gas", first=35, check=_check, params=(
    Param("P_INF", "p_inf", "stiffening pressure p_inf of the stiffened gas, Pa", nonneg=True,
          required=True),
))
(P_INF,) = PARAMS.columns


@ti.func
def stiffened_gas_derivatives(rho, u, mid, mp: ti.template()):
    """Stiffened gas p = (γ − 1) ρ u − γ p∞; returns (p, ∂p/∂ρ|_u, ∂p/∂u|_ρ)."""
    g = mp[mid, GAMMA]
    return ti.Vector([(g - 1.0) * rho * u - g * mp[mid, P_INF], (g - 1.0) * u, (g - 1.0) * rho])


MODEL = EosModel("stiffened_gas", id=5, params=PARAMS, derivatives=stiffened_gas_derivatives, condensed=True)
