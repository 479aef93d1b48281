"""Drucker–Prager yield for rock:  Y = c + μ_i p, bounded by [0, Y_M]."""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.params import Block, Param, YieldModel


def check_pressure_dependent(v, ctx, name):
    """The checks Drucker–Prager and Collins et al. share: μ_i > 0 and Y_M > c."""
    if v.get("friction_intact", 0.0) <= 0:
        raise ctx.err("friction_intact", v.get("friction_intact"), f"{name} needs friction_intact > 0")
    if v.get("yield_limit", 0.0) <= v.get("cohesion", 0.0):
        raise ctx.err("yield_limit", v.get("yield_limit"), f"{name} needs yield_limit > cohesion")


PARAMS = Block("drucker_prager", first=23, check=lambda v, ctx: check_pressure_dependent(v, ctx, "drucker_prager"),
               params=(
    Param("COHESION", "cohesion", "c (intact cohesion, the yield stress at p = 0), Pa", nonneg=True),
    Param("FRICTION_I", "friction_intact", "intact internal-friction coefficient mu_i", nonneg=True),
    Param("YIELD_M", "yield_limit", "limiting strength at high pressure Y_M (von Mises limit), Pa", nonneg=True),
))
COHESION, FRICTION_I, YIELD_M = PARAMS.columns


@ti.func
def drucker_prager_yield(p, u, d, mid, mp: ti.template()):
    """Y = min(max(c + μ_i p, 0), Y_M)."""
    return ti.min(ti.max(mp[mid, COHESION] + mp[mid, FRICTION_I] * p, 0.0), mp[mid, YIELD_M])


MODEL = YieldModel("drucker_prager", id=2, params=PARAMS, yield_stress=drucker_prager_yield)
