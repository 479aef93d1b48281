"""The layout of the per-material parameter table that all Taichi kernels read, assembled from the models.

Every material of a run is one row of a float array ``mp`` of shape ``(n_materials, N_PARAMS)``;
kernels read ``mp[mat_i, RHO0]`` and so on.  Each parameter is declared once, beside the physics that
uses it (:mod:`taisph.sph.params` explains the declaration), in consecutive column blocks:

* :data:`taisph.sph.params.BASE`  EOS id, ρ₀, the EOS limits (cs_min, p_min, rho_min_frac), K
* one block per equation of state (:mod:`taisph.sph.eos`, registered in ``EOS_MODELS``)
* :mod:`taisph.sph.strength`  has_strength, μ, the yield model's id, melt energy
* one block per yield model (:mod:`taisph.sph.yield_models`, registered in ``YIELD_MODELS``)
* :data:`FRACTURE` below  Weibull flaws and crack speed (read by :mod:`taisph.sph.damage`)
* :mod:`taisph.sph.porosity`  the p–α model

then, from column ``TAB_START = N_PARAMS`` on, the (ρ, u) table of a tabulated EOS
(:mod:`taisph.sph.eos_table`; rows are padded to the longest table).

This module orders the blocks (:data:`BLOCKS`), checks that their columns tile ``0 .. N_PARAMS − 1``
without gap or overlap, and derives :data:`SPEC` (every parameter, the table's columns in order, then the
keys without a column), :data:`PARAM_NAMES`, :data:`PARAM_INDEX`, ``EOS_NAMES`` and the model ids.  It
re-exports every column constant (``matparams.TIL_A`` ...) for numpy-side code and tests; a kernel
module imports its columns from the module that declares them.
"""

from __future__ import annotations

from taisph.sph import porosity, strength
from taisph.sph.eos import EOS_MODELS
from taisph.sph.params import BASE, TAB_START, Block, Param
from taisph.sph.yield_models import YIELD_MODELS


def _check_fracture(v, ctx) -> None:
    if not 0.0 < v["crack_speed_frac"] <= 1.0:
        raise ctx.err("crack_speed_frac", v["crack_speed_frac"], "must be in (0, 1]")
    if v.get("weibull_k", 0.0) > 0 and v.get("weibull_m", 0.0) <= 0:
        raise ctx.err("weibull_m", v.get("weibull_m"), "must be > 0 when weibull_k > 0")


# Declared here rather than in taisph.sph.damage, which imports its columns from this module.
FRACTURE = Block("fracture", first=27, check=_check_fracture, params=(
    Param("WEIBULL_K", "weibull_k", "Weibull flaw density k, m^-3 (0: no flaws)", nonneg=True),
    Param("WEIBULL_M", "weibull_m", "Weibull exponent m", nonneg=True),
    Param("CRACK_SPEED_FRAC", "crack_speed_frac", "crack growth speed / longitudinal wave speed", default=0.4,
          fill=0.4, why="crack speed 0.4 c_l (Benz & Asphaug 1994)"),
))
WEIBULL_K, WEIBULL_M, CRACK_SPEED_FRAC = FRACTURE.columns

# every block, in table order (models' blocks from their registries)
BLOCKS: tuple[Block, ...] = (
    BASE,
    *sorted((m.params for m in EOS_MODELS), key=lambda b: b.first),
    strength.PARAMS,
    *sorted((m.params for m in YIELD_MODELS if m.params is not None), key=lambda b: b.first),
    FRACTURE,
    porosity.PARAMS,
)


def _assemble() -> tuple[tuple[Param, ...], dict[str, int]]:
    columns: list[tuple[int, Param]] = []
    keyed: list[Param] = []
    for block in BLOCKS:
        cols = [p for p in block.params if p.column is not None]
        columns += list(zip(block.columns, cols, strict=True))
        keyed += [p for p in block.params if p.column is None]
    columns.sort(key=lambda cp: cp[0])
    got = [c for c, _ in columns]
    if got != list(range(len(got))):
        raise RuntimeError(f"parameter blocks do not tile the table columns 0..{len(got) - 1}: {got}")
    if len(got) != TAB_START:
        raise RuntimeError(f"{len(got)} scalar columns but TAB_START = {TAB_START} (taisph.sph.params): "
                           "set TAB_START to the number of scalar columns")
    spec = tuple(p for _, p in columns) + tuple(keyed)
    keys = [p.key for p in spec]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise RuntimeError(f"material parameter key(s) declared twice: {', '.join(dup)}")
    return spec, {p.column: c for c, p in columns}


SPEC, COLUMN_OF = _assemble()
N_PARAMS = len(COLUMN_OF)
PARAM_NAMES: tuple[str, ...] = tuple(COLUMN_OF)
PARAM_INDEX: dict[str, int] = dict(COLUMN_OF)
PARAM_OF_KEY: dict[str, Param] = {p.key: p for p in SPEC}

EOS_NAMES: dict[str, int] = {m.name: m.id for m in EOS_MODELS}
YIELD_IDS: dict[str, int] = {m.name: m.id for m in YIELD_MODELS}

# re-exports: every column constant and model id as a module attribute (matparams.TIL_A, EOS_TILLOTSON, ...)
globals().update(COLUMN_OF)
globals().update({f"EOS_{'IDEAL' if m.name == 'ideal_gas' else m.name.upper()}": m.id for m in EOS_MODELS})
globals().update({f"YIELD_{m.name.upper()}": m.id for m in YIELD_MODELS})
