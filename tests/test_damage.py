"""Grady–Kipp / Benz–Asphaug fracture: local strain, flaw activation, damage growth and cap, damaged stress,
and the tensile rod (scenarios/tensile_rod.toml) run through the whole engine."""

import math
from pathlib import Path

import numpy as np
import pytest

from taisph.materials import build_param_table, load_material
from taisph.materials.evaluate import evaluate_eos
from taisph.sph.damage import SUPPORT_FACTOR, damage_limit, damage_rate
from taisph.sph.hydro import stress_and_artificial_stress

BASALT = load_material("basalt")
SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def _rotation(dim: int, rng) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    return q


class _Particle:
    """One particle's arrays for calling the fracture kernels directly."""

    def __init__(self, thresholds, dim=3, h=0.01):
        self.dim = dim
        self.mp = build_param_table([BASALT])
        self.flaws = np.asarray(thresholds, dtype=np.float64)
        self.n_flaws = np.array([len(thresholds)], np.int32)
        self.flaw_offset = np.zeros(1, np.int32)
        self.sml = np.array([h])
        self.mat = np.zeros(1, np.int32)
        self.damage = np.zeros(1)
        self.root = np.zeros(1)
        self.n_active = np.zeros(1, np.int32)
        self.strain = np.zeros(1)
        self.rate = np.zeros(1)

    def rhs(self, sigma):
        damage_rate(np.asarray(sigma, dtype=np.float64).reshape(1, self.dim, self.dim), self.sml, self.damage,
                    self.root, self.mat, self.mp, self.n_flaws, self.flaw_offset, self.flaws, 1, self.n_active,
                    self.strain, self.rate, self.dim)

    def limit(self):
        damage_limit(self.root, self.damage, self.n_active, self.n_flaws, 1, self.dim)


def _crack_speed() -> float:
    """c_g = 0.4 c_l, c_l = sqrt((K + 4 mu/3)/rho0) (Benz & Asphaug 1994)."""
    return 0.4 * math.sqrt((BASALT.K + 4.0 / 3.0 * BASALT.mu) / BASALT.rho0)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_local_strain_is_largest_principal_stress_over_intact_youngs_modulus(dim, rng):
    e_mod = BASALT.youngs_modulus()
    for damage in (0.0, 0.4):
        part = _Particle([1.0], dim=dim)          # one flaw far above any strain here: nothing activates
        part.damage[0] = damage
        lam = np.array([3e6, -2e6, 1e6])[:dim]
        q = _rotation(dim, rng)
        sigma = q @ np.diag(lam) @ q.T
        part.rhs(sigma)
        # eps = sigma_max / ((1 - D) E), E = 9 K mu / (3K + mu); rotation only adds round-off
        assert part.strain[0] == pytest.approx(lam.max() / ((1 - damage) * e_mod), rel=1e-10)
        assert part.n_active[0] == 0 and part.rate[0] == 0.0
    part.rhs(-np.eye(dim) * 1e6)                   # pure compression: no tensile strain
    assert part.strain[0] == 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_damage_growth_rate_and_cap_under_constant_tensile_strain(dim):
    """d(D^{1/d})/dt = n_act c_g / R_s at constant local strain, stopping at D_max = n_act/n_tot."""
    h = 0.01
    thresholds = [1e-4, 2e-4, 3e-4, 6e-4, 1e-2]    # sorted ascending, as setup.flaws stores them
    eps0 = 4e-4                                    # activates the first three
    part = _Particle(thresholds, dim=dim, h=h)
    e_mod = BASALT.youngs_modulus()
    rate = 3 * _crack_speed() / (SUPPORT_FACTOR * h)
    cap = (3 / 5) ** (1.0 / dim)
    dt = 0.02 * cap / rate                         # ~50 steps to the cap
    t = 0.0
    for _ in range(80):
        # uniaxial stress scaled by (1 - D): the intact material keeps the strain eps0
        sigma = np.zeros((dim, dim))
        sigma[0, 0] = (1.0 - part.damage[0]) * e_mod * eps0
        part.rhs(sigma)
        assert part.n_active[0] == 3
        assert part.strain[0] == pytest.approx(eps0, rel=1e-12)
        expected_rate = rate if part.root[0] < cap else 0.0
        assert part.rate[0] == pytest.approx(expected_rate, rel=1e-12)
        part.root += dt * part.rate                # constant rate: Euler is exact
        part.limit()
        t += dt
        # analytic: D^{1/d} = min(n c_g t / R_s, D_max^{1/d}); D = (D^{1/d})^d
        assert part.root[0] == pytest.approx(min(rate * t, cap), rel=1e-12)
        assert part.damage[0] == pytest.approx(min(rate * t, cap) ** dim, rel=1e-12)
    assert part.damage[0] == pytest.approx(3 / 5, rel=1e-12)   # stopped at D_max = n_act / n_tot


def test_activation_is_irreversible_and_counts_all_flaws_below_the_strain():
    part = _Particle([1e-4, 2e-4, 5e-4], dim=3)
    e_mod = BASALT.youngs_modulus()
    part.rhs(np.diag([e_mod * 2.5e-4, 0.0, 0.0]))
    assert part.n_active[0] == 2
    part.rhs(np.diag([-1e6, -1e6, -1e6]))          # compression: the count never decreases
    assert part.n_active[0] == 2
    assert part.rate[0] > 0.0                      # activated cracks keep growing (damage module doc)
    part.rhs(np.diag([e_mod * 1e-3, 0.0, 0.0]))
    assert part.n_active[0] == 3
    part.root[0] = 0.7                             # all flaws active: D may reach 1
    part.limit()
    assert part.damage[0] == pytest.approx(0.7**3)
    part.root[0] = 1.3
    part.limit()
    assert part.root[0] == 1.0 and part.damage[0] == 1.0


def test_particle_without_flaws_never_damages():
    part = _Particle([0.5], dim=2)
    part.n_flaws[0] = 0
    part.rhs(np.diag([1e9, 1e9]))
    part.root[0] = 0.5
    part.limit()
    assert part.rate[0] == 0.0 and part.damage[0] == 0.0 and part.n_active[0] == 0


@pytest.mark.parametrize("eta", [0.98, 1.02])   # rho/rho0 < 1: tension (p < 0); > 1: compression
def test_damaged_stress_form_in_tension_and_compression(eta, rng):
    """sigma = -p I + (1 - D) S for p >= 0, sigma = -(1 - D) p I + (1 - D) S for p < 0 (Benz & Asphaug 1994)."""
    dim, n, damage = 3, 4, 0.35
    rho = np.full(n, eta * BASALT.rho0)
    u = np.zeros(n)
    s = rng.normal(size=(n, dim, dim)) * 1e7
    s = 0.5 * (s + s.transpose(0, 2, 1))
    s -= np.eye(dim) * np.trace(s, axis1=1, axis2=2)[:, None, None] / 3.0
    out = {k: np.zeros(n) for k in ("p", "cs")}
    sigma = np.zeros((n, dim, dim))
    art = np.zeros((n, dim, dim))
    stress_and_artificial_stress(rho, u, np.zeros(n, np.int32), s, np.full(n, damage), np.ones(n),
                                 build_param_table([BASALT]), n, 0.0, out["p"], out["cs"], sigma, art, dim)
    p_ref, _ = evaluate_eos(rho, u, BASALT)
    np.testing.assert_allclose(out["p"], p_ref, rtol=1e-13)
    assert (p_ref < 0).all() if eta < 1 else (p_ref > 0).all()
    fp = (1.0 - damage) if eta < 1 else 1.0
    expected = -fp * p_ref[:, None, None] * np.eye(dim) + (1.0 - damage) * s
    np.testing.assert_allclose(sigma, expected, rtol=1e-12, atol=1e-6)


# --------------------------------------------------------------------------------------------------
# the tensile rod through the whole engine

def _run_rod(overrides):
    from taisph.simulation import Simulation

    sim = Simulation.from_file(SCENARIOS / "tensile_rod.toml", overrides=overrides)
    hist = []

    def record(s):
        st = s.state
        order = np.argsort(st.get("pid"))
        hist.append((s.t, st.get("damage_root")[order], st.get("n_active")[order], st.get("n_flaws")[order]))

    sim.advance_to(sim.scenario.simulation.end_time, callback=record)
    return sim, hist


@pytest.fixture(scope="module")
def rod():
    return _run_rod([])   # scenario defaults: 2000 particles, 20 us (the rod is in two pieces by ~18 us)


def test_tensile_rod_breaks_where_strained_and_ends_keep_strength(rod):
    from taisph.analysis.fragments import find_fragments

    sim, _ = rod
    a = sim.arrays()
    x, D = a["x"], a["damage_total"]
    assert "DIM_root_of_damage_tensile" in a and "number_of_activated_flaws" in a and "local_strain" in a
    broken = D >= 1.0
    assert broken.sum() >= 20                             # a crack band exists
    # breaks where strained: the strain peaks in the middle (release waves come from the free ends);
    # every fully damaged particle lies in the middle half of the 10 cm rod
    assert np.abs(x[broken, 0]).max() < 0.025
    # the band cuts the rod: without the fully damaged particles the two ends are separate fragments
    cat = find_fragments(x, a["v"], a["m"], a["sml"], damage=D, exclude_damaged=True)
    left, right = np.argmin(x[:, 0]), np.argmax(x[:, 0])
    assert cat.particle_fragment[left] != cat.particle_fragment[right]
    # undamaged regions keep their strength: the outer 2 cm at each end never activated a flaw, have
    # D = 0 and still carry elastic stress (S_xx of the oscillating rod, ~MPa)
    ends = np.abs(x[:, 0]) > 0.03
    assert (D[ends] == 0.0).all() and (a["number_of_activated_flaws"][ends] == 0).all()
    assert np.abs(a["deviatoric_stress"][ends, 0, 0]).max() > 1e5


def test_tensile_rod_cracks_grow_at_the_crack_speed(rod):
    """In the full run, each particle's crack length a = D^{1/d} R_s grows at da/dt = n_act c_g (one crack
    per activated flaw, c_g = 0.4 c_l) while below its cap: checked on every step where n_act stayed
    constant (then both integrator stages used the same n_act and the Heun update is exact)."""
    sim, hist = rod
    c_g = _crack_speed()
    r_s = SUPPORT_FACTOR * float(sim.state.get("sml")[0])
    dim = sim.dim
    checked = 0
    for (t0, r0, n0, nf), (t1, r1, n1, _) in zip(hist[:-1], hist[1:], strict=True):
        dt = t1 - t0
        cap = np.where(nf > 0, (n1 / np.maximum(nf, 1)) ** (1.0 / dim), 0.0)
        grow = (n0 == n1) & (n0 > 0) & (r0 + dt * n0 * c_g / r_s < cap * (1 - 1e-9))
        if grow.any():
            speed = (r1[grow] - r0[grow]) * r_s / dt / n0[grow]
            np.testing.assert_allclose(speed, c_g, rtol=1e-9)   # round-off only
            checked += int(grow.sum())
    assert checked > 100
    # growth saturates at D_max: no particle exceeds its cap
    _, r_end, n_end, nf = hist[-1]
    has = nf > 0
    assert (r_end[has] <= (n_end[has] / nf[has]) ** (1.0 / dim) + 1e-15).all()


def test_fracture_state_survives_a_restart_bit_exactly():
    """Checkpoint arrays carry D^{1/d}, D, n_act, the flaw CSR and the thresholds: a restored run continues
    to the same state as a run straight through (coarse 2 mm rod, restart after the flaws activated)."""
    from taisph.simulation import Simulation

    ov = ["setup.spacing=2e-3"]
    a = Simulation.from_file(SCENARIOS / "tensile_rod.toml", overrides=ov)
    a.advance_to(1.2e-5)
    data, meta = a.checkpoint_arrays(), a.checkpoint_meta()
    assert (data["n_active"] > 0).any()
    a.advance_to(2e-5)
    c = Simulation.from_file(SCENARIOS / "tensile_rod.toml", overrides=ov)
    c.restore({k: v.copy() for k, v in data.items()}, dict(meta))
    c.advance_to(2e-5)
    ra, rc = a.arrays(), c.arrays()
    assert (ra["damage_total"] > 0).sum() > 10
    for key in ("x", "v", "damage_total", "DIM_root_of_damage_tensile", "number_of_activated_flaws"):
        np.testing.assert_array_equal(ra[key], rc[key])
