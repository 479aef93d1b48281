"""taisph evolve: the Leinhardt & Stewart (2012) scaling law at chosen points (independent arithmetic),
conservation of mass, momentum, water and core when a pair is replaced by its remnants, the collision
measured from a hand-made N-body state (head-on and grazing) against the two-body invariants, and bad input.
"""

import math

import numpy as np
import pytest
import rebound

from taisph.cli import main
from taisph.errors import ConfigError
from taisph.evolve.collision import add_particle, colliding_pair, measure, replace_pair
from taisph.evolve.outcomes import merge_outcome, scaling_masses, scaling_outcome
from taisph.evolve.system import load_evolve_system
from taisph.nbody.units import AU, G_SI, M_SUN, V_UNIT

G = 6.67430e-11
M_EARTH = 5.9722e24


def _body(name, mass, radius, wf, cf, x=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0)):
    return {"name": name, "mass": mass, "radius": radius, "water_fraction": wf, "core_fraction": cf,
            "water_mass": wf * mass, "core_mass": cf * mass, "x": list(x), "v": list(v)}


def _collision(m_t, m_p, r_t, r_p, v_over_vesc, angle_deg, wf=(0.0, 0.2), cf=(0.3, 0.2)):
    v_esc = math.sqrt(2 * G * (m_t + m_p) / (r_t + r_p))
    v = v_over_vesc * v_esc
    th = math.radians(angle_deg)
    r = r_t + r_p
    e_r = np.array([math.cos(th), math.sin(th), 0.0])  # line of centres; relative velocity along -x
    dv = np.array([-v, 0.0, 0.0])
    m = m_t + m_p
    xt, xp = -(m_p / m) * r * e_r, (m_t / m) * r * e_r
    vt, vp = -(m_p / m) * dv, (m_t / m) * dv
    return {"id": "t", "time_yr": 0.0, "target": _body("T", m_t, r_t, wf[0], cf[0], xt, vt),
            "projectile": _body("P", m_p, r_p, wf[1], cf[1], xp, vp), "v_imp": v, "angle_deg": angle_deg,
            "v_esc": v_esc}


def _radius(m, rho=3000.0):
    return (3 * m / (4 * math.pi * rho)) ** (1 / 3)


# ---------------------------------------------------------------------------------------------------
# LS12 written out (c* = 1.9, mu_bar = 0.36, rho_1 = 1 g/cm^3)

def _ls12(m_t, m_p, r_t, r_p, v, b):
    M = m_t + m_p
    rc1 = (M / (4.0 / 3.0 * math.pi * 1000.0)) ** (1 / 3)
    q0 = 1.9 * 4.0 / 5.0 * math.pi * 1000.0 * G * rc1 * rc1
    gam = m_p / m_t
    qrd = q0 * (0.25 * (1 + gam) ** 2 / gam) ** (2 / (3 * 0.36) - 1)
    ell = (r_t + r_p) * (1 - b)
    alpha = 1.0 if ell >= 2 * r_p else (3 * r_p * ell**2 - ell**3) / (4 * r_p**3)
    mu = m_t * m_p / M
    mu_a = alpha * m_p * m_t / (alpha * m_p + m_t)
    qrd_p = qrd * (mu / mu_a) ** (2 - 1.5 * 0.36)
    q_r = mu * v * v / (2 * M)
    return q_r, qrd_p


@pytest.mark.parametrize("v_over_vesc, angle", [(2.0, 0.0), (4.0, 30.0), (9.0, 0.0), (40.0, 20.0)])
def test_scaling_law_matches_ls12(v_over_vesc, angle):
    m_t, m_p = 0.1 * M_EARTH, 0.05 * M_EARTH
    r_t, r_p = _radius(m_t), _radius(m_p)
    c = _collision(m_t, m_p, r_t, r_p, v_over_vesc, angle)
    s = scaling_masses(c)
    q_r, qrd_p = _ls12(m_t, m_p, r_t, r_p, c["v_imp"], math.sin(math.radians(angle)))
    assert s["Q_R"] == pytest.approx(q_r, rel=1e-12)
    assert s["Q_RD_prime"] == pytest.approx(qrd_p, rel=1e-12)
    ratio = q_r / qrd_p
    M = m_t + m_p
    expected = M * (1 - ratio / 2) if ratio < 1.8 else M * 0.1 * (ratio / 1.8) ** -1.5
    assert s["m_lr"] == pytest.approx(expected, rel=1e-12)
    assert s["m_slr"] == pytest.approx(min((3 - 2.85) / 2.85 * (M - expected), expected), rel=1e-12)
    q_eros = 2 * qrd_p * (1 - m_t / M)
    want = "partial accretion" if q_r < q_eros else ("partial erosion" if ratio < 1.8 else "super-catastrophic")
    assert s["regime"] == want


def test_scaling_regimes_cover_the_ls12_map():
    m_t, m_p = 0.1 * M_EARTH, 0.05 * M_EARTH
    r_t, r_p = _radius(m_t), _radius(m_p)
    regimes = {scaling_masses(_collision(m_t, m_p, r_t, r_p, v, a))["regime"]
               for v, a in [(0.9, 0), (1.5, 0), (3.0, 0), (5.0, 0), (1.03, 70), (2.5, 70)]}
    assert regimes == {"merging", "partial accretion", "partial erosion", "super-catastrophic",
                       "graze-and-merge", "hit-and-run"}
    assert scaling_masses(_collision(m_t, m_p, r_t, r_p, 0.9, 0))["regime"] == "merging"
    # Kokubo & Genda (2010) eq. 3 at 70 deg: V_cr / V_esc
    gam, th = (m_t - m_p) / (m_t + m_p), (1 - math.sin(math.radians(70))) ** 2.5
    vcr = 2.43 * gam**2 * th - 0.0408 * gam + 1.86 * th + 1.08
    assert scaling_masses(_collision(m_t, m_p, r_t, r_p, 0.99 * vcr, 70))["regime"] == "graze-and-merge"
    hr = scaling_masses(_collision(m_t, m_p, r_t, r_p, 1.01 * vcr, 70))
    assert hr["regime"] == "hit-and-run" and hr["m_lr"] == m_t


def _check_conservation(c, o):
    m = c["target"]["mass"] + c["projectile"]["mass"]
    w = c["target"]["water_mass"] + c["projectile"]["water_mass"]
    core = c["target"]["core_mass"] + c["projectile"]["core_mass"]
    rem = o["remnants"]
    assert sum(r["mass"] for r in rem) + o["debris_mass"] == pytest.approx(m, rel=1e-14)
    assert sum(r["water_mass"] for r in rem) + o["debris_water"] == pytest.approx(w, rel=1e-14, abs=1e-14 * m)
    assert sum(r["core_mass"] for r in rem) + o["debris_core"] == pytest.approx(core, rel=1e-14)
    for r in rem:
        assert 0 <= r["water_mass"] <= r["mass"] and 0 <= r["core_mass"] <= r["mass"]
    px = sum(r["mass"] * np.asarray(r["x"]) for r in rem)
    pv = sum(r["mass"] * np.asarray(r["v"]) for r in rem)
    assert np.abs(px).max() <= 1e-12 * m * c["target"]["radius"]
    assert np.abs(pv).max() <= 1e-12 * m * c["v_imp"]
    if len(rem) == 2:  # placed apart and receding, mutually unbound
        dx, dv = np.subtract(rem[1]["x"], rem[0]["x"]), np.subtract(rem[1]["v"], rem[0]["v"])
        assert np.linalg.norm(dx) > rem[0]["radius"] + rem[1]["radius"]
        assert dx @ dv > 0
        assert dv @ dv > 2 * G_SI * (rem[0]["mass"] + rem[1]["mass"]) / np.linalg.norm(dx)


@pytest.mark.parametrize("v, a", [(0.9, 0), (2.0, 0), (5.0, 10), (40.0, 0), (2.5, 70), (8.0, 75)])
def test_outcomes_conserve_mass_water_core_momentum(v, a):
    m_t, m_p = 0.1 * M_EARTH, 0.03 * M_EARTH
    c = _collision(m_t, m_p, _radius(m_t), _radius(m_p), v, a)
    _check_conservation(c, scaling_outcome(c))
    _check_conservation(c, merge_outcome(c))


def test_water_partition_peels_the_water_first():
    m_t, m_p = 0.1 * M_EARTH, 0.05 * M_EARTH
    c = _collision(m_t, m_p, _radius(m_t), _radius(m_p), 5.0, 0, wf=(0.05, 0.2))
    o = scaling_outcome(c)
    w = 0.05 * m_t + 0.2 * m_p
    assert o["debris_water"] == pytest.approx(min(w, o["debris_mass"]), rel=1e-12)


def _sim_pair(m1, m2, r1, r2, dx, dv, water=(1e20, 2e20)):
    """A REBOUND simulation (G = 1): a massless "star" 1 au away, then two bodies (code units)."""
    sim = rebound.Simulation()
    sim.G = 1.0
    add_particle(sim, "star", m=1e-30, r=1e-10, x=1.0)
    add_particle(sim, "A", m=m1, r=r1)
    add_particle(sim, "B", m=m2, r=r2, x=dx[0], y=dx[1], z=dx[2], vx=dv[0], vy=dv[1], vz=dv[2])
    sim.move_to_com()
    sim.collision = "direct"
    sim.collision_resolve = "halt"
    bodies = {"A": {"water": water[0], "core": 0.3 * m1 * M_SUN, "kind": "embryo"},
              "B": {"water": water[1], "core": 0.2 * m2 * M_SUN, "kind": "embryo"},
              "star": {"water": 0.0, "core": 0.0, "kind": "star"}}
    return sim, bodies


@pytest.mark.parametrize("b_over_r, factor", [(0.0, 1.0), (0.8, 1.0), (0.6, 3.0)])
def test_collision_measured_from_the_nbody_state(b_over_r, factor):
    """Head-on and grazing: v_imp from the energy, angle from the angular momentum (two-body exact); with
    collision spheres inflated by ``factor`` the speed is the physical contact's and the angle the
    fraction of the inflated cross-section."""
    m1, m2 = 3e-7, 1e-7  # M_sun
    r1, r2 = 2e-5, 1.5e-5  # au
    R = r1 + r2
    gm = m1 + m2
    D, v0 = 40 * factor * R, 0.02  # start 40 search radii apart, approaching at v0 (code units)
    b = b_over_r * factor * R
    sim, bodies = _sim_pair(m1, m2, factor * r1, factor * r2, [D, b, 0.0], [-v0, 0.0, 0.0])
    with pytest.raises(rebound.Collision):
        sim.integrate(100.0)
    i, j = colliding_pair(sim)
    c = measure(sim, i, j, bodies, "x", factor)
    d0 = math.hypot(D, b)
    v_c = math.sqrt(v0 * v0 + 2 * gm * (1 / R - 1 / d0))
    v_f = math.sqrt(v0 * v0 + 2 * gm * (1 / (factor * R) - 1 / d0))
    assert c["v_imp"] == pytest.approx(v_c * V_UNIT, rel=1e-9)
    assert c["angle_deg"] == pytest.approx(math.degrees(math.asin(b * v0 / (factor * R * v_f))), abs=1e-6)
    assert c["target"]["radius"] == pytest.approx(r1 * AU, rel=1e-14)
    assert c["v_esc"] == pytest.approx(math.sqrt(2 * gm / R) * V_UNIT, rel=1e-12)
    assert c["target"]["name"] == "A" and c["projectile"]["name"] == "B"
    assert c["target"]["mass"] == pytest.approx(m1 * M_SUN, rel=1e-15)
    assert c["projectile"]["water_mass"] == 2e20
    assert c["projectile"]["water_fraction"] == pytest.approx(2e20 / (m2 * M_SUN), rel=1e-15)
    dx = np.subtract(c["projectile"]["x"], c["target"]["x"])
    dv = np.subtract(c["projectile"]["v"], c["target"]["v"])
    # heliocentric positions ~1 au: round-off ~1e-16 au each, so an absolute tolerance of 1e-14 au
    assert np.linalg.norm(dx) == pytest.approx(R * AU, abs=1e-14 * AU)
    assert np.linalg.norm(dv) == pytest.approx(c["v_imp"], rel=1e-12)
    cos_angle = -(dx @ dv) / (np.linalg.norm(dx) * np.linalg.norm(dv))
    assert math.degrees(math.acos(min(cos_angle, 1.0))) == pytest.approx(c["angle_deg"], abs=1e-6)


def test_replace_pair_conserves_mass_momentum_water_in_the_simulation():
    m1, m2 = 3e-7, 1e-7
    r1, r2 = 2e-5, 1.5e-5
    R = r1 + r2
    sim, bodies = _sim_pair(m1, m2, r1, r2, [40 * R, 0.5 * R, 0.0], [-0.05, 0.0, 0.0])
    with pytest.raises(rebound.Collision):
        sim.integrate(100.0)
    i, j = colliding_pair(sim)
    c = measure(sim, i, j, bodies, "x")
    o = scaling_outcome(c)
    assert len(o["remnants"]) == 2, o["regime"]

    def totals():
        ps = [sim.particles[k] for k in range(sim.N)]
        return (sum(p.m for p in ps) * M_SUN, sum(p.m * np.array(p.vxyz) for p in ps) * M_SUN * V_UNIT,
                sum(b["water"] for b in bodies.values()), sum(b["core"] for b in bodies.values()))

    m0, p0, w0, c0 = totals()
    res = replace_pair(sim, c, o, bodies, G_SI)
    m1_, p1, w1, c1 = totals()
    deb = res["debris"]
    assert m1_ + deb["mass"] == pytest.approx(m0, rel=1e-14)
    assert w1 + deb["water"] == pytest.approx(w0, rel=1e-14)
    assert c1 + deb["core"] == pytest.approx(c0, rel=1e-14)
    scale = m0 * c["v_imp"]
    assert np.abs(p1 + np.array(deb["momentum"]) - p0).max() <= 1e-12 * scale
    assert colliding_pair(sim) is None  # the remnants do not overlap-and-approach


# ---------------------------------------------------------------------------------------------------
# input

SYSTEM = """
name = "t"
[star]
mass = 1.988409870698051e30
radius = 6.957e8
[[bodies]]
name = "a"
a = 1.0
mass = 6e23
water_fraction = 0.0
core_fraction = 0.3
[[bodies]]
name = "b"
a = 1.1
mass = 6e23
water_fraction = 0.1
{extra}
"""


def test_body_without_composition_is_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SYSTEM.format(extra=""))
    with pytest.raises(ConfigError, match=r"bodies\[1\]\.core_fraction"):
        load_evolve_system(f)
    assert main(["evolve", str(f), "--outcome", "merge", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "core_fraction" in err[0] and "'b'" in err[0]
    f.write_text(SYSTEM.format(extra="core_fraction = 0.2"))
    es = load_evolve_system(f)
    assert es.composition["b"].core_fraction == 0.2 and es.composition["b"].water_fraction == 0.1


@pytest.mark.parametrize("args, key", [(["--outcome", "bogus"], "--outcome"), (["--realisations", "-1"],
                                                                               "--realisations"),
                                       (["--workers", "0"], "--workers"),
                                       (["--outcome", "merge", "--scheduler", "tcp://127.0.0.1:9"], "scheduler")])
def test_bad_cli_input_is_one_line_exit_2(tmp_path, capsys, args, key):
    f = tmp_path / "s.toml"
    f.write_text(SYSTEM.format(extra="core_fraction = 0.2"))
    assert main(["evolve", str(f), *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0]
    assert not (tmp_path / "o").exists()  # nothing started, nothing written


def test_bad_evolve_setting_names_the_key(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SYSTEM.format(extra="core_fraction = 0.2\n[evolve]\nyears = -3"))
    with pytest.raises(ConfigError, match=r"evolve\.years"):
        load_evolve_system(f)


def test_engine_shape_fills_the_cores_with_the_collisions_in_flight():
    """Defaults of --workers / --threads-per-worker: one worker per sph realisation (the collisions that can
    run at once), at most the cores, the cores shared out among them; explicit values are kept."""
    from taisph.evolve.cli import engine_shape

    for cores in range(1, 17):
        for systems in range(0, 6):
            w, t = engine_shape(None, None, systems, False, cores)
            assert w == max(1, min(systems, cores)) and t == max(1, cores // w)
            assert w * t <= cores or (w, t) == (1, 1)
            assert engine_shape(3, None, systems, False, cores) == (3, max(1, cores // 3))
            w, t = engine_shape(None, 2, systems, False, cores)
            assert t == 2 and w == max(1, min(systems, cores // 2))
            assert engine_shape(4, 5, systems, False, cores) == (4, 5)
            assert engine_shape(None, None, systems, True, cores)[1] == 1   # external workers: 1 thread
    assert engine_shape(None, None, 1, False, 2) == (1, 2)     # this project's machine, one realisation
    assert engine_shape(None, None, 2, False, 2) == (2, 1)
