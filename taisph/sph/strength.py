r"""Elastic–plastic strength: Hooke's law with the Jaumann rate, and the yield criteria.

**Stress rate** (Hooke's law, Jaumann co-rotational rate; Libersky & Petschek 1991, Benz & Asphaug 1994):

    dS^{αβ}/dt = 2μ (ε̇^{αβ} − ⅓ δ^{αβ} ε̇^{γγ}) + S^{αγ} R^{βγ} + S^{βγ} R^{αγ},
    R^{αβ} = ½ (∂_β v^α − ∂_α v^β).

In matrix form the rotation terms are R S − S R = R S + S Rᵀ: a body in rigid rotation with spin
tensor R carries its stress along, S(t) = Q(t) S₀ Q(t)ᵀ with dQ/dt Qᵀ = R (this sign is checked by
``tests/test_strength.py``; the seed's form S^{αγ}R^{γβ} + S^{βγ}R^{γα} = S R − R S rotates the stress
the wrong way).  The ⅓ is used in every dimension: 2D runs are plane strain and 1D runs uniaxial
strain, and the untracked diagonal components are implied by tracelessness (see :func:`j2`).

**Yield** (applied after every integrator stage by radial return, S ← f S):

    f = min(Y / √(3 J₂), 1),   J₂ = ½ S^{αβ} S^{αβ}      (von Mises; Wilkins 1964)

This is the radial return onto the von Mises cylinder, √(3J₂) = Y.  The seed's slide gives
f = min(Y²/(3 J₂), 1) (Benz & Asphaug 1994, eq. 4.4), which returns a state beyond yield to *inside*
the surface by a factor Y/√(3J₂); we use the consistent radial return and document the choice.

Pressure-dependent yield (rock):
* Drucker–Prager:  Y = c + μ_i p, bounded by [0, Y_M]
* Collins et al. (2004):  Y_i = c + μ_i p / (1 + μ_i p / (Y_M − c)),  Y_d = μ_d p (≤ Y_i),
  Y = (1 − D) Y_i + D Y_d
(one module per criterion in :mod:`taisph.sph.yield_models`) and melt weakening Y ← Y (1 − u/u_melt)
for u < u_melt, 0 above (a linear form of the thermal softening of Collins et al. 2004, eq. 14 without
the exponent; u_melt = 0 switches it off).
"""

import taichi as ti

from taisph.sph.pairs import matrix_at, store_matrix
from taisph.sph.params import Block, Param
from taisph.sph.porosity import POROUS
from taisph.sph.yield_models import YIELD_BY_NAME, YIELD_MODELS


def _check(v, ctx):
    """A solid needs a condensed EOS and μ > 0; the yield model's own check (only for a solid)."""
    if v["has_strength"]:
        if not ctx.eos.condensed:
            raise ctx.err("has_strength", True, f"a material with strength needs a condensed EOS, not {ctx.eos.name!r}")
        if v.get("shear_modulus", 0.0) <= 0:
            raise ctx.err("shear_modulus", v.get("shear_modulus"), "a material with strength needs > 0")
    ctx.default("yield_model", "von_mises" if v["has_strength"] and v.get("yield_stress", 0.0) > 0 else "none",
                "von Mises if a yield stress is given, else elastic")
    ym = v["yield_model"]
    if ym not in YIELD_BY_NAME:
        raise ctx.err("yield_model", ym, f"one of {', '.join(YIELD_BY_NAME)}")
    model = YIELD_BY_NAME[ym]
    if v["has_strength"] and model.params is not None and model.params.check is not None:
        model.params.check(v, ctx)


PARAMS = Block("strength", first=18, check=_check, params=(
    Param("HAS_STRENGTH", "has_strength", "1 for a solid (deviatoric stress evolved), 0 for a fluid", kind="bool",
          default=False, fill=False, why="fluid (no deviatoric stress)"),
    Param("SHEAR_MU", "shear_modulus", "shear modulus, Pa", nonneg=True, attr="mu"),
    Param("YIELD_MODEL", "yield_model", "yield model (its id; none for a fluid)", kind="choice", default="none"),
    Param("MELT_U", "melt_energy", "melt specific energy (strength -> 0 at u = MELT_U), J/kg; 0: no weakening",
          nonneg=True),
))
HAS_STRENGTH, SHEAR_MU, YIELD_MODEL, MELT_U = PARAMS.columns
YIELD_NONE = YIELD_BY_NAME["none"].id
_YIELDING = tuple(m for m in YIELD_MODELS if m.yield_stress is not None)   # all but "none" (static loop)


@ti.func
def j2(s, dim: ti.template()):
    """Second invariant J₂ = ½ S:S of the full 3-D deviator implied by the dim-dimensional S.

    Missing diagonal components follow from tr S = 0: in 2D (plane strain) S_zz = −(S_xx + S_yy); in 1D
    (uniaxial strain) S_yy = S_zz = −S_xx/2.
    """
    ss = 0.0
    for a in ti.static(range(dim)):
        for b in ti.static(range(dim)):
            ss += s[a, b] * s[a, b]
    tr = s.trace()
    if ti.static(dim == 2):
        ss += tr * tr
    elif ti.static(dim == 1):
        ss += 0.5 * tr * tr
    return 0.5 * ss


@ti.func
def yield_stress(p, u, d, mid, mp: ti.template()):
    """Yield stress Y(p, D, u) of material ``mid`` (see module docstring): the registered yield model's
    (:mod:`taisph.sph.yield_models`, a static if-chain on ``YIELD_MODEL``), times the melt weakening; none
    (1e300) for an elastic solid."""
    model = ti.cast(mp[mid, YIELD_MODEL] + 0.5, ti.i32)
    y = 1e300
    for k in ti.static(range(len(_YIELDING))):
        if model == _YIELDING[k].id:
            y = _YIELDING[k].yield_stress(p, u, d, mid, mp)
    um = mp[mid, MELT_U]
    if um > 0.0 and model != YIELD_NONE:
        y *= ti.max(1.0 - u / um, 0.0)
    return y


@ti.kernel
def stress_rate(S: ti.types.ndarray(), eps_dot: ti.types.ndarray(), rot: ti.types.ndarray(),
                alpha_p: ti.types.ndarray(), mat: ti.types.ndarray(), mp: ti.types.ndarray(), n: ti.i32,
                dS: ti.types.ndarray(), dim: ti.template()):
    """dS/dt from Hooke's law with the Jaumann rate (module docstring); zero for fluids.

    A porous material (p–α) has the shear modulus of its matrix over the distension, μ = μ_s/α
    (Jutzi et al. 2008)."""
    for i in range(n):
        mid = mat[i]
        out = ti.Matrix.zero(float, dim, dim)
        if mp[mid, HAS_STRENGTH] > 0.5:
            mu = mp[mid, SHEAR_MU]
            if mp[mid, POROUS] > 0.5:
                mu /= ti.max(alpha_p[i], 1.0)
            e = matrix_at(eps_dot, i, dim)
            r = matrix_at(rot, i, dim)
            s = matrix_at(S, i, dim)
            out = 2.0 * mu * (e - ti.Matrix.identity(float, dim) * (e.trace() / 3.0)) + r @ s - s @ r
        store_matrix(dS, i, out, dim)


@ti.kernel
def plastic_return(S: ti.types.ndarray(), p: ti.types.ndarray(), u: ti.types.ndarray(),
                   damage: ti.types.ndarray(), mat: ti.types.ndarray(), mp: ti.types.ndarray(),
                   n: ti.i32, accumulate: ti.i32, plastic_strain: ti.types.ndarray(), dim: ti.template()):
    """Radial return S ← min(Y/√(3J₂), 1) S; accumulates the equivalent plastic strain ΔS_eq/(3μ)."""
    for i in range(n):
        mid = mat[i]
        if mp[mid, HAS_STRENGTH] > 0.5:
            s = matrix_at(S, i, dim)
            jj = j2(s, dim)
            y = yield_stress(p[i], u[i], damage[i], mid, mp)
            seq = ti.sqrt(3.0 * jj)
            if seq > y:
                f = 0.0
                if seq > 0.0:
                    f = y / seq
                store_matrix(S, i, f * s, dim)
                mu = mp[mid, SHEAR_MU]
                if mu > 0.0 and accumulate:
                    plastic_strain[i] += (seq - y) / (3.0 * mu)
