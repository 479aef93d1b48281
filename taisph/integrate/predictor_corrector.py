r"""Midpoint predictor–corrector (second order, fixed step per call):

    y½ = y0 + dt/2 · k(y0),    y1 = y0 + dt · k(y½).

Two right-hand sides per step, no error control: the step is the stable one of the time-step criteria
(:mod:`taisph.integrate.timestep`) at every step.
"""

from __future__ import annotations

from taisph.integrate.base import Integrator


class PredictorCorrector(Integrator):
    name = "predictor_corrector"

    def step(self, sim, dt: float) -> tuple[float, float | None]:
        self.save_start(sim)
        self.euler_stage(sim, 0.5 * dt)
        sim.post_stage(False)
        sim.rhs()
        self.combine(sim, "_0", "rate", "rate", 1.0, dt, 0.0)
        sim.post_stage(True)
        return dt, None
