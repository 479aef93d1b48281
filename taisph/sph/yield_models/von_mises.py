"""von Mises yield: a pressure-independent yield stress Y (Wilkins 1964)."""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.params import Block, Param, YieldModel


def _check(v, ctx):
    if v.get("yield_stress", 0.0) <= 0:
        raise ctx.err("yield_stress", v.get("yield_stress"), "von Mises yield needs yield_stress > 0")


PARAMS = Block("von_mises", first=22, check=_check, params=(
    Param("YIELD_Y", "yield_stress", "von Mises yield stress Y (intact, pressure-independent), Pa",
          nonneg=True),
))
(YIELD_Y,) = PARAMS.columns


@ti.func
def von_mises_yield(p, u, d, mid, mp: ti.template()):
    """Y = YIELD_Y, independent of p, u and damage."""
    return mp[mid, YIELD_Y]


MODEL = YieldModel("von_mises", id=1, params=PARAMS, yield_stress=von_mises_yield)
