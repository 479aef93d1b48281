"""Small dense linear algebra inside kernels: eigen-decomposition of symmetric 1×1, 2×2 and 3×3 tensors,
the positive part of a symmetric tensor (the artificial stress) and its largest eigenvalue alone (the largest
principal stress of fracture, :func:`max_eigenvalue`: closed form, no iteration).

Taichi's ``ti.sym_eig`` returns NaN for an exactly diagonal 2×2 matrix (a stress-free or axis-aligned
particle), so taisph uses its own: the closed form in 2D and cyclic Jacobi rotations in 3D (Golub & Van
Loan, Matrix Computations, §8.5), which converge quadratically; at most six sweeps, stopped when the
off-diagonal part is below round-off (typically after three or four).
"""

import math

import taichi as ti


@ti.func
def sym_eig(a, dim: ti.template()):
    """Eigenvalues λ (vector) and orthonormal eigenvectors Q (columns) with a = Q diag(λ) Qᵀ."""
    lam = ti.Vector.zero(float, dim)
    q = ti.Matrix.identity(float, dim)
    if ti.static(dim == 1):
        lam[0] = a[0, 0]
    elif ti.static(dim == 2):
        mean = 0.5 * (a[0, 0] + a[1, 1])
        half = 0.5 * (a[0, 0] - a[1, 1])
        rad = ti.sqrt(half * half + a[0, 1] * a[0, 1])
        theta = 0.5 * ti.atan2(a[0, 1], half)
        c = ti.cos(theta)
        s = ti.sin(theta)
        lam[0] = mean + rad
        lam[1] = mean - rad
        q[0, 0] = c
        q[1, 0] = s
        q[0, 1] = -s
        q[1, 1] = c
    else:
        m = a
        for _sweep in range(6):
            # converged: the off-diagonal part is below round-off of the diagonal (a diagonal matrix, e.g. a
            # stress-free or isotropic one, needs no sweep at all)
            off = m[0, 1] * m[0, 1] + m[0, 2] * m[0, 2] + m[1, 2] * m[1, 2]
            if off <= 1e-34 * (m[0, 0] * m[0, 0] + m[1, 1] * m[1, 1] + m[2, 2] * m[2, 2]):
                break
            for pq in ti.static([(0, 1), (0, 2), (1, 2)]):
                p = pq[0]
                r = pq[1]
                apq = m[p, r]
                if ti.abs(apq) > 1e-300:
                    theta = (m[r, r] - m[p, p]) / (2.0 * apq)
                    sgn = 1.0 if theta >= 0.0 else -1.0
                    t = sgn / (ti.abs(theta) + ti.sqrt(theta * theta + 1.0))
                    c = 1.0 / ti.sqrt(t * t + 1.0)
                    s = t * c
                    rot = ti.Matrix.identity(float, 3)
                    rot[p, p] = c
                    rot[r, r] = c
                    rot[p, r] = s
                    rot[r, p] = -s
                    m = rot.transpose() @ m @ rot
                    q = q @ rot
        for k in ti.static(range(3)):
            lam[k] = m[k, k]
    return lam, q


@ti.func
def _definite(a, sign, dim: ti.template()):
    """True when sign·a is positive definite (Sylvester: every leading principal minor > 0)."""
    b = sign * a
    ok = b[0, 0] > 0.0
    if ti.static(dim >= 2):
        ok = ok and b[0, 0] * b[1, 1] - b[0, 1] * b[1, 0] > 0.0
    if ti.static(dim == 3):
        ok = ok and b.determinant() > 0.0
    return ok


@ti.func
def positive_part(a, dim: ti.template()):
    r"""A⁺ = Q diag(max(λ_k, 0)) Qᵀ of a symmetric tensor A = Q diag(λ) Qᵀ (its tensile part).

    Shortcuts that need no eigenvectors: A⁺ = A when A is positive definite, A⁺ = 0 when it is negative
    definite (both by Sylvester's criterion), A⁺ = max(a, 0) in 1D.  In 2D the mixed case λ₁ > 0 ≥ λ₂ is
    A⁺ = λ₁ P₁ with the spectral projector P₁ = (A − λ₂ I)/(λ₁ − λ₂) (λ₁,₂ = m ± ρ, m = ½ tr A,
    ρ = √(((a₀₀ − a₁₁)/2)² + a₀₁²)): no trigonometric functions; the diagonal of P₁ is formed without
    cancellation (its smaller entry as a₀₁²/(ρ + |a₀₀ − a₁₁|/2)).  In 3D the mixed cases use
    :func:`sym_eig` (Jacobi).
    """
    out = ti.Matrix.zero(float, dim, dim)
    if ti.static(dim == 1):
        out[0, 0] = ti.max(a[0, 0], 0.0)
    elif ti.static(dim == 2):
        mean = 0.5 * (a[0, 0] + a[1, 1])
        half = 0.5 * (a[0, 0] - a[1, 1])
        b = a[0, 1]
        rad = ti.sqrt(half * half + b * b)
        lam1 = mean + rad
        lam2 = mean - rad
        if lam2 > 0.0:
            out = a
        elif lam1 > 0.0:   # here rad > 0
            big = rad + ti.abs(half)
            small = b * b / big
            p00 = big
            p11 = small
            if half < 0.0:
                p00 = small
                p11 = big
            scale = lam1 / (2.0 * rad)
            out[0, 0] = scale * p00
            out[1, 1] = scale * p11
            out[0, 1] = scale * b
            out[1, 0] = scale * b
    else:
        if _definite(a, 1.0, dim):
            out = a
        elif not _definite(a, -1.0, dim):
            lam, vec = sym_eig(a, dim)
            diag = ti.Matrix.zero(float, dim, dim)
            for k in ti.static(range(dim)):
                diag[k, k] = ti.max(lam[k], 0.0)
            out = vec @ diag @ vec.transpose()
    return out


@ti.func
def _plane_max_eigenvalue(a, lam_min):
    """Largest eigenvalue of a symmetric 3×3 A from the plane orthogonal to the eigenvector of its smallest
    eigenvalue λ_min (simple, well below the other two): that eigenvector is the largest cross product of
    two rows of A − λ_min I, and the answer is the larger eigenvalue of A restricted to the plane (2×2,
    closed form without cancellation).  If every cross product vanishes (A − λ_min I of rank ≤ 1, e.g. an
    isotropic A up to round-off), the largest eigenvalue is λ_min + tr(A − λ_min I)."""
    m = a - lam_min * ti.Matrix.identity(float, 3)
    r0 = ti.Vector([m[0, 0], m[0, 1], m[0, 2]])
    r1 = ti.Vector([m[1, 0], m[1, 1], m[1, 2]])
    r2 = ti.Vector([m[2, 0], m[2, 1], m[2, 2]])
    v = r0.cross(r1)
    c02 = r0.cross(r2)
    c12 = r1.cross(r2)
    if c02.norm_sqr() > v.norm_sqr():
        v = c02
    if c12.norm_sqr() > v.norm_sqr():
        v = c12
    top = lam_min + m.trace()   # rank(A − λ_min I) ≤ 1: the other two eigenvalues are λ_min and this
    vn2 = v.norm_sqr()
    if vn2 > 0.0:
        v = v / ti.sqrt(vn2)
        # u ⟂ v from the coordinate axis least aligned with v, then w = v × u: an orthonormal basis of the plane
        e = ti.Vector([1.0, 0.0, 0.0])
        if ti.abs(v[1]) < ti.abs(v[0]) and ti.abs(v[1]) <= ti.abs(v[2]):
            e = ti.Vector([0.0, 1.0, 0.0])
        elif ti.abs(v[2]) < ti.abs(v[0]) and ti.abs(v[2]) < ti.abs(v[1]):
            e = ti.Vector([0.0, 0.0, 1.0])
        u = v.cross(e)
        u = u / u.norm()
        w = v.cross(u)
        au = a @ u
        aw = a @ w
        a_uu = u.dot(au)
        a_ww = w.dot(aw)
        a_uw = u.dot(aw)
        half = 0.5 * (a_uu - a_ww)
        top = 0.5 * (a_uu + a_ww) + ti.sqrt(half * half + a_uw * a_uw)
    return top


@ti.func
def max_eigenvalue(a, dim: ti.template()):
    r"""Largest eigenvalue of a symmetric tensor (the largest principal stress of σ), in closed form.

    2D: m + ρ with m = ½ tr A, ρ = √(((a₀₀ − a₁₁)/2)² + a₀₁²).  3D (Smith 1961, Commun. ACM 4, 168, the
    trigonometric solution of the characteristic cubic): with q = ⅓ tr A, B = A − qI, p = √(tr(B²)/6),
    r = det B/(2p³) ∈ [−1, 1] and φ = ⅓ arccos r the eigenvalues are q + 2p cos(φ + 2πk/3), k = 0, 1, 2;
    A = qI (p = 0) gives q.  For r > −½ the largest, q + 2p cos φ, is taken directly.  Towards r = −1 (the
    two largest eigenvalues nearly equal, e.g. uniaxial compression or a spinning body) its derivative in r
    grows as 1/√(1 + r), and the round-off of r would cost half the digits; there the smallest eigenvalue
    q + 2p cos(φ + 2π/3), which is well conditioned and at least ~2p below the others, gives its
    eigenvector, and the largest eigenvalue comes from the 2×2 problem in the plane orthogonal to it
    (:func:`_plane_max_eigenvalue`).  No iteration; a few ulp of ‖A‖ everywhere (``tests/test_linalg.py``),
    like the Jacobi rotations of :func:`sym_eig`, at a fraction of their cost.
    """
    top = a[0, 0]
    if ti.static(dim == 2):
        half = 0.5 * (a[0, 0] - a[1, 1])
        top = 0.5 * (a[0, 0] + a[1, 1]) + ti.sqrt(half * half + a[0, 1] * a[0, 1])
    elif ti.static(dim == 3):
        q = (a[0, 0] + a[1, 1] + a[2, 2]) / 3.0
        b = a - q * ti.Matrix.identity(float, 3)
        p2 = (b[0, 0] * b[0, 0] + b[1, 1] * b[1, 1] + b[2, 2] * b[2, 2]
              + 2.0 * (a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]))
        top = q
        if p2 > 0.0:
            p = ti.sqrt(p2 / 6.0)
            r = ti.min(ti.max(b.determinant() / (2.0 * p * p * p), -1.0), 1.0)
            phi = ti.acos(r) / 3.0
            if r > -0.5:
                top = q + 2.0 * p * ti.cos(phi)
            else:
                top = _plane_max_eigenvalue(a, q + 2.0 * p * ti.cos(phi + ti.static(2.0 * math.pi / 3.0)))
    return top


@ti.kernel
def _eig_kernel(a: ti.types.ndarray(), lam: ti.types.ndarray(), q: ti.types.ndarray(), dim: ti.template()):
    for i in range(a.shape[0]):
        m = ti.Matrix([[a[i, r, c] for c in ti.static(range(dim))] for r in ti.static(range(dim))])
        ev, vec = sym_eig(m, dim)
        for r in ti.static(range(dim)):
            lam[i, r] = ev[r]
            for c in ti.static(range(dim)):
                q[i, r, c] = vec[r, c]


@ti.kernel
def _positive_part_kernel(a: ti.types.ndarray(), out: ti.types.ndarray(), dim: ti.template()):
    for i in range(a.shape[0]):
        m = ti.Matrix([[a[i, r, c] for c in ti.static(range(dim))] for r in ti.static(range(dim))])
        pp = positive_part(m, dim)
        for r in ti.static(range(dim)):
            for c in ti.static(range(dim)):
                out[i, r, c] = pp[r, c]


def positive_part_numpy(a):
    """:func:`positive_part` of an array of symmetric tensors (n, d, d) with the kernel code (tests)."""
    import numpy as np

    a = np.ascontiguousarray(a, dtype=np.float64)
    out = np.zeros_like(a)
    _positive_part_kernel(a, out, a.shape[1])
    return out


@ti.kernel
def _max_eigenvalue_kernel(a: ti.types.ndarray(), out: ti.types.ndarray(), dim: ti.template()):
    for i in range(a.shape[0]):
        m = ti.Matrix([[a[i, r, c] for c in ti.static(range(dim))] for r in ti.static(range(dim))])
        out[i] = max_eigenvalue(m, dim)


def max_eigenvalue_numpy(a):
    """:func:`max_eigenvalue` of an array of symmetric tensors (n, d, d) with the kernel code (tests)."""
    import numpy as np

    a = np.ascontiguousarray(a, dtype=np.float64)
    out = np.zeros(a.shape[0])
    _max_eigenvalue_kernel(a, out, a.shape[1])
    return out


def eig_numpy(a):
    """Eigen-decomposition of an array of symmetric tensors (n, d, d) with the kernel code (tests)."""
    import numpy as np

    a = np.ascontiguousarray(a, dtype=np.float64)
    n, d, _ = a.shape
    lam = np.zeros((n, d))
    q = np.zeros((n, d, d))
    _eig_kernel(a, lam, q, d)
    return lam, q
