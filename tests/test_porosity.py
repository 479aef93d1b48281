"""p–α porosity (Jutzi, Benz & Michel 2008): crush curve, porous EOS, compaction along the crush curve,
irreversibility, the μ/α shear modulus, and a porous slab compacted by an impact in the full engine."""

import numpy as np
import pytest

from taisph.materials import build_param_table, load_material
from taisph.materials.evaluate import evaluate_crush_curve, evaluate_eos, evaluate_porous_eos
from taisph.sph.porosity import distension_limit, distension_rate

PB = load_material("porous_basalt")
BASALT = load_material("basalt")


def _crush_formula(p, a0, pe, ps):
    """Quadratic crush curve, written out independently of the kernel."""
    p = np.asarray(p, dtype=float)
    mid = 1.0 + (a0 - 1.0) * ((ps - p) / (ps - pe)) ** 2
    return np.where(p <= pe, a0, np.where(p >= ps, 1.0, mid))


def test_crush_curve_values_and_slope():
    pe, ps, a0 = PB.p_elastic, PB.p_solid, PB.alpha0
    p = np.array([-1e8, 0.0, pe, 0.5 * (pe + ps), 0.9 * ps, ps, 2 * ps])
    alpha, dadp = evaluate_crush_curve(p, PB)
    np.testing.assert_allclose(alpha, _crush_formula(p, a0, pe, ps), rtol=1e-14)
    # slope by central differences inside (p_e, p_s); zero outside
    for q in (0.3 * pe + 0.7 * ps, 0.5 * (pe + ps)):
        dq = 1e-4 * (ps - pe)
        num = (_crush_formula(q + dq, a0, pe, ps) - _crush_formula(q - dq, a0, pe, ps)) / (2 * dq)
        assert evaluate_crush_curve(q, PB)[1] == pytest.approx(num, rel=1e-6)
    assert evaluate_crush_curve(0.5 * pe, PB)[1] == 0.0 and evaluate_crush_curve(2 * ps, PB)[1] == 0.0


def test_porous_eos_is_matrix_eos_over_alpha_and_interpolates_sound_speed():
    rho_s = np.array([2650.0, 2700.0, 2800.0, 3000.0])
    u = np.array([0.0, 1e4, 1e5, 1e6])
    for alpha in (1.0, 1.1, PB.alpha0):
        p, c = evaluate_porous_eos(rho_s / alpha, u, alpha, PB)
        p_s, c_s = evaluate_eos(rho_s, u, BASALT)           # same Tillotson matrix, non-porous
        np.testing.assert_allclose(p, p_s / alpha, rtol=1e-13)
        f = (alpha - 1.0) / (PB.alpha0 - 1.0)
        np.testing.assert_allclose(c, c_s + f * (PB.cs_porous - c_s), rtol=1e-13)
    # a non-porous material ignores alpha
    p, c = evaluate_porous_eos(2800.0, 1e5, 1.2, BASALT)
    assert p == pytest.approx(evaluate_eos(2800.0, 1e5, BASALT)[0], rel=1e-14)


class _Sample:
    """One porous particle, compressed uniformly (0-D): dρ/dt given, du/dt = (p/ρ²) dρ/dt (adiabatic,
    no deviatoric work), dα/dt from the model. Integrated with Heun's method and the engine's post-stage
    limit (clamp to [1, α_start], return onto the crush curve) after each stage, as in Simulation.step."""

    def __init__(self, material):
        self.mat = material
        self.mp = build_param_table([material])
        self.rho = material.rho0 / material.alpha0
        self.u = 0.0
        self.alpha = material.alpha0

    def pressure(self, rho, u, alpha):
        return float(evaluate_porous_eos(rho, u, alpha, self.mat)[0])

    def rates(self, rho, u, alpha, drho):
        du = self.pressure(rho, u, alpha) / rho**2 * drho
        args = [np.array([rho]), np.array([u]), np.array([drho]), np.array([du]), np.array([alpha]),
                np.zeros(1, np.int32), self.mp, 1]
        dalpha = np.zeros(1)
        distension_rate(*args, dalpha)
        return drho, du, float(dalpha[0])

    def limit(self, rho, u, alpha, alpha_start):
        a = np.array([alpha])
        distension_limit(a, np.array([alpha_start]), np.array([rho]), np.array([u]), np.zeros(1, np.int32),
                         self.mp, 1)
        return float(a[0])

    def step(self, drho, dt):
        a0 = self.alpha
        k1 = self.rates(self.rho, self.u, a0, drho)
        rho1, u1 = self.rho + dt * k1[0], self.u + dt * k1[1]
        k2 = self.rates(rho1, u1, self.limit(rho1, u1, a0 + dt * k1[2], a0), drho)
        self.rho += 0.5 * dt * (k1[0] + k2[0])
        self.u += 0.5 * dt * (k1[1] + k2[1])
        self.alpha = self.limit(self.rho, self.u, a0 + 0.5 * dt * (k1[2] + k2[2]), a0)


def test_slow_compression_follows_the_crush_curve():
    """Under slowly increasing pressure the state (p, α) stays on α(p); α ≥ 1, never increases, reaches 1."""
    s = _Sample(PB)
    rho_end = 1.10 * PB.rho0                   # beyond full compaction (p_s needs ~7.5 % matrix compression)
    n_steps = 3000
    drho = (rho_end - s.rho) / 1.0             # over 1 s: quasi-static (no dynamics in 0-D anyway)
    dt = 1.0 / n_steps
    history = []
    for _ in range(n_steps):
        a_prev = s.alpha
        s.step(drho, dt)
        p = s.pressure(s.rho, s.u, s.alpha)
        history.append((p, s.alpha, s.alpha - float(_crush_formula(p, PB.alpha0, PB.p_elastic, PB.p_solid))))
        assert 1.0 <= s.alpha <= a_prev
    ps = np.array(history)
    # never above the curve (the post-stage return puts states that overshoot back onto it): round-off
    assert ps[:, 2].max() < 1e-12
    # on the curve once compaction runs (p > 1.01 p_e): the chain-rule rate and the return keep it there
    crushing = ps[:, 0] > 1.01 * PB.p_elastic
    assert np.abs(ps[crushing, 2]).max() < 1e-12
    # at the onset the explicit step may compact one step early (α below the curve, allowed): at most
    # |dα/dp| times one step's pressure rise, 2 (α0 − 1)/(p_s − p_e) × ~2e6 Pa ≈ 6e-4
    assert ps[:, 2].min() > -6e-4
    assert ps[:, 0].max() > PB.p_solid and ps[-1, 1] == 1.0
    assert (ps[ps[:, 0] < PB.p_elastic, 1] == PB.alpha0).all()   # elastic regime: no compaction


def test_unloading_is_elastic_and_reloading_rejoins_the_curve():
    s = _Sample(PB)
    rho_mid = PB.rho0 / 1.12
    for _ in range(1500):
        s.step((rho_mid - PB.rho0 / PB.alpha0), 1.0 / 1500)
    a_mid = s.alpha
    assert 1.0 < a_mid < PB.alpha0
    for _ in range(300):                        # unload: pressure drops, α stays
        s.step(-0.02 * s.rho, 1.0 / 300)
        assert s.alpha == a_mid
    p_unloaded = s.pressure(s.rho, s.u, s.alpha)
    assert p_unloaded < float(np.interp(a_mid, [1.0, PB.alpha0], [PB.p_solid, PB.p_elastic]))
    worst = 0.0
    for _ in range(3000):                       # reload past the previous state
        s.step(0.2 * PB.rho0, 1.0 / 3000)
        p = s.pressure(s.rho, s.u, s.alpha)
        a_curve = float(_crush_formula(p, PB.alpha0, PB.p_elastic, PB.p_solid))
        if a_curve > a_mid + 1e-9:
            assert s.alpha == a_mid             # below the curve: elastic
        else:
            worst = max(worst, abs(s.alpha - a_curve))
    assert s.alpha < a_mid and worst < 1e-8     # on the curve again


def test_porous_shear_modulus_is_matrix_over_alpha():
    """Hooke's law of a porous material uses μ = μ_s/α: dS/dt = 2(μ_s/α) dev(ε̇)."""
    from taisph.sph.strength import stress_rate

    alpha = 1.2
    eps = np.array([[[1.0, 0.3, 0.0], [0.3, -0.5, 0.2], [0.0, 0.2, 0.1]]])
    dev = eps - np.eye(3) * np.trace(eps[0]) / 3.0
    ds = np.zeros((1, 3, 3))
    stress_rate(np.zeros((1, 3, 3)), eps, np.zeros((1, 3, 3)), np.array([alpha]), np.zeros(1, np.int32),
                build_param_table([PB]), 1, ds, 3)
    np.testing.assert_allclose(ds, 2.0 * PB.mu / alpha * dev, rtol=1e-13)


def test_porous_slab_compacted_by_impact():
    """1D: a basalt plate hits a porous-basalt slab at 400 m/s. The shocked porous material compacts
    (α < α0), α stays in [1, α0], the states lie on or below the crush curve, mass is exact, energy kept."""
    from taisph.config.loader import validate_scenario
    from taisph.simulation import Simulation

    data = {
        "simulation": {"dim": 1, "end_time": 2.0e-5, "name": "porous_slab"},
        "sph": {"sml_factor": 1.3, "tensorial_correction": True},
        "setup": {"spacing": 1.0e-3},
        "bodies": [
            {"name": "flyer", "material": "basalt", "shape": {"type": "interval", "length": 0.02}, "flaws": False},
            {"name": "slab", "material": "porous_basalt", "shape": {"type": "interval", "length": 0.08},
             "flaws": False},
        ],
        "impact": {"projectile": "flyer", "target": "slab", "speed": 400.0, "separation": 1.0e-3},
    }
    sim = Simulation(validate_scenario(data))
    st0 = sim.arrays()
    assert np.allclose(st0["alpha_jutzi"][st0["body"] == 1], PB.alpha0)
    np.testing.assert_allclose(st0["rho"][st0["body"] == 1], PB.rho0 / PB.alpha0, rtol=1e-12)
    e0 = sim.conserved()
    sim.advance_to(data["simulation"]["end_time"])
    a = sim.arrays()
    slab = a["body"] == 1
    alpha = a["alpha_jutzi"][slab]
    assert (alpha >= 1.0).all() and (alpha <= PB.alpha0).all()
    assert (alpha < PB.alpha0 - 0.01).sum() >= 10          # a compacted zone behind the compaction wave
    # on or below the crush curve, α ≤ α(p) (the post-stage return; measured max 7e-14: round-off)
    a_curve = _crush_formula(a["p"][slab], PB.alpha0, PB.p_elastic, PB.p_solid)
    assert (alpha - a_curve).max() < 1e-10
    assert (a["alpha_jutzi"][~slab] == 1.0).all()
    e1 = sim.conserved()
    assert e1["mass"] == e0["mass"]
    # compaction work is p dV work in the energy equation: total energy conserved to the integrator's
    # accuracy (measured 8e-6 of the initial kinetic energy); bound 1e-3
    assert abs(e1["e_total"] - e0["e_total"]) < 1e-3 * e0["e_kin"]


def test_porous_material_refuses_summation_density() -> None:
    import pytest

    from taisph.config import validate_scenario
    from taisph.errors import ConfigError
    from taisph.simulation import Simulation

    data = {"simulation": {"dim": 1, "end_time": 1.0}, "sph": {"density": "summation"},
            "bodies": [{"material": "porous_basalt", "shape": {"type": "interval", "length": 1.0},
                        "spacing": 0.05, "flaws": False}]}
    with pytest.raises(ConfigError, match="sph.density"):
        Simulation(validate_scenario(data))
