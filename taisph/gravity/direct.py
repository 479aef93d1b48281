"""Direct O(N^2) summation of softened Newtonian gravity: the reference for the tree and for small N.

One kernel launch per call, written for the LLVM loop vectoriser of Taichi's CPU backend: positions, masses
and h copied into a structure-of-arrays scratch, inner pair loops free of branches, j in tiles of ``TILE``
whose bounding boxes let most tiles skip the spline (measured by ``benchmarks/bench_direct.py``).
"""


import numpy as np
import taichi as ti

from taisph import runtime
from taisph.gravity._common import as_output, check_common, prepare_inputs
from taisph.gravity.softening import KERNEL

_X, _Y, _Z, _M, _HS = 0, 1, 2, 3, 4      # rows of the (12, capacity) structure-of-arrays scratch
_BOX = 5                                 # rows 5-11, column t: tile t's box centre, half-size, largest h
TILE = 32                                # j tile: only tiles that may hold a pair inside 2 h_ij take the spline loop


@ti.func
def _spline_inside(q, inv_h, inv_q):
    """(phi'/r, phi) of the cubic-spline softening for 0 <= q < 2 (q = r/h), branch-free.

    The law of :func:`taisph.gravity.softening.cubic_spline_softening` (Hernquist & Katz 1989, eq. A1-A2;
    support 2h): the coefficients of the branch (q < 1 or 1 <= q < 2) are selected, then one polynomial
    is evaluated in Horner form, so that the pair loop has no branch and vectorises::

        phi'/r h^3 = c0 + q (c1 + q (c2 + q c3)) - cm / q^3
        phi h      = d0 + q^2 (d2 + q (d3 + q (d4 + q d5))) + cm / q
    """
    near = q < 1.0
    c0 = ti.select(near, 4.0 / 3.0, 8.0 / 3.0)
    c1 = ti.select(near, 0.0, -3.0)
    c2 = ti.select(near, -1.2, 1.2)
    c3 = ti.select(near, 0.5, -1.0 / 6.0)
    cm = ti.select(near, 0.0, 1.0 / 15.0)
    d0 = ti.select(near, -1.4, -1.6)
    d2 = ti.select(near, 2.0 / 3.0, 4.0 / 3.0)
    d3 = ti.select(near, 0.0, -1.0)
    d4 = ti.select(near, -0.3, 0.3)
    d5 = ti.select(near, 0.1, -1.0 / 30.0)
    inv_q3 = inv_q * inv_q * inv_q
    f = (c0 + q * (c1 + q * (c2 + q * c3)) - cm * inv_q3) * (inv_h * inv_h * inv_h)
    p = (d0 + q * q * (d2 + q * (d3 + q * (d4 + q * d5))) + cm * inv_q) * inv_h
    return f, p


@ti.func
def _spline_or_newton(r2, hsum):
    """(phi'/r, phi) of one pair with kernel softening, h_i + h_j = hsum, branch-free.

    One square root and one division give both 1/r and 1/h_ij: u = 1/(r hsum), 1/r = hsum u,
    1/h_ij = 2 r u, q = r/h_ij, 1/q = h_ij/r (r and hsum replaced by 1 where they are 0, cases whose
    value the selects discard).  Inside r^2 < hsum^2 (r < 2 h_ij) the spline, beyond it 1/r^3 and -1/r;
    a pair at r = 0 outside (hsum = 0) gives (0, 0), as :func:`~taisph.gravity.softening.cubic_spline_softening`.
    """
    r = ti.sqrt(r2)
    rs = ti.select(r2 > 0.0, r, 1.0)
    hs = ti.select(hsum > 0.0, hsum, 1.0)
    u = 1.0 / (rs * hs)
    inv_r = hs * u
    inv_h = 2.0 * rs * u
    fk, pk = _spline_inside(r * inv_h, inv_h, 0.5 * hs * inv_r)
    far = r2 >= hsum * hsum
    newton = far and r2 > 0.0
    f = ti.select(far, ti.select(newton, inv_r * inv_r * inv_r, 0.0), fk)
    p = ti.select(far, ti.select(newton, -inv_r, 0.0), pk)
    return f, p


@ti.kernel
def _direct_kernel(x: ti.types.ndarray(), m: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32,
                   G: float, eps2: float, mode: ti.template(), s: ti.types.ndarray(),
                   acc: ti.types.ndarray(), pot: ti.types.ndarray(), energy: ti.types.ndarray()):
    """g_i = -G sum_{j != i} m_j phi'(r_ij)/r_ij (x_i - x_j),  pot_i = G sum_{j != i} m_j phi(r_ij).

    Four loops in one launch.  (1) x, m and h are copied into contiguous rows of the scratch ``s``
    (structure of arrays).  (2) Kernel softening: the bounding box and the largest h of each tile of
    ``TILE`` consecutive particles.  (3) The pair sum, parallel over i, tile by tile: a tile whose box is
    at least h_i + h_max (times 1 + 1e-12) away from x_i holds only Newtonian pairs and is summed by the
    short Newtonian loop, any other tile by the loop that selects spline or Newton per pair
    (:func:`_spline_or_newton`); both inner loops are free of branches (the self term and the law's
    cases are selects) so that LLVM vectorises them, and both give a pair the same value up to round-off.
    (4) W = 1/2 sum_i m_i pot_i in a serial loop.  Each i is summed by one thread in a fixed order:
    the same bits for any thread count.
    """
    for j in range(n):
        s[_X, j] = x[j, 0]
        s[_Y, j] = x[j, 1]
        s[_Z, j] = x[j, 2]
        s[_M, j] = m[j]
        if ti.static(mode == KERNEL):
            s[_HS, j] = h[j]
    ntile = (n + TILE - 1) // TILE
    if ti.static(mode == KERNEL):
        for t in range(ntile):
            lo = ti.Vector([s[_X, t * TILE], s[_Y, t * TILE], s[_Z, t * TILE]])
            hi = lo
            hmax = 0.0
            for j in range(t * TILE, ti.min(t * TILE + TILE, n)):
                xj = ti.Vector([s[_X, j], s[_Y, j], s[_Z, j]])
                lo = ti.min(lo, xj)
                hi = ti.max(hi, xj)
                hmax = ti.max(hmax, s[_HS, j])
            for d in ti.static(range(3)):
                s[_BOX + d, t] = 0.5 * (lo[d] + hi[d])
                s[_BOX + 3 + d, t] = 0.5 * (hi[d] - lo[d])
            s[_BOX + 6, t] = hmax
    for i in range(n):
        xi = s[_X, i]
        yi = s[_Y, i]
        zi = s[_Z, i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        phi = 0.0
        if ti.static(mode == KERNEL):
            hi = s[_HS, i]
            for t in range(ntile):
                j0 = t * TILE
                j1 = ti.min(j0 + TILE, n)
                bx = ti.max(ti.abs(xi - s[_BOX, t]) - s[_BOX + 3, t], 0.0)
                by = ti.max(ti.abs(yi - s[_BOX + 1, t]) - s[_BOX + 4, t], 0.0)
                bz = ti.max(ti.abs(zi - s[_BOX + 2, t]) - s[_BOX + 5, t], 0.0)
                reach = hi + s[_BOX + 6, t]
                if bx * bx + by * by + bz * bz >= reach * reach * (1.0 + 1e-12):
                    for j in range(j0, j1):        # all pairs beyond 2 h_ij: Newton
                        dx = xi - s[_X, j]
                        dy = yi - s[_Y, j]
                        dz = zi - s[_Z, j]
                        r2 = dx * dx + dy * dy + dz * dz
                        use = r2 > 0.0
                        inv_r = 1.0 / ti.sqrt(ti.select(use, r2, 1.0))
                        w = ti.select(use, s[_M, j], 0.0)
                        wf = w * inv_r * inv_r * inv_r
                        ax -= wf * dx
                        ay -= wf * dy
                        az -= wf * dz
                        phi -= w * inv_r
                else:
                    for j in range(j0, j1):        # spline or Newton per pair
                        dx = xi - s[_X, j]
                        dy = yi - s[_Y, j]
                        dz = zi - s[_Z, j]
                        f, p = _spline_or_newton(dx * dx + dy * dy + dz * dz, hi + s[_HS, j])
                        w = ti.select(j != i, s[_M, j], 0.0)
                        wf = w * f
                        ax -= wf * dx
                        ay -= wf * dy
                        az -= wf * dz
                        phi += w * p
        else:
            for j in range(n):
                dx = xi - s[_X, j]
                dy = yi - s[_Y, j]
                dz = zi - s[_Z, j]
                s2 = dx * dx + dy * dy + dz * dz + eps2
                use = s2 > 0.0 and j != i
                inv_s = 1.0 / ti.sqrt(ti.select(use, s2, 1.0))
                w = ti.select(use, s[_M, j], 0.0)
                wf = w * inv_s * inv_s * inv_s
                ax -= wf * dx
                ay -= wf * dy
                az -= wf * dz
                phi -= w * inv_s
        acc[i, 0] = G * ax
        acc[i, 1] = G * ay
        acc[i, 2] = G * az
        pot[i] = G * phi
    ti.loop_config(serialize=True)
    for i in range(n):
        energy[0] += 0.5 * s[_M, i] * pot[i]


class DirectGravity:
    """Softened self-gravity by direct summation over all pairs (3-D), O(N^2), one kernel launch.

    ``softening="kernel"``: cubic-spline softening inside r < 2 h_ij, h_ij = (h_i + h_j)/2, Newtonian
    beyond; ``softening="plummer"``: Plummer length ``eps`` (``h`` is then ignored and may be None).
    The self term j = i is left out of force and potential.  Results are bit-identical for any thread
    count (each i is summed by one thread in j order; the energy by a serial loop).
    """

    def __init__(self, capacity: int, G: float = 6.674e-11, softening: str = "kernel",
                 eps: float = 0.0) -> None:
        self.mode = check_common(capacity, G, softening, eps)
        self.capacity = int(capacity)
        self.G = float(G)
        self.softening = softening
        self.eps = float(eps)
        real = runtime.current().real
        self._energy = ti.ndarray(real, shape=(1,))
        self._soa = ti.ndarray(real, shape=(12, self.capacity))
        self._last_energy = 0.0
        self._pot_scratch = None

    def compute(self, x, m, h, acc, pot=None, n: int | None = None) -> None:
        """Overwrite acc[:n] (N,3) and pot[:n] (N,) with the gravitational acceleration and potential.

        ``pot=None``: the potential goes to a scratch array (the direct sum computes it with the force at
        little extra cost; TreeGravity leaves it out), and :meth:`potential_energy` still holds."""
        n, x, m, h = prepare_inputs(self.capacity, self.mode, x, m, h, n)
        acc = as_output(acc, "acc", n, 3)
        if pot is None:
            if self._pot_scratch is None:
                self._pot_scratch = ti.ndarray(runtime.current().real, shape=(self.capacity,))
            pot = self._pot_scratch
        pot = as_output(pot, "pot", n)
        self._energy.fill(0.0)
        if n > 0:
            _direct_kernel(x, m, h, n, self.G, self.eps ** 2, self.mode, self._soa, acc, pot, self._energy)
        self._last_energy = None

    def potential_energy(self) -> float:
        """W = 1/2 sum_i m_i pot_i of the last compute."""
        if self._last_energy is None:
            self._last_energy = float(np.asarray(self._energy.to_numpy())[0])
        return self._last_energy
