r"""Sub-resolution porosity: the p–α model of Jutzi, Benz & Michel (2008) (after Herrmann 1969; Carroll &
Holt 1972).

Distension α = ρ_s/ρ ≥ 1 (ρ_s the density of the solid matrix, ρ the bulk density of the particle).

* **EOS** on the matrix:  p = P_s(ρ_s, u)/α with ρ_s = αρ, P_s the material's EOS (after its tension
  cut-off).  Sound speed linearly between the matrix value c_s(ρ_s, u) at α = 1 and the sound speed of
  the uncompacted material c_e = ``CS_POROUS`` at α = α₀ (Jutzi et al. 2008; miluphcuda, Schäfer et al.
  2016):  c = c_s + (c_e − c_s)(α − 1)/(α₀ − 1).
* **Crush curve** (quadratic form, α_e = α₀ in the elastic regime):

      α(p) = α₀                                        p ≤ p_e
      α(p) = 1 + (α₀ − 1) (p_s − p)² / (p_s − p_e)²    p_e < p < p_s
      α(p) = 1                                        p ≥ p_s

* **Distension rate** along the crush curve, from p = P_s(αρ, u)/α and α = α(p) by the chain rule
  (Jutzi et al. 2008, eq. 12–13):

      dα/dt = (dα/dp) [ (du/dt) ∂P_s/∂u + α (dρ/dt) ∂P_s/∂ρ_s ] / [ α + (dα/dp)(p − ρ ∂P_s/∂ρ_s) ]

  It is applied only where the state is on (or beyond) the crush curve, α ≥ α(p), and only while
  compacting (dα/dt < 0): compaction is irreversible, so α never increases; unloading and reloading
  below the curve are elastic (dα/dt = 0).  After each integrator stage α is clamped to
  [1, α at the start of the step] and a state left above the curve by the explicit step is returned onto
  it (:func:`distension_limit`, like a plastic radial return), so every state lies on or below α(p).
* **Shear modulus** of the porous material: μ = μ_s/α, i.e. the deviatoric stress of the bulk is the
  matrix stress divided by α, as the pressure is (Jutzi et al. 2008 scale all matrix stresses by 1/α).
  :func:`taisph.sph.strength.stress_rate` uses it in Hooke's law for porous materials (the Jaumann terms
  keep their form).  The fracture model keeps the matrix Young's modulus (E of the solid that holds the flaws).

The initial state of a porous body is ρ = ρ₀/α₀ and α = α₀ (``taisph.setup.scene``), so that ρ_s = ρ₀
and p = 0 at u = 0.
"""

# no `from __future__ import annotations`: Taichi 1.7 needs evaluated kernel annotations
import taichi as ti

from taisph.sph.eos import pressure_derivatives, pressure_soundspeed
from taisph.sph.params import P_MIN, Block, Param


def _check(v, ctx):
    if v["porous"]:
        if v["alpha0"] <= 1.0:
            raise ctx.err("alpha0", v["alpha0"], "porous material needs initial distension alpha0 > 1")
        if v.get("p_solid", 0.0) <= v.get("p_elastic", 0.0):
            raise ctx.err("p_solid", v.get("p_solid"), "must exceed p_elastic")
        if v.get("cs_porous", 0.0) <= 0:
            raise ctx.err("cs_porous", v.get("cs_porous"), "porous material needs cs_porous > 0")
    elif v["alpha0"] < 1.0:
        raise ctx.err("alpha0", v["alpha0"], "distension must be >= 1")


PARAMS = Block("porosity", first=30, check=_check, params=(
    Param("POROUS", "porous", "1 if the p-alpha model is on", kind="bool", default=False, fill=False,
          why="no porosity model"),
    Param("ALPHA_0", "alpha0", "initial distension", default=1.0, fill=1.0, why="no porosity (distension 1)"),
    Param("P_E", "p_elastic", "elastic limit pressure, Pa", nonneg=True),
    Param("P_S", "p_solid", "full compaction pressure, Pa", nonneg=True),
    Param("CS_POROUS", "cs_porous", "sound speed of the porous material, m/s", nonneg=True),
))
POROUS, ALPHA_0, P_E, P_S, CS_POROUS = PARAMS.columns


@ti.func
def crush_curve(p, alpha0, p_e, p_s):
    """ti.Vector([α(p), dα/dp]) of the quadratic crush curve (module docstring)."""
    a = alpha0
    dadp = 0.0
    if p >= p_s:
        a = 1.0
    elif p > p_e:
        w = p_s - p_e
        q = (p_s - p) / w
        a = 1.0 + (alpha0 - 1.0) * q * q
        dadp = -2.0 * (alpha0 - 1.0) * q / w
    return ti.Vector([a, dadp])


@ti.func
def porous_pressure_soundspeed(rho, u, alpha, mid, mp: ti.template()):
    """ti.Vector([p, c]) of material ``mid`` at bulk density ρ, energy u and distension α.

    p = P_s(αρ, u)/α and c interpolated in α between the matrix and ``CS_POROUS`` (module docstring) for
    a porous material; the plain EOS (:func:`taisph.sph.eos.pressure_soundspeed`) otherwise.
    """
    res = ti.Vector([0.0, 0.0])
    if mp[mid, POROUS] > 0.5:
        a = ti.max(alpha, 1.0)
        pc = pressure_soundspeed(a * rho, u, mid, mp)
        a0 = mp[mid, ALPHA_0]
        f = 0.0
        if a0 > 1.0:
            f = ti.min(ti.max((a - 1.0) / (a0 - 1.0), 0.0), 1.0)
        res = ti.Vector([pc[0] / a, pc[1] + f * (mp[mid, CS_POROUS] - pc[1])])
    else:
        res = pressure_soundspeed(rho, u, mid, mp)
    return res


@ti.kernel
def distension_rate(rho: ti.types.ndarray(), u: ti.types.ndarray(), drho: ti.types.ndarray(),
                    du: ti.types.ndarray(), alpha_p: ti.types.ndarray(), mat: ti.types.ndarray(),
                    mp: ti.types.ndarray(), n: ti.i32, dalpha_p: ti.types.ndarray()):
    """dα/dt along the crush curve (module docstring).  The porous shear modulus μ = μ_s/α is applied by
    :func:`taisph.sph.strength.stress_rate`."""
    for i in range(n):
        mid = mat[i]
        rate = 0.0
        if mp[mid, POROUS] > 0.5:
            a = ti.max(alpha_p[i], 1.0)
            if a > 1.0:
                d = pressure_derivatives(a * rho[i], u[i], mid, mp)   # P_s, ∂P_s/∂ρ_s, ∂P_s/∂u
                p = ti.max(d[0], mp[mid, P_MIN]) / a
                cc = crush_curve(p, mp[mid, ALPHA_0], mp[mid, P_E], mp[mid, P_S])
                dadp = cc[1]
                if cc[0] <= a * (1.0 + 1e-12) and dadp < 0.0:
                    num = du[i] * d[2] + a * drho[i] * d[1]
                    den = a + dadp * (p - rho[i] * d[1])
                    if den > 0.0:
                        rate = ti.min(dadp * num / den, 0.0)
        dalpha_p[i] = rate


@ti.func
def _curve_excess(a, rho, u, mid, mp: ti.template()):
    """(f, df/dα) of f(α) = α − α_crush(P_s(αρ, u)/α): f > 0 means more porous than the curve allows."""
    d = pressure_derivatives(a * rho, u, mid, mp)
    p = ti.max(d[0], mp[mid, P_MIN]) / a
    cc = crush_curve(p, mp[mid, ALPHA_0], mp[mid, P_E], mp[mid, P_S])
    dp_da = (rho * d[1] - p) / a            # ∂/∂α of P_s(αρ, u)/α at fixed ρ, u
    return ti.Vector([a - cc[0], 1.0 - cc[1] * dp_da])


@ti.kernel
def distension_limit(alpha_p: ti.types.ndarray(), alpha_start: ti.types.ndarray(), rho: ti.types.ndarray(),
                     u: ti.types.ndarray(), mat: ti.types.ndarray(), mp: ti.types.ndarray(), n: ti.i32):
    """After each stage: α ← clamp(α, 1, α at the start of the step); then, if the state lies above the
    crush curve (α > α(p), p = P_s(αρ, u)/α), return it onto the curve by solving α = α(P_s(αρ, u)/α)
    in [1, α] (safeguarded Newton, at fixed ρ and u).  This removes the O(dt) lag of the explicit rate
    where compaction switches on (e.g. at p = p_e), so states never lie above the curve.  Non-porous
    materials keep α = 1.
    """
    for i in range(n):
        mid = mat[i]
        a = 1.0
        if mp[mid, POROUS] > 0.5:
            a = ti.min(ti.max(alpha_p[i], 1.0), ti.max(alpha_start[i], 1.0))
            fa = _curve_excess(a, rho[i], u[i], mid, mp)
            if a > 1.0 and fa[0] > 1e-14 * a:
                lo = 1.0
                hi = a
                x = a
                fx = fa
                for _it in range(40):
                    if fx[0] > 0.0:
                        hi = x
                    else:
                        lo = x
                    step_ok = fx[1] > 0.0
                    xn = x
                    if step_ok:
                        xn = x - fx[0] / fx[1]
                    if not step_ok or xn <= lo or xn >= hi:
                        xn = 0.5 * (lo + hi)
                    if ti.abs(xn - x) <= 1e-14 * x:
                        x = xn
                        break
                    x = xn
                    fx = _curve_excess(x, rho[i], u[i], mid, mp)
                a = ti.max(ti.min(x, a), 1.0)
        alpha_p[i] = a


@ti.kernel
def crush_curve_kernel(p: ti.types.ndarray(), mat: ti.types.ndarray(), mp: ti.types.ndarray(),
                       alpha: ti.types.ndarray(), dadp: ti.types.ndarray()):
    """α(p[i]) and dα/dp of the crush curve of material mat[i] (tests, diagnostics)."""
    for i in range(p.shape[0]):
        mid = mat[i]
        cc = crush_curve(p[i], mp[mid, ALPHA_0], mp[mid, P_E], mp[mid, P_S])
        alpha[i] = cc[0]
        dadp[i] = cc[1]


@ti.kernel
def porous_eos_kernel(rho: ti.types.ndarray(), u: ti.types.ndarray(), alpha: ti.types.ndarray(),
                      mat: ti.types.ndarray(), mp: ti.types.ndarray(), p: ti.types.ndarray(),
                      cs: ti.types.ndarray()):
    """p[i], cs[i] of the porous EOS (:func:`porous_pressure_soundspeed`) per particle."""
    for i in range(rho.shape[0]):
        pc = porous_pressure_soundspeed(rho[i], u[i], alpha[i], mat[i], mp)
        p[i] = pc[0]
        cs[i] = pc[1]
