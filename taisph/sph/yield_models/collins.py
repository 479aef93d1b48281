"""Collins, Melosh & Ivanov (2004) yield for rock, intact and damaged:

    Y_i = c + μ_i p / (1 + μ_i p / (Y_M − c)),  Y_d = μ_d p (≤ Y_i),  Y = (1 − D) Y_i + D Y_d

with c, μ_i, Y_M those of :mod:`taisph.sph.yield_models.drucker_prager`; in tension the intact cohesion
falls linearly to zero at p = −c/μ_i and damaged material holds none.
"""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.params import Block, Param, YieldModel
from taisph.sph.yield_models.drucker_prager import COHESION, FRICTION_I, YIELD_M, check_pressure_dependent

PARAMS = Block("collins", first=26, check=lambda v, ctx: check_pressure_dependent(v, ctx, "collins"), params=(
    Param("FRICTION_D", "friction_damaged", "damaged friction coefficient mu_d", nonneg=True),
))
(FRICTION_D,) = PARAMS.columns


@ti.func
def collins_yield(p, u, d, mid, mp: ti.template()):
    """Y(p, D) of Collins et al. (2004) (module docstring)."""
    c = mp[mid, COHESION]
    mui = mp[mid, FRICTION_I]
    ym = mp[mid, YIELD_M]
    pp = ti.max(p, 0.0)
    yi = c + mui * pp / (1.0 + mui * pp / (ym - c))
    yd = ti.min(mp[mid, FRICTION_D] * pp, yi)
    y = (1.0 - d) * yi + d * yd
    if p < 0.0:
        # tension: intact cohesion reduced linearly to zero at p = -c/μ_i, damaged material has none
        yi_t = ti.max(c + mui * p, 0.0)
        y = (1.0 - d) * yi_t
    return y


MODEL = YieldModel("collins", id=3, params=PARAMS, yield_stress=collins_yield,
                   uses=("cohesion", "friction_intact", "yield_limit"))
