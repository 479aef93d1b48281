r"""The SPH right-hand side for fluids and solids: density, velocity gradient, stress, forces, energy.

Two neighbour passes per evaluation, one loop when the density is integrated (see below; the lists are
in :mod:`taisph.sph.neighbors`):

**Pass A** (:func:`density_gradients`), for every particle i:

* continuity  dρ_i/dt = ρ_i Σ_j (m_j/ρ_j) (v_i − v_j)·∇_i W_ij             (ρ_i × the SPH estimate of −∇·v;
  Monaghan 2005, Rep. Prog. Phys. 68, 1703, §2.6).  The design page's Σ_j m_j v_ij·∇_i W_ij (Monaghan 1992,
  eq. 2.19) is the same to first order, but it can drive the density of a particle that has lost contact
  with a stretched body (free surfaces, tension cut-off p_min = 0) to zero or below, and the density rate
  limit then stalls the time step; the volume-weighted form makes dρ/ρ bounded by the velocity divergence.
* summation   ρ_i = Σ_j m_j W_ij (self term included), used when ``density = "summation"``
* velocity gradient  G_i^{αβ} = ∂v^α/∂x^β|_i = Σ_j (m_j/ρ_j)(v_j^α − v_i^α) ∂_β W_ij, optionally times the
  kernel-gradient correction C_i = L_i^{-1}, L_i^{βγ} = Σ_j (m_j/ρ_j)(x_j − x_i)^β ∂_γ W_ij
  (Randles & Libersky 1996; Schäfer et al. 2016 §2.5), which makes G exact for linear velocity fields;
  strain rate ε̇ = ½(G + Gᵀ), rotation rate R = ½(G − Gᵀ), ∇·v = tr G
* XSPH  dx_i/dt = v_i + ε Σ_j 2 m_j/(ρ_i + ρ_j) (v_j − v_i) W_ij          (Monaghan 1989)

**Pass B** (:func:`forces`):

* momentum  dv_i/dt = Σ_j m_j (σ_i/ρ_i² + σ_j/ρ_j² − Π_ij I + (R_i + R_j) f_ij^n) · ∇_i W_ij
* energy, in the form compatible with the momentum equation, so that total energy is conserved by
  the spatial discretisation:
  du_i/dt = −Σ_j m_j v_ij·(σ_i/ρ_i²)·∇_i W_ij + ½ Σ_j m_j Π_ij v_ij·∇_i W_ij
            − ½ Σ_j m_j v_ij·((R_i + R_j) f_ij^n)·∇_i W_ij
  The first term equals (σ_i : G̃_i)/ρ_i = −(p_i/ρ_i)∇·v + S_i:ε̇_i/ρ_i of the design page, with G̃_i the
  uncorrected gradient weighted by ρ_i (the kernel-gradient correction is used for the stress rate only,
  as in miluphcuda, so linear momentum stays conserved to round-off).  The artificial-stress work term is
  included so that the artificial stress conserves energy too.
* Monaghan (1992) viscosity for v_ij·r_ij < 0: Π_ij = (−α c̄ μ_ij + β μ_ij²)/ρ̄,
  μ_ij = h_ij v_ij·r_ij/(r_ij² + 0.01 h_ij²)
* artificial stress (Monaghan 2000; Gray, Monaghan & Swift 2001): f_ij = W(r_ij)/W(Δp), Δp the mean
  initial spacing of the pair; R_i from :func:`stress_and_artificial_stress`.

Symmetrised smoothing length h_ij = (h_i + h_j)/2 everywhere; the kernel support is 2 h_ij.

**One neighbour loop.**  With the continuity density (the default for solids) pass B reads only the state
(ρ_j, c_j, σ_j of the current x, v, ρ, u, S), so :func:`pair_rates` runs both passes in one loop: each
pair's x_ij, r_ij, W_ij and ∇_i W_ij are computed once per right-hand side instead of twice.  With the
summation density the EOS needs the summed ρ first, and the two passes run one after the other.  The
tensorial correction, the artificial stress and XSPH are compile-time switches of the loops (a run
without them carries none of their code), as is the artificial-stress exponent n (n = 4 is two squarings,
with no call to pow in the loop), and pass B's tensor form forms σ_i/ρ_i² ∇_i W_ij once for the
momentum and the energy sums.  A pair's kernel is evaluated from 1/h_ij as W and (1/r) ∂W/∂r
(:func:`taisph.sph.kernels.kernel_w_gradient_factor`), and the packed row holds 1/W(Δp, h): of the five
divisions on a pair's kernel and artificial-stress chain (r/h, σ/h^d, ·/h, ∂W/∂r / r, W/W(Δp)), which
set the loop's speed more than its arithmetic does, one (1/h_ij) or two (1/r in the cubic spline's outer
shell) are left.  The stress, the artificial stress and the packed stress columns come from one
per-particle kernel (:func:`stress_and_pack`), which with the continuity density fills the whole row in
one launch.  Every sum keeps its order over j; Taichi compiles with fast math, so a change of the loop
body may move results at round-off (``tests/test_fused_pass.py`` bounds the fused loop against the two
passes at 1e-13 of each rate's scale).

**Several entries per iteration, no branch per pair.**  The neighbour loop takes :data:`UNROLL` list entries per
iteration (8 in 3D, 4 in 1D and 2D) and has no branch per pair: an entry outside the support 2h_ij (in the
list's skin) or past the end of the list gets W_ij = ∇_i W_ij = 0 by a select and adds zeros, the kernel's
pieces are selected (:func:`~taisph.sph.kernels.kernel_w_gradient_factor`), the viscosity is formed
of min(v_ij·x_ij, 0), and the artificial stress's 1/W(Δp_ij, h_ij) of a pair whose Δp or h differ from
particle i's is selected too.  The pairs' geometry and kernels are then copies of the same straight-line code,
which LLVM's SLP vectoriser packs into AVX2 operations on 4 doubles (square roots and divisions included), and
the long chains (gathered loads → r → 1/h_ij → kernel → ∇W) overlap; the terms are still added pair by pair in
list order.  The 3D solid loop (tensorial correction) runs ~1.9× faster than with one entry and a branch per
pair, the 2D rings' (artificial stress, XSPH) ~1.4× (``benchmarks/pair_ab.py``; in 3D 2, 4 or 6 entries per
iteration gave less, 12 or 16 far less; in 2D 4 entries beat 6 and 8).  The vectorisation is the compiler's
choice and is easily lost: per-lane partial sums, or m/ρ read as a packed column instead of divided per pair,
made the 3D loop ~2× slower again (scalar code).  The viscosity takes one division, 1/((r² + 0.01h²) ρ̄), for
μ_ij and 1/ρ̄.  σ/ρ² and R are symmetric, so the packed row holds their upper triangles (6 numbers each in 3D
instead of 9: fewer loads per pair; the 3D solid loop ~8 % faster), and so is the correction matrix
L_i = Σ_j V_j (x_j − x_i) ⊗ ∇_i W_ij, whose 6 upper sums are formed (~4 %).
"""

import taichi as ti

from taisph.sph.kernels import kernel_w, kernel_w_gradient_factor
from taisph.sph.linalg import positive_part
from taisph.sph.matparams import HAS_STRENGTH
from taisph.sph.pairs import matrix_at, store_matrix, store_vector
from taisph.sph.porosity import porous_pressure_soundspeed

# list entries per iteration of the neighbour loop (:func:`_pair_sums`), by dimension
UNROLL = {1: 4, 2: 4, 3: 8}

# Per-particle data read in the neighbour loops is packed into one row per particle ("array of
# structures"), so that a neighbour costs one or two cache lines instead of one per quantity.
# Row layout for dimension d: x (d) | v (d) | m | ρ | h | c | Δp | σ/ρ² (d(d+1)/2) | R (d(d+1)/2) |
# 1/W(Δp, h) (0 where W(Δp, h) = 0).  σ/ρ² and R are symmetric: their upper triangles, row by row
# (:func:`_sym_column`), so that the first column of σ/ρ² is its xx component.
def _n_sym(dim: int) -> int:
    return dim * (dim + 1) // 2


def _sym_column(a: int, b: int, dim: int) -> int:
    """Column of component (a, b) = (b, a) of a symmetric d×d tensor in its packed upper triangle."""
    lo, hi = min(a, b), max(a, b)
    return lo * dim - lo * (lo - 1) // 2 + (hi - lo)


def pack_width(dim: int) -> int:
    return 2 * dim + 6 + 2 * _n_sym(dim)


def _off(dim: int) -> dict[str, int]:
    ns = _n_sym(dim)
    return {"x": 0, "v": dim, "m": 2 * dim, "rho": 2 * dim + 1, "h": 2 * dim + 2, "cs": 2 * dim + 3,
            "dx0": 2 * dim + 4, "sig": 2 * dim + 5, "art": 2 * dim + 5 + ns, "iwdp": 2 * dim + 5 + 2 * ns}


def _o(name: str, dim: int) -> int:
    """Column of ``name`` in a packed row (a compile-time constant in the kernels)."""
    return _off(dim)[name]


@ti.func
def _pvec(pk: ti.template(), j, off: ti.template(), dim: ti.template()):
    return ti.Vector([pk[j, off + k] for k in ti.static(range(dim))])


@ti.func
def _psym(pk: ti.template(), j, off: ti.template(), dim: ti.template()):
    """The symmetric d×d tensor whose upper triangle starts at column ``off`` of row j."""
    return ti.Matrix([[pk[j, off + ti.static(_sym_column(r, c, dim))] for c in ti.static(range(dim))]
                      for r in ti.static(range(dim))])


@ti.func
def _pair(pk: ti.template(), xi, hi, j, valid, kind: ti.template(), dim: ti.template()):
    """x_ij, r_ij, h_ij = (h_i + h_j)/2, W_ij, ∇_i W_ij and whether j is inside the support 2 h_ij of i.

    Without branches: W_ij and ∇_i W_ij are 0 outside the support and where ``valid`` is False (a slot
    past the end of the list, see :func:`_pair_sums`), and every other value is finite there.
    """
    xij = xi - _pvec(pk, j, ti.static(_o("x", dim)), dim)
    r = xij.norm()
    hij = 0.5 * (hi + pk[j, ti.static(_o("h", dim))])
    inside = valid and r < 2.0 * hij
    # W and (1/r) ∂W/∂r from 1/h_ij: one division on the pair's dependency chain instead of four
    w0, f = kernel_w_gradient_factor(r, 1.0 / hij, kind, dim)
    w = ti.select(inside, w0, 0.0)
    gw = ti.select(inside, f, 0.0) * xij   # F is finite at r = 0, where x_ij = 0
    return xij, r, hij, w, gw, inside


@ti.func
def _inverse_or_zero(w):
    """1/w for w > 0, else 0; with selects (no branch), so that the neighbour loop may use it."""
    return ti.select(w > 0.0, 1.0 / ti.select(w > 0.0, w, 1.0), 0.0)


@ti.kernel
def pack_kinematics(x: ti.types.ndarray(), v: ti.types.ndarray(), m: ti.types.ndarray(),
                    rho: ti.types.ndarray(), sml: ti.types.ndarray(), n: ti.i32, pk: ti.types.ndarray(),
                    dim: ti.template()):
    """Copy x, v, m, ρ, h into the packed rows (before pass A)."""
    for i in range(n):
        _pack_kinematics_row(pk, i, x, v, m, sml, dim)
        pk[i, ti.static(_o("rho", dim))] = rho[i]


@ti.func
def _pack_kinematics_row(pk: ti.template(), i, x: ti.template(), v: ti.template(), m: ti.template(),
                         sml: ti.template(), dim: ti.template()):
    """x, v, m and h of particle i into its packed row."""
    for k in ti.static(range(dim)):
        pk[i, ti.static(_o("x", dim)) + k] = x[i, k]
        pk[i, ti.static(_o("v", dim)) + k] = v[i, k]
    pk[i, ti.static(_o("m", dim))] = m[i]
    pk[i, ti.static(_o("h", dim))] = sml[i]


@ti.func
def _pack_stress_row(pk: ti.template(), i, r, c, dxi, hi, sig, ra, kind: ti.template(), dim: ti.template()):
    """ρ, c, Δp, σ/ρ², R and 1/W(Δp_i, h_i) of particle i into its packed row."""
    pk[i, ti.static(_o("rho", dim))] = r
    pk[i, ti.static(_o("cs", dim))] = c
    pk[i, ti.static(_o("dx0", dim))] = dxi
    pk[i, ti.static(_o("iwdp", dim))] = _inverse_or_zero(kernel_w(dxi, hi, kind, dim))
    inv = 1.0 / (r * r)
    for a in ti.static(range(dim)):
        for b in ti.static(range(a, dim)):   # the symmetric parts (σ and R are symmetric)
            pk[i, ti.static(_o("sig", dim) + _sym_column(a, b, dim))] = 0.5 * (sig[a, b] + sig[b, a]) * inv
            pk[i, ti.static(_o("art", dim) + _sym_column(a, b, dim))] = 0.5 * (ra[a, b] + ra[b, a])


@ti.kernel
def pack_stress(rho: ti.types.ndarray(), cs: ti.types.ndarray(), dx0: ti.types.ndarray(),
                sigma: ti.types.ndarray(), art: ti.types.ndarray(), n: ti.i32, pk: ti.types.ndarray(),
                kind: ti.template(), dim: ti.template()):
    """Copy ρ (summation density may have changed it), c, Δp, σ/ρ², R and 1/W(Δp_i, h_i) into the packed rows
    (before pass B)."""
    for i in range(n):
        _pack_stress_row(pk, i, rho[i], cs[i], dx0[i], pk[i, ti.static(_o("h", dim))], matrix_at(sigma, i, dim),
                         matrix_at(art, i, dim), kind, dim)


@ti.kernel
def density_gradients(pk: ti.types.ndarray(), nbr: ti.types.ndarray(), nnb: ti.types.ndarray(), n: ti.i32,
                      correction: ti.template(), xsph: float,
                      rho_sum: ti.types.ndarray(), drho: ti.types.ndarray(), eps_dot: ti.types.ndarray(),
                      rot: ti.types.ndarray(), divv: ti.types.ndarray(), dxdt: ti.types.ndarray(),
                      kind: ti.template(), dim: ti.template(), gradient: ti.template(), xsph_on: ti.template()):
    """Pass A: continuity, summation density, (corrected) velocity gradient, XSPH velocity.

    ``gradient = False`` leaves out the velocity-gradient tensor (and its correction): for runs in which
    nothing reads ε̇ and R (no material has strength) and ∇·v is not corrected.  ∇·v is then the same sum
    taken as a scalar, ∇·v_i = Σ_j (m_j/ρ_j)(v_j − v_i)·∇_i W_ij = −(dρ_i/dt)/ρ_i, and ε̇, R are not written.
    """
    for i in range(n):
        _pair_sums(i, pk, nbr, nnb, correction, xsph, rho_sum, drho, eps_dot, rot, divv, dxdt,
                   0.0, 0.0, False, 0.0, dxdt, divv, divv, kind, dim, gradient, True, True, False, xsph_on)


@ti.func
def _stress_of(i, rho: ti.template(), u: ti.template(), mat: ti.template(), S: ti.template(), damage: ti.template(),
               alpha_p: ti.template(), mp: ti.template(), art_eps, dim: ti.template()):
    """p, c, σ and the artificial stress R of particle i (:func:`stress_and_artificial_stress`)."""
    mid = mat[i]
    pc = porous_pressure_soundspeed(rho[i], u[i], alpha_p[i], mid, mp)  # = EOS if not porous
    pi = pc[0]
    d = damage[i]
    sig = ti.Matrix.identity(float, dim) * (-pi)
    if pi < 0.0:
        sig *= 1.0 - d
    if mp[mid, HAS_STRENGTH] > 0.5:
        sig += (1.0 - d) * matrix_at(S, i, dim)
    ra = ti.Matrix.zero(float, dim, dim)
    if art_eps > 0.0:
        ra = (-art_eps / (rho[i] * rho[i])) * positive_part(sig, dim)
    return pi, pc[1], sig, ra


@ti.kernel
def stress_and_artificial_stress(rho: ti.types.ndarray(), u: ti.types.ndarray(), mat: ti.types.ndarray(),
                                 S: ti.types.ndarray(), damage: ti.types.ndarray(),
                                 alpha_p: ti.types.ndarray(), mp: ti.types.ndarray(),
                                 n: ti.i32, art_eps: float,
                                 p: ti.types.ndarray(), cs: ti.types.ndarray(),
                                 sigma: ti.types.ndarray(), art: ti.types.ndarray(), dim: ti.template()):
    r"""EOS, damaged stress tensor and artificial stress, per particle.

    σ = −p I + (1 − D) S for p ≥ 0 and σ = −(1 − D) p I + (1 − D) S for p < 0 (Benz & Asphaug 1994).
    For a porous material (p–α, :mod:`taisph.sph.porosity`) p = P_s(αρ, u)/α and c is interpolated in α.
    Artificial stress (Gray et al. 2001, eq. 16–17): in the principal frame of σ, R^a = −ε σ^a/ρ² for
    σ^a > 0, else 0, i.e. R = −ε σ⁺/ρ² with σ⁺ the positive part of σ (:func:`taisph.sph.linalg.positive_part`,
    closed form in 2D).
    """
    for i in range(n):
        pi, ci, sig, ra = _stress_of(i, rho, u, mat, S, damage, alpha_p, mp, art_eps, dim)
        p[i] = pi
        cs[i] = ci
        store_matrix(sigma, i, sig, dim)
        store_matrix(art, i, ra, dim)


@ti.kernel
def stress_and_pack(rho: ti.types.ndarray(), u: ti.types.ndarray(), mat: ti.types.ndarray(),
                    S: ti.types.ndarray(), damage: ti.types.ndarray(), alpha_p: ti.types.ndarray(),
                    mp: ti.types.ndarray(), n: ti.i32, art_eps: float, dx0: ti.types.ndarray(),
                    sml: ti.types.ndarray(), p: ti.types.ndarray(), cs: ti.types.ndarray(),
                    sigma: ti.types.ndarray(), art: ti.types.ndarray(), pk: ti.types.ndarray(),
                    kind: ti.template(), dim: ti.template(), x: ti.types.ndarray(), v: ti.types.ndarray(),
                    m: ti.types.ndarray(), kinematics: ti.template()):
    """:func:`stress_and_artificial_stress` and :func:`pack_stress` in one pass over the particles: the
    packed rows get ρ, c, Δp, σ/ρ², R and 1/W(Δp_i, h_i) straight from the registers (one launch and one
    read of σ and R fewer per right-hand side; the same values).  With ``kinematics`` (compile time) the
    pass also does :func:`pack_kinematics` (x, v, m, h): the whole row in one launch, for the continuity
    density, where nothing runs between the two."""
    for i in range(n):
        if ti.static(kinematics):
            _pack_kinematics_row(pk, i, x, v, m, sml, dim)
        pi, ci, sig, ra = _stress_of(i, rho, u, mat, S, damage, alpha_p, mp, art_eps, dim)
        p[i] = pi
        cs[i] = ci
        store_matrix(sigma, i, sig, dim)
        store_matrix(art, i, ra, dim)
        _pack_stress_row(pk, i, rho[i], ci, dx0[i], sml[i], sig, ra, kind, dim)


@ti.kernel
def forces(pk: ti.types.ndarray(), nbr: ti.types.ndarray(), nnb: ti.types.ndarray(), n: ti.i32,
           visc_alpha: float, visc_beta: float, art_on: ti.template(), art_n: ti.template(),
           dvdt: ti.types.ndarray(), du: ti.types.ndarray(), max_mu: ti.types.ndarray(),
           kind: ti.template(), dim: ti.template(), isotropic: ti.template()):
    """Pass B: accelerations, specific-energy rates and the largest viscous μ_ij of each particle.

    ``isotropic = True`` is the same pass for a run whose stress is a pressure everywhere (no material has
    strength, no artificial stress): σ_i/ρ_i² = s_i I with s_i = −p_i(1 − D_i [p_i < 0])/ρ_i², so the pair
    terms are (s_i + s_j − Π_ij) ∇_i W_ij and −s_i v_ij·∇_i W_ij.  It reads one number of each neighbour's
    σ/ρ² instead of two d×d matrices; ``art_on`` must then be False.  ``art_on`` (artificial stress with
    ε > 0) and, in the passes that take it, ``correction`` are compile-time switches: a run without them
    carries none of their code in the neighbour loop.
    """
    for i in range(n):
        _pair_sums(i, pk, nbr, nnb, 0, 0.0, du, du, dvdt, dvdt, du, dvdt,
                   visc_alpha, visc_beta, art_on, art_n, dvdt, du, max_mu, kind, dim, False, isotropic,
                   False, True, False)


@ti.kernel
def pair_rates(pk: ti.types.ndarray(), nbr: ti.types.ndarray(), nnb: ti.types.ndarray(), n: ti.i32,
               correction: ti.template(), xsph: float,
               rho_sum: ti.types.ndarray(), drho: ti.types.ndarray(), eps_dot: ti.types.ndarray(),
               rot: ti.types.ndarray(), divv: ti.types.ndarray(), dxdt: ti.types.ndarray(),
               visc_alpha: float, visc_beta: float, art_on: ti.template(), art_n: ti.template(),
               dvdt: ti.types.ndarray(), du: ti.types.ndarray(), max_mu: ti.types.ndarray(),
               kind: ti.template(), dim: ti.template(), gradient: ti.template(), isotropic: ti.template(),
               xsph_on: ti.template()):
    """Passes A and B in one neighbour loop, for runs with the continuity density.

    Pass B reads ρ_j, c_j and σ_j/ρ_j² of the state, which pass A does not change unless the density is a
    summation: then the two passes must run one after the other (:func:`density_gradients`, then the EOS,
    then :func:`forces`).  Otherwise one loop computes each pair's x_ij, r_ij, W_ij and ∇_i W_ij once and
    accumulates every sum of both passes in the same order and with the same expressions as the two
    separate passes, so the results are bit-identical to them.  The packed rows must hold the stress
    columns (:func:`pack_stress`) before the call.
    """
    for i in range(n):
        _pair_sums(i, pk, nbr, nnb, correction, xsph, rho_sum, drho, eps_dot, rot, divv, dxdt,
                   visc_alpha, visc_beta, art_on, art_n, dvdt, du, max_mu, kind, dim, gradient, isotropic,
                   True, True, xsph_on)


@ti.func
def _viscosity(xij, r, hij, vij, ci, rhoi, j, pk: ti.template(), visc_alpha, visc_beta, dim: ti.template()):
    """Monaghan (1992) Π_ij for an approaching pair (0 otherwise) and its −μ_ij (0 otherwise).

    Without a branch: μ_ij is formed of min(v_ij·x_ij, 0), which makes μ_ij and Π_ij exactly 0 for a pair
    that does not approach; one division, 1/((r² + 0.01h²) ρ̄), gives both μ_ij and 1/ρ̄."""
    vr = ti.min(vij.dot(xij), 0.0)
    den = r * r + 0.01 * hij * hij
    cbar = 0.5 * (ci + pk[j, ti.static(_o("cs", dim))])
    rhobar = 0.5 * (rhoi + pk[j, ti.static(_o("rho", dim))])
    inv = 1.0 / (den * rhobar)
    mu = hij * vr * rhobar * inv
    pi_ij = (-visc_alpha * cbar * mu + visc_beta * mu * mu) * (den * inv)
    return pi_ij, -mu


@ti.func
def _pair_add(pk: ti.template(), j, xij, r, hij, w, gw, inside, vi, hi, rhoi, ci, s_i, dxi, inv_wdpi, si, ri,
              visc_alpha, visc_beta, grad: ti.template(), lmat: ti.template(), rs: ti.template(),
              dr: ti.template(), xs: ti.template(), acc: ti.template(), de: ti.template(), mu_max: ti.template(),
              art_on: ti.template(), art_n: ti.template(), kind: ti.template(), dim: ti.template(),
              gradient: ti.template(), correction: ti.template(), isotropic: ti.template(), do_a: ti.template(),
              do_b: ti.template(), xsph_on: ti.template()):
    """Adds the terms of the pair (i, j) to the sums of :func:`_pair_sums` (the ``ti.template()`` arguments,
    changed in place).  Every term carries W_ij or ∇_i W_ij, which are 0 outside the support, so such a pair
    adds zeros; only the largest μ_ij is masked with ``inside``."""
    vj = _pvec(pk, j, ti.static(_o("v", dim)), dim)
    mj = pk[j, ti.static(_o("m", dim))]
    if ti.static(do_a):
        rhoj = pk[j, ti.static(_o("rho", dim))]
        vol = mj / rhoj
        dvji = vj - vi
        if ti.static(gradient):
            grad += vol * dvji.outer_product(gw)
            if ti.static(correction):
                # L_i is symmetric (∇_i W_ij = F x_ij ∥ x_ij): its upper triangle only, mirrored after the loop
                for a in ti.static(range(dim)):
                    for b in ti.static(range(a, dim)):
                        lmat[a, b] -= vol * xij[a] * gw[b]
        dr -= vol * dvji.dot(gw)
        rs += mj * w
        if ti.static(xsph_on):
            xs += (2.0 * mj / (rhoi + rhoj) * w) * dvji
    if ti.static(do_b):
        vij = vi - vj
        pi_ij, neg_mu = _viscosity(xij, r, hij, vij, ci, rhoi, j, pk, visc_alpha, visc_beta, dim)
        mu_max = ti.max(mu_max, ti.select(inside, neg_mu, 0.0))
        if ti.static(isotropic):
            acc += (mj * (s_i + pk[j, ti.static(_o("sig", dim))] - pi_ij)) * gw
            de += mj * (0.5 * pi_ij - s_i) * vij.dot(gw)
        else:
            # σ_i/ρ_i² ∇W once: the momentum and the energy term share it
            sig_gw = si @ gw
            a_gw = sig_gw + _psym(pk, j, ti.static(_o("sig", dim)), dim) @ gw
            if ti.static(art_on):
                dxj = pk[j, ti.static(_o("dx0", dim))]
                # 1/W(Δp, h_ij) of the pair: particle i's own value when h and Δp agree (0 where Δp ≥ 2h_ij,
                # so that such a pair has f = 0 and no artificial stress)
                same = dxj == dxi and pk[j, ti.static(_o("h", dim))] == hi
                wdp, _ = kernel_w_gradient_factor(0.5 * (dxi + dxj), 1.0 / hij, kind, dim)
                inv_wdp = ti.select(same, inv_wdpi, _inverse_or_zero(wdp))
                f = w * inv_wdp
                fn = 0.0
                if ti.static(art_n == 4.0):
                    f2 = f * f
                    fn = f2 * f2
                else:
                    fn = ti.pow(f, art_n)
                q_gw = ((ri + _psym(pk, j, ti.static(_o("art", dim)), dim)) @ gw) * fn
                de -= 0.5 * mj * vij.dot(q_gw)
                a_gw += q_gw
            acc += mj * (a_gw - pi_ij * gw)
            de += mj * (-vij.dot(sig_gw) + 0.5 * pi_ij * vij.dot(gw))


@ti.func
def _pair_sums(i, pk: ti.template(), nbr: ti.template(), nnb: ti.template(), correction: ti.template(), xsph,
               rho_sum: ti.template(), drho: ti.template(), eps_dot: ti.template(), rot: ti.template(),
               divv: ti.template(), dxdt: ti.template(), visc_alpha, visc_beta, art_on: ti.template(),
               art_n: ti.template(), dvdt: ti.template(), du: ti.template(), max_mu: ti.template(), kind: ti.template(),
               dim: ti.template(), gradient: ti.template(), isotropic: ti.template(), do_a: ti.template(),
               do_b: ti.template(), xsph_on: ti.template()):
    """The neighbour sums of particle i: those of pass A if ``do_a``, of pass B if ``do_b`` (compile time).

    Pass B's ``isotropic`` form takes σ/ρ² = s I and no artificial stress (``art_on`` False).  The arrays of
    a pass that is not done are not touched.  Without ``xsph_on`` (ε = 0) the XSPH sum is left out and
    dx/dt = v, the same value as v + 0·Σ.  ``UNROLL[dim]`` list entries per iteration, without a branch
    per entry (module docstring); an entry outside the support adds zeros, so each sum is the one over
    the pairs inside 2 h_ij, in list order.
    """
    xi = _pvec(pk, i, ti.static(_o("x", dim)), dim)
    vi = _pvec(pk, i, ti.static(_o("v", dim)), dim)
    hi = pk[i, ti.static(_o("h", dim))]
    rhoi = pk[i, ti.static(_o("rho", dim))]
    # pass A
    grad = ti.Matrix.zero(float, dim, dim)
    lmat = ti.Matrix.zero(float, dim, dim)
    rs = 0.0
    if ti.static(do_a):
        rs = pk[i, ti.static(_o("m", dim))] * kernel_w(0.0, hi, kind, dim)
    dr = 0.0
    xs = ti.Vector.zero(float, dim)
    # pass B
    ci = 0.0
    s_i = 0.0          # s_i, the isotropic σ_i/ρ_i²
    dxi = 0.0
    inv_wdpi = 0.0
    si = ti.Matrix.zero(float, dim, dim)
    ri = ti.Matrix.zero(float, dim, dim)
    if ti.static(do_b):
        ci = pk[i, ti.static(_o("cs", dim))]
        s_i = pk[i, ti.static(_o("sig", dim))]
        if ti.static(not isotropic):
            dxi = pk[i, ti.static(_o("dx0", dim))]
            inv_wdpi = pk[i, ti.static(_o("iwdp", dim))]
            si = _psym(pk, i, ti.static(_o("sig", dim)), dim)
            ri = _psym(pk, i, ti.static(_o("art", dim)), dim)
    acc = ti.Vector.zero(float, dim)
    de = 0.0
    mu_max = 0.0
    # UNROLL[dim] list entries per iteration: their geometry and kernel (the long chain of loads, square root
    # and divisions) are formed side by side, so that the chains overlap, then they are added in list
    # order, as one entry per iteration would.  The last iteration's slots past the end of the list are
    # not valid (W = ∇W = 0: they add nothing).
    nk = nnb[i]
    nu = ti.static(UNROLL[dim])
    for kb in range((nk + nu - 1) // nu):
        k0 = nu * kb
        js = [nbr[i, ti.min(k0 + u, nk - 1)] for u in ti.static(range(nu))]
        geo = [_pair(pk, xi, hi, js[u], k0 + u < nk, kind, dim) for u in ti.static(range(nu))]
        for u in ti.static(range(nu)):
            xij, r, hij, w, gw, inside = geo[u]
            _pair_add(pk, js[u], xij, r, hij, w, gw, inside, vi, hi, rhoi, ci, s_i, dxi, inv_wdpi, si, ri,
                      visc_alpha, visc_beta, grad, lmat, rs, dr, xs, acc, de, mu_max, art_on, art_n, kind, dim,
                      gradient, correction, isotropic, do_a, do_b, xsph_on)
    if ti.static(do_a):
        if ti.static(gradient):
            if ti.static(correction):
                for a in ti.static(range(dim)):
                    for b in ti.static(range(a)):
                        lmat[a, b] = lmat[b, a]
                det = lmat.determinant()
                if ti.abs(det) > 1e-6 * lmat.norm_sqr() ** (0.5 * dim) and nnb[i] > dim:
                    grad = grad @ lmat.inverse()
            sym = 0.5 * (grad + grad.transpose())
            anti = 0.5 * (grad - grad.transpose())
            store_matrix(eps_dot, i, sym, dim)
            store_matrix(rot, i, anti, dim)
            divv[i] = grad.trace()
        else:
            divv[i] = -dr
        drho[i] = rhoi * dr
        rho_sum[i] = rs
        if ti.static(xsph_on):
            store_vector(dxdt, i, vi + xsph * xs, dim)
        else:
            store_vector(dxdt, i, vi, dim)
    if ti.static(do_b):
        store_vector(dvdt, i, acc, dim)
        du[i] = de
        max_mu[i] = mu_max
