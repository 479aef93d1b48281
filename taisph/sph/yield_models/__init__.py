"""Yield models: one module per criterion (its parameters, their checks and its ``yield_stress`` Taichi
function, see :class:`taisph.sph.params.YieldModel`), registered in :data:`YIELD_MODELS`.

:func:`taisph.sph.strength.yield_stress` dispatches on the material's ``YIELD_MODEL`` column with a static
if-chain over that tuple; id 0 (``none``) is an elastic solid (no yield).
"""

from taisph.sph.params import YieldModel
from taisph.sph.yield_models import collins, drucker_prager, von_mises

YIELD_NONE_MODEL = YieldModel("none", id=0, params=None, yield_stress=None)

# The registered yield models: one line each (a new criterion: its module, and one entry here).
YIELD_MODELS: tuple[YieldModel, ...] = (
    YIELD_NONE_MODEL,
    von_mises.MODEL,
    drucker_prager.MODEL,
    collins.MODEL,
)
YIELD_BY_NAME: dict[str, YieldModel] = {m.name: m for m in YIELD_MODELS}
