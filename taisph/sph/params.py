"""How a material parameter is declared, and the columns every material row has.

Every material of a run is one row of the float array ``mp`` (shape ``(n_materials, N_PARAMS)``, wider
when a material has a tabulated EOS) that all Taichi kernels read as ``mp[mid, RHO0]``.  A parameter is
declared once, in the module of the physics model that uses it, as a :class:`Param` inside a
:class:`Block` of consecutive columns that starts at an explicit column::

    PARAMS = Block("tillotson", first=9, params=(
        Param("TIL_A", "till_A", "A, Pa", required=True),
        ...
    ))
    TIL_A, ... = PARAMS.columns          # module-level Python ints: Taichi compiles them as constants

From the declarations follow the column names (``PARAM_NAMES``), the TOML keys of the material files,
the fields of :class:`taisph.materials.Material` and their defaults, and the filling of a row
(:mod:`taisph.sph.matparams` assembles them and checks that the blocks tile ``0 .. N_PARAMS - 1``).
An EOS (:class:`EosModel`) or a yield model (:class:`YieldModel`) adds its Taichi function and a check of
its parameters; the check sees the material's values and a small context object (``ctx.err``,
``ctx.default``, ``ctx.eos``, see :class:`CheckContext`), so this room knows no file format and raises nothing itself.

This module also declares :data:`BASE`, the columns every material has (EOS id, reference density, the
EOS limits and the bulk modulus), and :data:`TAB_START`, the first column after the scalar parameters
(a tabulated EOS stores its table there, see :mod:`taisph.sph.eos_table`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

# First column after the scalar parameters: a tabulated EOS's table follows from here.  Must equal the
# number of scalar columns (checked when taisph.sph.matparams assembles the layout); a model that adds
# columns raises it.
TAB_START = 36


@dataclass(frozen=True)
class Param:
    """One material parameter.

    ``column``: name of its column constant (``None`` for a key that is not in the kernels' table, e.g.
    ``description``); ``key``: TOML key, also the :class:`Material` field unless ``attr`` is given;
    ``kind``: "float", "bool", "str", "path" or "choice" (a model name: its id goes into the column);
    ``default``: the Material field's value when the key is absent; ``fill``/``why``: a value the loader
    fills in when the key is absent, cited as "taisph default: <why>"; ``nonneg``: must be >= 0;
    ``required``: the model needs it (a missing key is an error naming the model).
    """

    column: str | None
    key: str
    doc: str
    kind: str = "float"
    default: Any = 0.0
    fill: Any = None
    why: str = ""
    nonneg: bool = False
    required: bool = False
    attr: str | None = None

    @property
    def field(self) -> str:
        """Attribute of :class:`taisph.materials.Material` holding this parameter."""
        return self.attr or self.key


@dataclass(frozen=True)
class Block:
    """Consecutive columns ``first, first + 1, ...`` of the parameter table, one per column Param.

    ``check(v, ctx)`` (optional) validates the parameters after they were read and may fill in derived
    defaults through ``ctx.default``; ``params`` may also hold keys without a column (``column=None``).
    """

    name: str
    first: int
    params: tuple[Param, ...]
    check: Callable[[dict[str, Any], CheckContext], None] | None = None

    @property
    def columns(self) -> tuple[int, ...]:
        """The column of each column Param, in order (unpack them into module-level ints)."""
        cols = [p for p in self.params if p.column is not None]
        return tuple(range(self.first, self.first + len(cols)))

    def column_of(self) -> dict[str, int]:
        return dict(zip((p.column for p in self.params if p.column is not None), self.columns, strict=True))


@dataclass(frozen=True)
class EosModel:
    """An equation of state: name (the ``eos`` key), id (column ``EOS_ID``), its parameter block and
    its Taichi function ``derivatives(rho, u, mid, mp) -> ti.Vector([p, ∂p/∂ρ|_u, ∂p/∂u|_ρ])``.

    ``condensed``: a solid or liquid EOS (may carry strength; gets a sound-speed floor and, for solids,
    a tension cut-off from ``reference_modulus``); ``reference_modulus(v)``: the modulus K those defaults
    use; ``rho_floor``: ρ/ρ₀ below which the EOS is not evaluated (0: none); ``soundspeed``: optional
    Taichi function ``(rho, u, c2, mid, mp) -> c²`` replacing the thermodynamic c² (e.g. a table's cs).
    """

    name: str
    id: int
    params: Block
    derivatives: Callable
    condensed: bool
    reference_modulus: Callable[[dict[str, Any]], float] = field(default=lambda v: v.get("bulk_modulus", 0.0))
    rho_floor: float = 0.0
    soundspeed: Callable | None = None


@dataclass(frozen=True)
class YieldModel:
    """A yield criterion: name (the ``yield_model`` key), id (column ``YIELD_MODEL``), its parameter
    block (keys it reads that another model declared are listed in ``uses``) and its Taichi function
    ``yield_stress(p, u, d, mid, mp) -> Y`` before melt weakening."""

    name: str
    id: int
    params: Block | None
    yield_stress: Callable | None
    uses: tuple[str, ...] = ()


class CheckContext(Protocol):
    """What a model's check may do: report an error on a key, fill a default, see the material's EOS."""

    name: str      # the material's name
    eos: EosModel  # its equation of state

    def err(self, key: str, value: object, reason: str) -> Exception: ...

    def source_of(self, key: str) -> str | None: ...  # the file that gave the key (None: the caller)

    def default(self, key: str, value: Any, why: str) -> None: ...


def _check_limits(v: dict[str, Any], ctx: CheckContext) -> None:
    """EOS limits: tension cut-off, sound-speed floor and density floor (defaults: the materials docs)."""
    if v.get("rho_min_frac", 0.0) >= 1.0:
        raise ctx.err("rho_min_frac", v["rho_min_frac"], "must be < 1 (a fraction of rho0)")
    condensed = ctx.eos.condensed
    k_ref = ctx.eos.reference_modulus(v)
    if condensed and v["has_strength"]:
        ctx.default("p_min", -k_ref, "tension cut-off -A (Tillotson) or -K0 (Murnaghan) for a solid")
    ctx.default("p_min", 0.0, "no tension in a fluid")
    if condensed:
        ctx.default("cs_min", 1e-3 * math.sqrt(k_ref / v["rho0"]), "1e-3 of the bulk sound speed sqrt(K/rho0)")
    ctx.default("cs_min", 0.0, "no sound-speed floor for a gas")


BASE = Block("base", first=0, check=_check_limits, params=(
    Param(None, "description", "free text", kind="str", default=""),
    Param(None, "units", "SI or dimensionless (test problems)", kind="str", default="SI"),
    Param(None, "is_water", "counted as water by the water bookkeeping", kind="bool", default=False),
    Param("EOS_ID", "eos", "equation of state (its id in the table)", kind="choice", default=None),
    Param("RHO0", "rho0", "reference (zero-pressure) density, kg/m^3", default=None),
    Param("CS_MIN", "cs_min", "sound-speed floor, m/s", nonneg=True),
    Param("P_MIN", "p_min", "minimum pressure (tension cut-off), Pa; p < P_MIN is set to P_MIN"),
    Param("RHO_MIN_FRAC", "rho_min_frac", "density floor as a fraction of RHO0 (EOS evaluated at no less)",
          nonneg=True, fill=0.0, why="no density floor"),
    Param("BULK_K0", "bulk_modulus", "bulk modulus at zero pressure, Pa (also the elastic K)", nonneg=True,
          attr="K"),
))
EOS_ID, RHO0, CS_MIN, P_MIN, RHO_MIN_FRAC, BULK_K0 = BASE.columns
