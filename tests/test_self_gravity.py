"""Two self-gravitating bodies at rest fall together and merge (``scenarios/gravity_merge.toml``, realistic G,
strengthless basalt spheres of radius 500 km on their hydrostatic profiles)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from taisph.analysis.fragments import find_fragments
from taisph.simulation import Simulation
from tests.helpers import scenario

R = 500e3      # m, radius of each body in the scenario
G = 6.674e-11


def _merge_sim(spacing: float, half_separation: float | None = None, method: str = "tree") -> Simulation:
    ov = [f"setup.spacing={spacing}", f"gravity.method={method}"]
    if half_separation is not None:
        ov += [f"bodies.0.center.0={-half_separation}", f"bodies.1.center.0={half_separation}"]
    return Simulation.from_file(scenario("gravity_merge"), overrides=ov)


def _separation(sim: Simulation) -> tuple[float, float, float]:
    """Distance of the two bodies' centres of mass, and their masses."""
    x, m, b = sim.state.get("x"), sim.state.get("m"), sim.state.get("body")
    com = [(m[b == k, None] * x[b == k]).sum(0) / m[b == k].sum() for k in (0, 1)]
    return float(np.linalg.norm(com[1] - com[0])), float(m[b == 0].sum()), float(m[b == 1].sum())


def _point_mass_fall(s0: float, mu: float, times: np.ndarray) -> np.ndarray:
    """Radial two-body free fall from rest, s'' = -G (m1 + m2)/s² (scipy, an independent integration)."""
    sol = solve_ivp(lambda t, y: [y[1], -mu / y[0] ** 2], (0.0, float(times[-1])), [s0, 0.0],
                    t_eval=times, rtol=1e-12, atol=[1e-6, 1e-12])
    return sol.y[0]


def test_two_bodies_fall_together_as_point_masses() -> None:
    """Centres 3R apart, direct gravity, 2 x 912 particles (R/6); 1000 s = about 1/4 of the time to contact.

    A body's centre of mass moves only under the other body's gravity (its own forces cancel pairwise and
    the bodies are out of SPH contact), which for two spherical bodies is the point-mass force.  What
    differs: the lattice spheres' multipoles (initial mutual force 3e-4 above G m1 m2/s² at R/6; 8e-3 at
    R/4) and the tidal stretching of the bodies as they approach (+0.2 % of the fall by 1000 s, at every
    resolution).  Measured: the fall distance is 0.04 %, 0.08 %, 0.14 %, 0.23 % above the point-mass one at
    250, 500, 750, 1000 s; bound 0.5 %.
    """
    sim = _merge_sim(83333.3, half_separation=1.5 * R, method="direct")
    s0, m1, m2 = _separation(sim)
    c0 = sim.conserved()
    times = np.array([250.0, 500.0, 750.0, 1000.0])
    expected = _point_mass_fall(s0, G * (m1 + m2), times)
    for t, s_pm in zip(times, expected, strict=True):
        sim.advance_to(float(t))
        s = _separation(sim)[0]
        fall = s0 - s_pm
        assert abs((s0 - s) - fall) < 5e-3 * fall, (t, s0 - s, fall)
    c = sim.conserved()
    # the fall at early times: s0 - s ≈ ½ a0 t² with a0 = G(m1+m2)/s0² (to O(t⁴): 1.5 % at 1000 s)
    a0 = G * (m1 + m2) / s0**2
    assert abs((s0 - _separation(sim)[0]) / (0.5 * a0 * 1000.0**2) - 1.0) < 0.03
    # momentum: direct gravity and the SPH forces are pairwise antisymmetric; relative to m v of one body
    v_rel = np.sqrt(2.0 * G * (m1 + m2) * (1.0 / expected[-1] - 1.0 / s0))
    p = np.linalg.norm([c["px"], c["py"], c["pz"]])
    assert p < 1e-9 * m1 * v_rel
    # energy: the integrator error, relative to the kinetic energy gained (bound 1 %; measured 1e-6)
    assert abs(c["e_total"] - c0["e_total"]) < 1e-2 * c["e_kin"]


@pytest.mark.slow
def test_two_bodies_merge() -> None:
    """The scenario at 2 x 268 particles (R/4), tree gravity, to its end (6000 s): the bodies touch at
    t ≈ 800 s and merge into one body (one friends-of-friends group, the two halves' centres of mass within
    the merged body: for two hemispheres of a sphere of radius 2^(1/3) R they would be 0.94 R apart),
    energy conserved to 1e-4 |W| (measured ~3e-5 at R/6).  Total momentum: tree forces (θ = 0.5) are not
    pairwise antisymmetric, so it drifts: measured 1.3e-3 of m1 v_contact by 6000 s (a centre-of-mass drift
    of ~0.1 m/s); bound 5e-3."""
    sim = _merge_sim(125e3)
    s0, m1, _ = _separation(sim)
    c0 = sim.conserved()
    s_min = s0
    while sim.t < sim.scenario.simulation.end_time - 1e-9:
        sim.advance_to(min(sim.scenario.simulation.end_time, sim.t + 500.0))
        s_min = min(s_min, _separation(sim)[0])
    c = sim.conserved()
    s_end = _separation(sim)[0]
    assert s_min < 1.0 * R and s_end < 1.3 * R
    d = sim.arrays()
    frags = find_fragments(d["x"], d["v"], d["m"], d["sml"], linking_length=1.5)
    assert len(frags) == 1 and frags.n_particles[0] == sim.n
    assert abs(c["e_total"] - c0["e_total"]) < 1e-4 * abs(c0["e_grav"])
    v_contact = np.sqrt(2.0 * G * 2.0 * m1 * (1.0 / (2.0 * R) - 1.0 / s0))
    assert np.linalg.norm([c["px"], c["py"], c["pz"]]) < 5e-3 * m1 * v_contact


def test_rebuild_interval_refits_between_builds() -> None:
    """``gravity.rebuild_interval = 4``: three refits follow each full build (none is forced by the skin:
    the bodies barely move in 250 s), and the fall agrees with the run that builds at every evaluation to
    well within the tree's force error (refitted boxes are as valid as built ones; the two walks differ
    only in which nodes they accept)."""
    falls = {}
    for interval in (1, 4):
        sim = Simulation.from_file(scenario("gravity_merge"), overrides=[
            "setup.spacing=83333.3", f"bodies.0.center.0={-1.5 * R}", f"bodies.1.center.0={1.5 * R}",
            f"gravity.rebuild_interval={interval}"])
        assert sim.gravity.rebuild_interval == interval
        s0 = _separation(sim)[0]
        sim.advance_to(250.0)
        falls[interval] = s0 - _separation(sim)[0]
        calls = sim.gravity.builds + sim.gravity.refits
        if interval == 1:
            assert sim.gravity.refits == 0
        else:
            assert sim.gravity.refits > 0 and sim.gravity.builds == -(-calls // interval)
    assert falls[4] == pytest.approx(falls[1], rel=1e-4)
