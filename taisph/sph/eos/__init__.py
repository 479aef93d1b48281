"""Equations of state p(ρ, u) and sound speeds, as Taichi functions dispatched on the material's EOS id.

Every EOS provides the pressure and its two partial derivatives, and the adiabatic sound speed follows
from the one thermodynamic identity (du = (p/ρ²) dρ along an adiabat)

    c² = (∂p/∂ρ)_u + (p/ρ²) (∂p/∂u)_ρ.

One module per EOS in this package (its parameters, their checks and its ``derivatives`` Taichi function,
see :class:`taisph.sph.params.EosModel`), registered in :data:`EOS_MODELS` below; the dispatch on the
material's ``EOS_ID`` is a static if-chain over that tuple.  Registered:

* ideal gas   p = (γ − 1) ρ u,                    c² = γ (γ − 1) u
* isothermal  p = c₀² ρ,                          c² = c₀²
* Murnaghan   p = (K₀/n) [(ρ/ρ₀)^n − 1],          c² = (K₀/ρ₀) (ρ/ρ₀)^(n−1)
* Tillotson (1962), all three regions (Melosh 1989, App. II; Benz & Asphaug 1999), see
  :func:`taisph.sph.eos.tillotson.tillotson_derivatives`.

* stiffened gas  p = (γ − 1) ρ u − γ p∞,          c² = γ (p + p∞)/ρ   (Menikoff & Plohr 1989)
* tabulated   p(ρ, u) bilinear in a (ρ, u) table (ANEOS, SESAME, ... converted to that grid), see
  :mod:`taisph.sph.eos_table`; c from the table's ``cs`` where it has one.

The numpy convenience functions that take a :class:`taisph.materials.Material` (``evaluate_eos`` ...)
are in :mod:`taisph.materials.evaluate`: this room knows only parameter tables.

Limits applied by :func:`pressure_soundspeed`, per material (columns of ``mp``):

* ``RHO_MIN_FRAC``: the EOS is evaluated at ρ_eval = max(ρ, RHO_MIN_FRAC·ρ₀) (default 0: no floor).
* ``P_MIN``: tension cut-off, p ← max(p, P_MIN) (0 for fluids: no tension; −A or −K₀ for solids).
* ``CS_MIN``: sound-speed floor, c ← sqrt(max(c², CS_MIN²)); this also catches c² < 0, which the
  Tillotson compressed/cold formula gives in strongly expanded cold states (ρ/ρ₀ < ½ for A = B) and the
  intermediate interpolant may give near u_iv.

The sound speed is computed from the *uncut* pressure (the EOS as written), so the cut-off does not
change c; only the floor does.
"""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.eos import ideal_gas, isothermal, murnaghan, stiffened_gas, tabulated, tillotson
from taisph.sph.params import CS_MIN, EOS_ID, P_MIN, RHO0, RHO_MIN_FRAC, EosModel

# The registered equations of state: one line each (a new EOS: its module, and one entry here).
EOS_MODELS: tuple[EosModel, ...] = (
    ideal_gas.MODEL,
    isothermal.MODEL,
    murnaghan.MODEL,
    tillotson.MODEL,
    tabulated.MODEL,
    stiffened_gas.MODEL,
)
EOS_BY_NAME: dict[str, EosModel] = {m.name: m for m in EOS_MODELS}
# the models with a density floor of their own, and those that replace the thermodynamic c² (static loops)
_FLOORED = tuple(m for m in EOS_MODELS if m.rho_floor > 0.0)
_OWN_C2 = tuple(m for m in EOS_MODELS if m.soundspeed is not None)


@ti.func
def pressure_derivatives(rho, u, mid, mp: ti.template()):
    """(p, ∂p/∂ρ|_u, ∂p/∂u|_ρ) of material ``mid`` before any cut-off, at ρ_eval = max(ρ, RHO_MIN_FRAC ρ₀).

    For the p–α porosity model (which needs the partials of the matrix EOS) and for
    :func:`pressure_soundspeed`.  An EOS id without an implementation gives (0, 0, 0).
    """
    eos = ti.cast(mp[mid, EOS_ID], ti.i32)
    r = ti.max(rho, mp[mid, RHO_MIN_FRAC] * mp[mid, RHO0])
    res = ti.Vector([0.0, 0.0, 0.0])
    for k in ti.static(range(len(EOS_MODELS))):
        if eos == EOS_MODELS[k].id:
            res = EOS_MODELS[k].derivatives(r, u, mid, mp)
    return res


@ti.func
def pressure_soundspeed(rho, u, mid, mp: ti.template()):
    """ti.Vector([p, c]) of material ``mid`` (row of the parameter table ``mp``) at density ρ, energy u.

    c² = (∂p/∂ρ)_u + (p/ρ²)(∂p/∂u)_ρ with the uncut p (ρ here no less than the model's ``rho_floor`` ρ₀;
    a model's ``soundspeed`` may replace c², e.g. a table's cs); then p ← max(p, P_MIN) and
    c ← sqrt(max(c², CS_MIN²)).
    """
    eos = ti.cast(mp[mid, EOS_ID], ti.i32)
    r = ti.max(rho, mp[mid, RHO_MIN_FRAC] * mp[mid, RHO0])
    for k in ti.static(range(len(_FLOORED))):
        if eos == _FLOORED[k].id:
            r = ti.max(r, _FLOORED[k].rho_floor * mp[mid, RHO0])
    d = pressure_derivatives(rho, u, mid, mp)
    p = d[0]
    c2 = d[1]
    if r > 0.0:  # an empty (rho = 0) gas particle: no 0/0
        c2 += p / (r * r) * d[2]
    for k in ti.static(range(len(_OWN_C2))):
        if eos == _OWN_C2[k].id:
            c2 = _OWN_C2[k].soundspeed(r, u, c2, mid, mp)
    cmin = mp[mid, CS_MIN]
    return ti.Vector([ti.max(p, mp[mid, P_MIN]), ti.sqrt(ti.max(c2, cmin * cmin))])


@ti.kernel
def eos_kernel(rho: ti.types.ndarray(), u: ti.types.ndarray(), mat: ti.types.ndarray(),
               mp: ti.types.ndarray(), p: ti.types.ndarray(), cs: ti.types.ndarray()):
    """p[i], cs[i] from rho[i], u[i] for the material mat[i] (1-D arrays) and parameter table mp."""
    for i in range(rho.shape[0]):
        pc = pressure_soundspeed(rho[i], u[i], mat[i], mp)
        p[i] = pc[0]
        cs[i] = pc[1]


@ti.kernel
def eos_derivatives_kernel(rho: ti.types.ndarray(), u: ti.types.ndarray(), mat: ti.types.ndarray(),
                           mp: ti.types.ndarray(), p: ti.types.ndarray(), dpdrho: ti.types.ndarray(),
                           dpdu: ti.types.ndarray()):
    """Uncut p and its partials (∂p/∂ρ)_u, (∂p/∂u)_ρ, per particle (tests, porosity diagnostics)."""
    for i in range(rho.shape[0]):
        d = pressure_derivatives(rho[i], u[i], mat[i], mp)
        p[i] = d[0]
        dpdrho[i] = d[1]
        dpdu[i] = d[2]
