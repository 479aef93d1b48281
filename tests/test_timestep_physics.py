r"""Every time-step limit of :func:`taisph.integrate.timestep.timestep` against its formula, in numpy.

Random particle data (each factor of each criterion matters), min over particles of
  Courant   C h / (c + 1.2 (α c + β max μ))                    force   f_F sqrt(h / |a|)
  ρ         f ρ / |ρ̇|        u   f (|u| + c̃²) / |u̇|      with c̃² = max(c², K/ρ₀)
  S         f ((1 − D) max|S| + ρ c̃²) / ((1 − D) max|Ṡ|),   1 − D = 1 − (D^{1/d})^d
  h         f h / |ḣ|        damage/porosity  min(f / (dD^{1/d}/dt), f (α − 1 + 0.01) / |α̇|).
Written for the density-limit mutant f ρ/|ρ̇| -> f/(ρ |ρ̇|) that no test saw (benchmarks/mutation/results.md).
"""

import numpy as np
import pytest

from taisph.integrate.timestep import timestep
from taisph.materials import build_param_table, load_material


def test_every_time_step_limit_is_its_formula() -> None:
    rng = np.random.default_rng(3)
    n, dim = 24, 3
    courant, force, frac, alpha, beta = 0.3, 0.25, 0.1, 1.1, 2.2
    basalt = load_material("basalt")
    mp = build_param_table([basalt])
    c02 = basalt.K / basalt.rho0
    sml = rng.uniform(0.5, 2.0, n)
    cs = np.sqrt(c02) * rng.uniform(0.1, 2.0, n)          # some below the bulk sound speed, some above
    max_mu = rng.uniform(0.0, 3e3, n)
    dvdt = rng.normal(size=(n, dim)) * 1e3
    rho = rng.uniform(2000.0, 3000.0, n)
    drho = rng.normal(size=n) * 1e4
    u = rng.normal(size=n) * 1e6
    du = rng.normal(size=n) * 1e7
    S = rng.normal(size=(n, dim, dim)) * 1e8
    dS = rng.normal(size=(n, dim, dim)) * 1e12
    dsml = rng.normal(size=n)
    droot = rng.uniform(0.0, 0.9, n)
    ddroot = rng.uniform(-1.0, 1.0, n) * 1e3
    alpha_p = rng.uniform(1.0, 2.0, n)
    dalpha_p = rng.normal(size=n) * 1e2
    out = np.zeros(7)
    timestep(sml, cs, max_mu, dvdt, rho, drho, u, du, S, dS, dsml, droot, ddroot, alpha_p, dalpha_p,
             np.zeros(n, np.int32), mp, n, courant, force, frac, alpha, beta, out, dim)
    c2 = np.maximum(cs**2, c02)
    intact = 1.0 - droot**dim
    smax, dsmax = np.abs(S).max((1, 2)), np.abs(dS).max((1, 2))
    grow = ddroot > 0.0
    want = [
        np.min(courant * sml / (cs + 1.2 * (alpha * cs + beta * max_mu))),
        np.min(force * np.sqrt(sml / np.linalg.norm(dvdt, axis=1))),
        np.min(frac * rho / np.abs(drho)),
        np.min(frac * (np.abs(u) + c2) / np.abs(du)),
        np.min(frac * (intact * smax + rho * c2) / (intact * dsmax)),
        np.min(frac * sml / np.abs(dsml)),
        min(np.min(frac / ddroot[grow]), np.min(frac * (alpha_p - 1.0 + 0.01) / np.abs(dalpha_p))),
    ]
    np.testing.assert_allclose(out, want, rtol=1e-12, atol=0.0)
    # without damage growth the last limit is the distension one alone
    timestep(sml, cs, max_mu, dvdt, rho, drho, u, du, S, dS, dsml, droot, -np.abs(ddroot), alpha_p, dalpha_p,
             np.zeros(n, np.int32), mp, n, courant, force, frac, alpha, beta, out, dim)
    assert out[6] == pytest.approx(np.min(frac * (alpha_p - 1.0 + 0.01) / np.abs(dalpha_p)), rel=1e-12)
