r"""Smoothing-length evolution.

* ``sml = "density"``: h_i = η (m_i/ρ_i)^{1/d} at every right-hand side (η = ``sph.sml_factor``), which keeps
  the neighbour number near its initial value (Monaghan 2005, Rep. Prog. Phys. 68, 1703, §3.1).
* ``sml = "evolve"``: dh_i/dt = (h_i/d) ∇·v_i, the time derivative of h ∝ ρ^{-1/d} with the continuity
  equation dρ/dt = −ρ ∇·v (Benz 1990; Schäfer et al. 2016, eq. 38).
Both within [sml_min, sml_max].  :class:`SmoothingLength` is the rate process (:mod:`taisph.sph.process`)
that runs them; with ``sml = "constant"`` there is none and dh/dt stays 0.
"""

import taichi as ti

from taisph.sph.process import RateProcess


@ti.kernel
def sml_from_density(m: ti.types.ndarray(), rho: ti.types.ndarray(), sml: ti.types.ndarray(), n: ti.i32,
                     eta: float, h_min: float, h_max: float, dim: ti.template()):
    for i in range(n):
        h = eta * ti.pow(m[i] / rho[i], 1.0 / dim)
        sml[i] = ti.min(ti.max(h, h_min), h_max)


@ti.kernel
def evolve_sml_rate(sml: ti.types.ndarray(), divv: ti.types.ndarray(), n: ti.i32, dsml: ti.types.ndarray(),
                    dim: ti.template()):
    for i in range(n):
        dsml[i] = sml[i] / dim * divv[i]


class SmoothingLength(RateProcess):
    """h from the density before every right-hand side (``mode = "density"``) or dh/dt = (h/d) ∇·v
    (``mode = "evolve"``).  The clamp to [sml_min, sml_max] after each stage applies to every mode and is
    done by the simulation."""

    name = "smoothing_length"
    dt_criterion = "sml"

    def __init__(self, mode: str, eta: float, h_min: float | None, h_max: float | None) -> None:
        if mode not in ("density", "evolve"):
            raise ValueError(f"smoothing-length mode must be 'density' or 'evolve', not {mode!r}")
        self.mode = mode
        self.evolved = (("sml", "dsml"),) if mode == "evolve" else ()
        self.eta = eta
        self.h_min = h_min or 0.0
        self.h_max = h_max or 1e300

    def prepare(self, sim) -> None:
        if self.mode == "density":
            st = sim.state
            sml_from_density(st.m, st.rho, st.sml, sim.n, self.eta, self.h_min, self.h_max, sim.dim)

    def rate(self, sim) -> None:
        if self.mode == "evolve":
            st = sim.state
            evolve_sml_rate(st.sml, st.divv, sim.n, st.dsml, sim.dim)
