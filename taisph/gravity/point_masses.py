"""Gravitating point masses (a central star, a planet) coupled to the particles.

Point masses feel and exert Newtonian gravity with a Plummer softening length ε_k of their own:

    g_i  += −G Σ_k M_k (x_i − X_k) / (|x_i − X_k|² + ε_k²)^{3/2}          (on particle i)
    A_k  += −G Σ_i m_i (X_k − x_i) / (|x_i − X_k|² + ε_k²)^{3/2}          (reaction on point mass k)
    A_k  += −G Σ_{l≠k} M_l (X_k − X_l) / (|X_k − X_l|² + ε_k² + ε_l²)^{3/2}

so the forces are equal and opposite and total momentum is conserved.  There are few point masses, so
the particle loop is parallel and the point-mass sums are reductions.  The reactions A_k are summed in a
fixed order: per block of :data:`BLOCK` consecutive particles (one block per parallel iteration), then
over the blocks serially.  An atomic add per particle, as before, made their last bits depend on how the
threads happened to interleave (7 of 8 calls on 2e5 particles gave different bits with two threads), and a
run with a star was then not repeatable bit for bit.
"""

from dataclasses import dataclass, field

import numpy as np
import taichi as ti

from taisph.runtime import numpy_dtype

BLOCK = 256   # particles per partial sum of the point masses' reactions


@ti.kernel
def _couple(x: ti.types.ndarray(), m: ti.types.ndarray(), n: ti.i32, px: ti.types.ndarray(),
            pm: ti.types.ndarray(), peps: ti.types.ndarray(), npm: ti.i32, G: float,
            acc: ti.types.ndarray(), pot: ti.types.ndarray(), pblock: ti.types.ndarray(),
            pacc: ti.types.ndarray()):
    for i in range(n):
        gi = ti.Vector([0.0, 0.0, 0.0])
        phi = 0.0
        for k in range(npm):
            d = ti.Vector([x[i, 0] - px[k, 0], x[i, 1] - px[k, 1], x[i, 2] - px[k, 2]])
            r2 = d.norm_sqr() + peps[k] * peps[k]
            inv = 1.0 / ti.sqrt(r2)
            inv3 = inv * inv * inv
            gi -= G * pm[k] * inv3 * d
            phi -= G * pm[k] * inv
        for a in ti.static(range(3)):
            acc[i, a] += gi[a]
        pot[i] += phi
    # the reactions: A_k = G sum_i m_i (x_i - X_k) / (|x_i - X_k|^2 + eps_k^2)^(3/2), block by block
    for b, k in ti.ndrange(pblock.shape[0], npm):
        s = ti.Vector([0.0, 0.0, 0.0])
        for i in range(b * BLOCK, ti.min((b + 1) * BLOCK, n)):
            d = ti.Vector([x[i, 0] - px[k, 0], x[i, 1] - px[k, 1], x[i, 2] - px[k, 2]])
            inv = 1.0 / ti.sqrt(d.norm_sqr() + peps[k] * peps[k])
            s += m[i] * (inv * inv * inv) * d
        for a in ti.static(range(3)):
            pblock[b, k, a] = s[a]
    for _ in range(1):   # serial: the blocks in order
        for k in range(npm):
            for a in ti.static(range(3)):
                t = 0.0
                for b in range(pblock.shape[0]):
                    t += pblock[b, k, a]
                pacc[k, a] = G * t


@dataclass
class PointMasses:
    """State of the point masses (numpy, float64): positions X, velocities V, masses M, softenings ε."""

    names: list[str]
    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    eps: np.ndarray
    acc: np.ndarray = field(default=None)

    def __post_init__(self) -> None:
        self.acc = np.zeros_like(self.x)
        self.saved: dict[str, np.ndarray] = {}
        self._buf: dict[str, ti.Ndarray] = {}

    @property
    def count(self) -> int:
        return len(self.m)

    def _nd(self, name: str, arr: np.ndarray, real) -> ti.Ndarray:
        buf = self._buf.get(name)
        if buf is None or tuple(buf.shape) != arr.shape:
            buf = self._buf[name] = ti.ndarray(real, shape=arr.shape)
        buf.from_numpy(arr.astype(numpy_dtype(buf)))
        return buf

    def couple(self, x, m, n: int, G: float, acc, pot, real) -> None:
        """Add the point masses' gravity to the particles' acc and pot; compute the point masses' own
        accelerations (from the particles and from each other)."""
        px = self._nd("x", self.x, real)      # positions change every stage; masses and softenings never
        pm = self._buf["m"] if "m" in self._buf else self._nd("m", self.m, real)
        pe = self._buf["eps"] if "eps" in self._buf else self._nd("eps", self.eps, real)
        pacc = self._buf.get("acc")
        if pacc is None:
            pacc = self._buf["acc"] = ti.ndarray(real, shape=self.x.shape)
        nblock = max(1, -(-n // BLOCK))
        pblock = self._buf.get("block")
        if pblock is None or tuple(pblock.shape) != (nblock, self.count, 3):
            pblock = self._buf["block"] = ti.ndarray(real, shape=(nblock, self.count, 3))
        _couple(x, m, n, px, pm, pe, self.count, G, acc, pot, pblock, pacc)
        self.acc = pacc.to_numpy().astype(np.float64)
        for k in range(self.count):
            for j in range(self.count):
                if j != k:
                    d = self.x[k] - self.x[j]
                    r2 = d @ d + self.eps[k] ** 2 + self.eps[j] ** 2
                    self.acc[k] -= G * self.m[j] * d / r2**1.5

    def mutual_potential_energy(self, G: float) -> float:
        e = 0.0
        for k in range(self.count):
            for j in range(k + 1, self.count):
                d = self.x[k] - self.x[j]
                e -= G * self.m[k] * self.m[j] / np.sqrt(d @ d + self.eps[k] ** 2 + self.eps[j] ** 2)
        return e


def particle_point_mass_energy(x: np.ndarray, m: np.ndarray, pm: PointMasses, G: float) -> float:
    """W_pp = −G Σ_i Σ_k m_i M_k / √(|x_i − X_k|² + ε_k²) (numpy; for the energy budget at outputs)."""
    e = 0.0
    for k in range(pm.count):
        d = x - pm.x[k]
        e -= G * pm.m[k] * float((m / np.sqrt((d * d).sum(1) + pm.eps[k] ** 2)).sum())
    return e
