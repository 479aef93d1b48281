r"""Adaptive second-order Runge–Kutta (Heun) with the embedded Euler step as error estimate (default).

    y_E = y0 + dt k1,   k2 = k(y_E),   y1 = y0 + dt/2 (k1 + k2),

error err = max over quantities of |y1 − y_E| = dt/2 |k2 − k1| in units of each quantity's natural scale
(:func:`taisph.integrate.ops.error_norm`), divided by ``integrator.rtol``.  A step with err > 1 is
rejected and retried with dt · max(0.2, 0.9/√err) (down to ``dt_min``); the next step is proposed as
dt · min(2, max(0.2, 0.9/√err)) (2 for err < 1e-10).  Second order: err ∝ dt², hence the square root.
"""

from __future__ import annotations

import math

import taichi as ti

from taisph.integrate import ops
from taisph.integrate.base import Integrator

N_ERROR_TERMS = 5   # x, v, ρ, u, S


class RK2Adaptive(Integrator):
    name = "rk2_adaptive"

    def __init__(self) -> None:
        self._err_buf: ti.Ndarray | None = None

    def error(self, sim, dt: float) -> float:
        """The embedded error of the last stage, before dividing by rtol (one call of the fused kernel)."""
        if self._err_buf is None:
            self._err_buf = ti.ndarray(sim.runtime.real, shape=(N_ERROR_TERMS,))
        st = sim.state
        ops.error_norm(st.dxdt, st.dxdt_1, st.dvdt, st.dvdt_1, st.drho, st.drho_1, st.du, st.du_1,
                       st.dS, st.dS_1, st.v_0, st.rho_0, st.u_0, st.S_0, st.sml_0, st.cs,
                       st.damage_root_0, st.mat, sim.mp, sim.n, dt, self._err_buf, sim.dim)
        return float(self._err_buf.to_numpy().max())

    def step(self, sim, dt: float) -> tuple[float, float | None]:
        ic = sim.scenario.integrator
        self.save_start(sim)
        while True:
            self.euler_stage(sim, dt)          # Euler predictor (first order)
            sim.post_stage(False)
            sim.rhs()
            err = self.error(sim, dt) / ic.rtol
            if err <= 1.0 or dt <= ic.dt_min:
                break
            sim.rejected += 1
            dt = max(dt * max(0.2, 0.9 / math.sqrt(err)), ic.dt_min)
            for process in sim.processes:
                process.reject_step(sim)
        self.combine(sim, "_0", "rate_1", "rate", 1.0, 0.5 * dt, 0.5 * dt)   # Heun corrector (2nd order)
        sim.post_stage(True)
        grow = 2.0 if err < 1e-10 else min(2.0, max(0.2, 0.9 / math.sqrt(err)))
        return dt, dt * grow
