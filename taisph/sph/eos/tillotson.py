"""Tillotson (1962) EOS, all three regions (Melosh 1989, App. II; Benz & Asphaug 1999).

See :func:`tillotson_derivatives` for the formulas and their exact partial derivatives.
"""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.params import RHO0, Block, EosModel, Param

# Smallest ρ/ρ₀ at which the Tillotson formulas are evaluated: keeps ρ₀/ρ finite (ρ = 0 would give
# 0·inf in the expanded branch).  Far below any state that matters: e^{−α(ρ₀/ρ − 1)²} underflows to 0
# already at ρ/ρ₀ ≈ 0.04 for α = 5.
TILLOTSON_ETA_FLOOR = 1e-10


def _check(v, ctx):
    if v["till_A"] <= 0:
        raise ctx.err("till_A", v["till_A"], "must be > 0")
    if v["till_E0"] <= 0:
        raise ctx.err("till_E0", v["till_E0"], "must be > 0")
    if v["till_Ecv"] <= v["till_Eiv"]:
        raise ctx.err("till_Ecv", v["till_Ecv"], f"must exceed till_Eiv = {v['till_Eiv']}")
    ctx.default("bulk_modulus", v["till_A"], "bulk modulus K = Tillotson A")


PARAMS = Block("tillotson", first=9, check=_check, params=(
    Param("TIL_A", "till_A", "A, Pa", required=True, nonneg=True),
    Param("TIL_B", "till_B", "B, Pa", required=True),
    Param("TIL_E0", "till_E0", "u0, J/kg", required=True),
    Param("TIL_EIV", "till_Eiv", "u_iv (incipient vaporisation), J/kg", required=True, nonneg=True),
    Param("TIL_ECV", "till_Ecv", "u_cv (complete vaporisation), J/kg", required=True, nonneg=True),
    Param("TIL_a", "till_a", "a", required=True),
    Param("TIL_b", "till_b", "b", required=True),
    Param("TIL_ALPHA", "till_alpha", "alpha", required=True),
    Param("TIL_BETA", "till_beta", "beta", required=True),
))
TIL_A, TIL_B, TIL_E0, TIL_EIV, TIL_ECV, TIL_a, TIL_b, TIL_ALPHA, TIL_BETA = PARAMS.columns


@ti.func
def tillotson_derivatives(rho, u, mid, mp: ti.template()):
    """Tillotson (1962) EOS as in Melosh (1989, App. II) and Benz & Asphaug (1999).

    η = ρ/ρ₀, μ = η − 1, ω = u/(u₀η²) + 1, z = ρ₀/ρ − 1.

    * compressed or cold (ρ ≥ ρ₀ or u ≤ u_iv):
      p_c = (a + b/ω) ρu + Aμ + Bμ²
    * expanded hot (ρ < ρ₀ and u ≥ u_cv):
      p_e = aρu + [bρu/ω + Aμ e^{−βz}] e^{−αz²}
    * intermediate (ρ < ρ₀, u_iv < u < u_cv): p = (1 − y) p_c + y p_e, y = (u − u_iv)/(u_cv − u_iv).

    Returns (p, ∂p/∂ρ|_u, ∂p/∂u|_ρ), the exact partials of the p above (derived by hand):

    * ∂p_c/∂u = aρ + bρ/ω²,  ∂p_c/∂ρ = au + bu(3ω − 2)/ω² + (A + 2Bμ)/ρ₀
    * ∂p_e/∂u = aρ + e^{−αz²} bρ/ω²,
      ∂p_e/∂ρ = au + e^{−αz²} [bu(3ω − 2)/ω² + A e^{−βz}(1/ρ₀ + βμρ₀/ρ²)
                               + (bρu/ω + Aμe^{−βz}) 2αzρ₀/ρ²]
    * intermediate: the interpolant is differentiated (not c² interpolated), so the derivative in u
      gains (p_e − p_c)/(u_cv − u_iv); the sound speed is then the true one of the p actually used.

    The cold expanded state (ρ < ρ₀, u ≤ u_iv) keeps the compressed formula, whose tension can reach
    −A²/(4B) (at η = 1 − A/(2B)); it is bounded by the material's P_MIN in :func:`pressure_soundspeed`
    and, for solids, by the damage model.  Negative u (a numerical artefact) is evaluated as u = 0,
    which keeps ω ≥ 1; ρ/ρ₀ is floored at TILLOTSON_ETA_FLOOR.
    """
    rho0 = mp[mid, RHO0]
    A = mp[mid, TIL_A]
    B = mp[mid, TIL_B]
    u0 = mp[mid, TIL_E0]
    uiv = mp[mid, TIL_EIV]
    ucv = mp[mid, TIL_ECV]
    a = mp[mid, TIL_a]
    b = mp[mid, TIL_b]
    alpha = mp[mid, TIL_ALPHA]
    beta = mp[mid, TIL_BETA]

    ue = ti.max(u, 0.0)
    r = ti.max(rho, TILLOTSON_ETA_FLOOR * rho0)
    eta = r / rho0
    mu = eta - 1.0
    w = ue / (u0 * eta * eta) + 1.0
    w2 = w * w

    # compressed or cold branch
    pc = (a + b / w) * r * ue + A * mu + B * mu * mu
    dpc_du = a * r + b * r / w2
    dpc_drho = a * ue + b * ue * (3.0 * w - 2.0) / w2 + (A + 2.0 * B * mu) / rho0
    res = ti.Vector([pc, dpc_drho, dpc_du])

    if r < rho0 and ue > uiv:
        z = rho0 / r - 1.0
        dz = rho0 / (r * r)  # = −dz/dρ
        e_alpha = ti.exp(-alpha * z * z)
        e_beta = ti.exp(-beta * z)
        core = b * r * ue / w + A * mu * e_beta
        pe = a * r * ue + core * e_alpha
        dpe_du = a * r + e_alpha * b * r / w2
        dcore_drho = b * ue * (3.0 * w - 2.0) / w2 + A * e_beta * (1.0 / rho0 + beta * mu * dz)
        dpe_drho = a * ue + e_alpha * (dcore_drho + core * 2.0 * alpha * z * dz)
        if ue >= ucv:
            res = ti.Vector([pe, dpe_drho, dpe_du])
        else:
            du = ucv - uiv
            y = (ue - uiv) / du
            res = ti.Vector([
                (1.0 - y) * pc + y * pe,
                (1.0 - y) * dpc_drho + y * dpe_drho,
                (1.0 - y) * dpc_du + y * dpe_du + (pe - pc) / du,
            ])
    return res


# K = A: A is ∂p/∂μ at η = 1, u = 0, so the elastic and the EOS response agree
MODEL = EosModel("tillotson", id=2, params=PARAMS, derivatives=tillotson_derivatives, condensed=True,
                 reference_modulus=lambda v: v["till_A"], rho_floor=TILLOTSON_ETA_FLOOR)
