"""A small elastic body on a circular orbit about a gravitating point mass (G = 1 units)."""

import numpy as np

from taisph.config import validate_scenario
from taisph.simulation import Simulation

G = 1.0
M_CENTRAL = 1000.0
R_ORBIT = 100.0


def _scenario(method: str = "direct") -> dict:
    m_body = 4.0 / 3.0 * np.pi * 1.0**3 * 1.0     # the set-up gives the body exactly ρ V
    v_circ = np.sqrt(G * (M_CENTRAL + m_body) / R_ORBIT)   # relative speed of a circular two-body orbit
    return {
        "simulation": {"dim": 3, "end_time": 1.0},
        "gravity": {"enabled": True, "method": method, "G": G},
        "bodies": [{"material": "rubber", "shape": {"type": "sphere", "radius": 1.0}, "spacing": 0.5,
                    "center": [R_ORBIT, 0.0, 0.0], "velocity": [0.0, float(v_circ), 0.0]}],
        "point_masses": [{"name": "star", "mass": M_CENTRAL, "position": [0.0, 0.0, 0.0]}],
    }


def test_body_orbits_point_mass() -> None:
    sim = Simulation(validate_scenario(_scenario()))
    m_body = sim.state.get("m").sum()
    period = 2 * np.pi * np.sqrt(R_ORBIT**3 / (G * (M_CENTRAL + m_body)))
    c0 = sim.conserved()
    sim.advance_to(0.25 * period)
    c = sim.conserved()
    x = sim.state.get("x")
    m = sim.state.get("m")
    com = (m[:, None] * x).sum(0) / m.sum()
    pm = sim.point_masses
    sep = com - pm.x[0]
    # a quarter orbit: the body is near +y (the point mass recoils slightly, so use the separation)
    assert abs(np.linalg.norm(sep) - R_ORBIT) / R_ORBIT < 1e-3
    assert abs(np.degrees(np.arctan2(sep[1], sep[0])) - 90.0) < 0.5
    # total momentum (body + point mass) exactly conserved: equal and opposite forces
    p_scale = c0["e_kin"] ** 0.5 * (m.sum() + M_CENTRAL) ** 0.5
    assert abs(c["px"] - c0["px"]) < 1e-12 * p_scale and abs(c["py"] - c0["py"]) < 1e-12 * p_scale
    # energy: the RK2 time-integration error over ~500 steps, relative to the orbital binding energy
    assert abs(c["e_total"] - c0["e_total"]) < 1e-4 * abs(c0["e_grav"])
    assert abs(c["Lz"] - c0["Lz"]) < 1e-4 * abs(c0["Lz"])


def test_point_mass_reactions_are_exact_and_repeatable(rng) -> None:
    """The reactions A_k on two point masses from 200,000 particles: against the numpy sum, to 1e-12 of the
    sum of the terms' magnitudes (round-off of a sum of 2e5 terms: ~sqrt(n) ulp of that scale, bounded by
    n ulp = 2e-11 in the worst case); equal and opposite to the pull on the particles (Σ m_i g_i + Σ_k M_k A_k
    = 0 to 1e-12 of Σ m_i |g_i|); and the same bits in every call: with several threads, an atomic add per
    particle made them depend on the interleaving (5-6 distinct results of 6 calls on two threads; with one
    thread this part cannot fail)."""
    import taichi as ti

    from taisph.gravity.point_masses import PointMasses

    n = 200_000
    x_np = rng.normal(size=(n, 3))
    m_np = rng.uniform(0.5, 1.5, n)
    x = ti.ndarray(ti.f64, (n, 3))
    x.from_numpy(x_np)
    m = ti.ndarray(ti.f64, n)
    m.from_numpy(m_np)
    acc = ti.ndarray(ti.f64, (n, 3))
    pot = ti.ndarray(ti.f64, n)
    pos = np.array([[0.0, 0.0, 0.0], [5.0, 1.0, 0.0]])
    pm = PointMasses(["star", "planet"], pos.copy(), np.zeros((2, 3)), np.array([1e3, 1.0]), np.array([0.1, 0.2]))
    results = set()
    for _ in range(6):
        acc.fill(0.0)
        pm.couple(x, m, n, G, acc, pot, ti.f64)
        results.add(pm.acc.tobytes())
    assert len(results) == 1
    g = acc.to_numpy()
    mutual = np.zeros((2, 3))
    for k, j in ((0, 1), (1, 0)):
        d = pos[k] - pos[j]
        mutual[k] = -G * pm.m[j] * d / (d @ d + pm.eps[k] ** 2 + pm.eps[j] ** 2) ** 1.5
    for k in range(2):
        d = x_np - pos[k]
        terms = G * m_np[:, None] * d / ((d * d).sum(1) + pm.eps[k] ** 2)[:, None] ** 1.5
        assert (np.abs(pm.acc[k] - mutual[k] - terms.sum(0)) <= 1e-12 * np.abs(terms).sum(0)).all()
    total = (m_np[:, None] * g).sum(0) + (pm.m[:, None] * (pm.acc - mutual)).sum(0)
    assert np.abs(total).max() <= 1e-12 * (m_np * np.linalg.norm(g, axis=1)).sum()
