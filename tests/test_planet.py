"""Planet bodies (taisph.setup.planet): WoMa's hydrostatic profile, SEAGen's equal-mass shells.

The checks that need WoMa build real profiles (WoMa loads its tables and compiles numba code: tens of
seconds) and are ``slow``; the spec checks run by default without WoMa.  Small SESAME planets
(iron core, basalt mantle, 10²³ kg) keep them within a minute each.
"""

from __future__ import annotations

import math
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from taisph.analysis.disk import classify
from taisph.errors import ConfigError
from taisph.materials import load_material
from taisph.materials.evaluate import evaluate_eos
from taisph.setup.bodies import build_body
from taisph.setup.planet import PlanetProfile, build_planet, parse_planet, seagen_place
from taisph.setup.shapes import Sphere
from taisph.simulation import Simulation
from taisph.sph.kernels import evaluate_kernel

from .helpers import planet_body_toml, planet_toml, scenario

G = 6.674e-11
M_CORE, M_MANTLE = 3.0e22, 7.0e22
# isothermal (T ∝ ρ⁰): WoMa has no entropies for SESAME tables, so "adiabatic" needs ANEOS or AQUA
SPEC = {"type": "planet", "surface_temperature": 1500.0,
        "layers": [{"material": "iron_sesame", "mass": M_CORE, "T_rho": "power=0"},
                   {"material": "basalt_sesame", "mass": M_MANTLE, "T_rho": "power=0"}]}


def test_planet_spec_errors_name_the_key():
    basalt = load_material("basalt")   # Tillotson: not on a WoMa table
    with pytest.raises(ConfigError, match=r"bodies.0.shape.colour"):
        parse_planet({"type": "planet", "colour": "blue"}, "basalt", [basalt], "bodies.0.shape")
    with pytest.raises(ConfigError, match="needs a material on a WoMa table"):
        parse_planet({"type": "planet", "mass": 1e22}, "basalt", [basalt], "bodies.0.shape")
    with pytest.raises(ConfigError, match="1 to 3 layer"):
        parse_planet({"type": "planet", "layers": []}, "basalt", [basalt], "bodies.0.shape")
    # a stand-in for the library material (parse_planet reads name, eos_source, rho0): loading the real one
    # converts its table, which needs the optional extra
    basalt_s = SimpleNamespace(name="basalt_sesame", eos_source="woma:SESAME_basalt_7530.txt", rho0=2800.0)
    for bad in (0.0, -3600.0, "fast"):
        with pytest.raises(ConfigError, match=r"bodies.0.shape.spin_period"):
            parse_planet({"type": "planet", "mass": 1e22, "spin_period": bad}, "basalt_sesame", [basalt_s],
                         "bodies.0.shape")
    # three spinning layers parse (the profile needs WoMa: tests/test_planet_spin.py)
    three = parse_planet({"type": "planet", "mass": 1e22, "spin_period": 86400.0,
                          "layers": [{"material": "basalt_sesame", "radius": r} for r in (1e5, 2e5)]
                          + [{"material": "basalt_sesame"}]}, "basalt_sesame", [basalt_s], "bodies.0.shape")
    assert three.spin_period == 86400.0 and len(three.layers) == 3
    for bad in (0.0, -1.0, True, ""):
        with pytest.raises(ConfigError, match=r"bodies.0.shape.particle_mass"):
            parse_planet({"type": "planet", "mass": 1e22, "particle_mass": bad}, "basalt_sesame", [basalt_s],
                         "bodies.0.shape")


def _synthetic_profile(R=2.0e6, R1=1.1e6, rho_core=8000.0, rho_mantle=3300.0):
    """A two-layer constant-density profile (SEAGen needs no EOS): iron-like core, rock-like mantle."""
    r = np.linspace(R / 2000, R, 2000)
    rho = np.where(r <= R1, rho_core, rho_mantle)
    mass = 4 * np.pi / 3 * (rho_core * R1**3 + rho_mantle * (R**3 - R1**3))
    return PlanetProfile(r=r, rho=rho, p=np.zeros_like(r), T=np.full_like(r, 1000.0), u=np.full_like(r, 1e6),
                         layer=(r > R1).astype(np.int32), mat_id=np.where(r <= R1, 401, 400),
                         layer_masses=np.array([rho_core * 4 / 3 * np.pi * R1**3, 0.0]),
                         layer_radii=np.array([R1, R]), mass=mass, radius=R, central_pressure=0.0,
                         central_density=rho_core, spin_period=None, equatorial_radius=R)


def test_seagen_counts_come_in_levels_and_particle_mass_gives_exact_equal_masses():
    """SEAGen alone cannot give a chosen particle mass (its counts jump between whole-core-shell levels);
    ``particle_mass`` recounts the nearest level's shells: n = round(M/m) particles of mass M/n, the layer
    masses SEAGen's to the placement's error, and no more density noise than SEAGen's own shells."""
    pytest.importorskip("seagen")
    prof = _synthetic_profile()
    native = {n: seagen_place(prof, n, seed=1)["m"].size for n in range(1400, 2600, 100)}
    assert len(set(native.values())) <= 3 and max(abs(k / n - 1) for n, k in native.items()) > 0.2, native
    for n in (450, 1500, 3000):
        a = seagen_place(prof, n, seed=1)
        b = seagen_place(prof, n, mass_per_particle=prof.mass / n, seed=1)
        # n = round(M_SEAGen / m), M_SEAGen the profile's mass to 10⁻³: n as asked to 10⁻³, masses exactly equal
        assert abs(b["m"].size - n) <= 1 + 1e-3 * n and np.ptp(b["m"]) == 0.0
        assert b["m"][0] == pytest.approx(prof.mass / n, rel=1e-3 + 1.0 / n)
        assert b["m"].sum() == pytest.approx(prof.mass, rel=1e-3)       # SEAGen's integral of the profile
        for k in (401, 400):   # layer masses: the recount moves less than the placement's own error
            assert b["m"][b["mat_id"] == k].sum() == pytest.approx(a["m"][a["mat_id"] == k].sum(), rel=5e-3)
        r = np.linalg.norm(b["x"], axis=1)
        assert r.max() < prof.radius and np.allclose(b["rho"][r < 1.0e6], 8000.0)
    # density noise inside the mantle (SPH density, away from the surface and the interface)
    noise = {}
    for label, pm in (("seagen", None), ("recount", prof.mass / 3000)):
        c = seagen_place(prof, 3000, mass_per_particle=pm, seed=2)
        h = 1.3 * (c["m"] / c["rho"]) ** (1 / 3)
        rho = _sph_density(c["x"], c["m"], h)
        noise[label] = _shell_noise(np.linalg.norm(c["x"], axis=1), rho, 1.35e6, 1.6e6)[0]
    print("mantle density noise std/mean:", noise)
    assert noise["recount"] < 0.01 and noise["recount"] < 2.0 * noise["seagen"]   # measured 0.20 % vs 0.14 %


def _sph_density(x, m, h):
    """ρ_i = Σ_j m_j W(r_ij, h_i) (cubic spline, support 2h), with scipy's tree."""
    tree = cKDTree(x)
    pairs = tree.query_pairs(2.0 * h.max(), output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(len(m))])
    j = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(len(m))])
    r = np.linalg.norm(x[i] - x[j], axis=1)
    w, _ = evaluate_kernel("cubic_spline", 3, r, h[i])
    return np.bincount(i, weights=m[j] * w, minlength=len(m))


def _shell_noise(r, rho_sph, lo, hi):
    """Relative scatter std(ρ)/mean(ρ) of the SPH density of the particles with lo ≤ r < hi."""
    sel = (r >= lo) & (r < hi)
    return float(rho_sph[sel].std() / rho_sph[sel].mean()), int(sel.sum())


@pytest.mark.slow
def test_planet_body_matches_its_profile(table_cache):
    pytest.importorskip("woma")
    mats = [load_material("basalt_sesame"), load_material("iron_sesame")]
    pb = build_planet(SPEC, 2000, mats, "basalt_sesame", h_factor=1.3, seed=3)
    prof, body = pb.profile, pb.particles
    # layer masses as asked, to the placement's error (SEAGen's outermost shell: < 1 %)
    np.testing.assert_allclose(prof.layer_masses, [M_CORE, M_MANTLE], rtol=2e-3)   # WoMa's tolerance 1e-3
    np.testing.assert_allclose(body.layer_masses(), [M_CORE, M_MANTLE], rtol=1e-2)
    assert body.mass == pytest.approx(M_CORE + M_MANTLE, rel=1e-2)
    assert np.ptp(body.m) / body.m.mean() < 1e-2                                   # equal masses
    # the profile is hydrostatic: p_c = ∫ G M(r) ρ / r² dr and M = ∫ 4π r² ρ dr, integrated independently
    r, rho = prof.r, prof.rho
    m_enc = np.concatenate([[0.0], np.cumsum(0.5 * (4 * np.pi * r[1:] ** 2 * rho[1:] + 4 * np.pi * r[:-1] ** 2
                                                    * rho[:-1]) * np.diff(r))])
    assert m_enc[-1] == pytest.approx(prof.mass, rel=5e-3)
    g = np.where(r > 0, G * m_enc / np.maximum(r, 1e-30) ** 2, 0.0)
    p_c = np.trapezoid(g * rho, r) + prof.p[-1]
    assert p_c == pytest.approx(prof.central_pressure, rel=1e-2)
    assert prof.radius == pytest.approx(r[-1]) and prof.layer_radii[-1] == pytest.approx(prof.radius)
    # particles sample the profile (shell by shell, so compare integrals): moment of inertia
    # (2/3) Σ m r² vs (8π/3) ∫ ρ r⁴ dr (measured −0.65 %) and mean radius (−0.22 %)
    rp = np.linalg.norm(body.x - body.com, axis=1)
    assert rp.max() < prof.radius
    assert (2 / 3) * (body.m * rp**2).sum() == pytest.approx(8 * np.pi / 3 * np.trapezoid(rho * r**4, r), rel=0.02)
    assert (body.m * rp).sum() / body.m.sum() == pytest.approx(
        np.trapezoid(4 * np.pi * r**3 * rho, r) / m_enc[-1], rel=0.01)
    # (no p(ρ, u) check on SESAME: WoMa's own P(u, ρ) differs from its profile's P(ρ, T) by tens of per
    # cent on these 37-temperature tables; the ANEOS check is in test_giant_impact_scenario_smoke)


@pytest.mark.slow
def test_placed_planet_has_less_surface_and_interface_noise_than_a_lattice(table_cache):
    pytest.importorskip("woma")
    mats = [load_material("basalt_sesame"), load_material("iron_sesame")]
    pb = build_planet(SPEC, 4000, mats, "basalt_sesame", h_factor=1.3, seed=3)
    placed = pb.particles
    R, R1 = pb.profile.radius, pb.profile.layer_radii[0]
    # the lattice body: same radius, core radius and mean layer densities, hcp, about as many particles
    rho_core = M_CORE / (4 / 3 * math.pi * R1**3)
    rho_mantle = M_MANTLE / (4 / 3 * math.pi * (R**3 - R1**3))
    lat = build_body(Sphere(R), 3, n_particles=placed.n, lattice="hcp", materials=[1, 0],
                     layers=[{"material": 1, "rho": rho_core, "outer_fraction": R1 / R},
                             {"material": 0, "rho": rho_mantle}])
    noise = {}
    for label, b in (("placed", placed), ("lattice", lat)):
        h = 1.3 * (b.m / b.rho) ** (1 / 3)
        rho = _sph_density(b.x, b.m, h)
        r = np.linalg.norm(b.x - b.com, axis=1)
        hm = float(np.median(h))
        noise[label] = (_shell_noise(r, rho, R - 2 * hm, R + hm)[0],          # outermost 2h
                        _shell_noise(r, rho, R1 - hm, R1)[0],                # the core's top h
                        _shell_noise(r, rho, R1, R1 + hm)[0])                # the mantle's bottom h
    print("density noise std/mean (surface 2h, core top h, mantle bottom h):", noise)
    assert noise["placed"][0] < noise["lattice"][0]
    assert noise["placed"][1] < noise["lattice"][1] and noise["placed"][2] < noise["lattice"][2]


@pytest.mark.slow
def test_planet_stays_in_equilibrium(table_cache, tmp_path):
    """Three sound-crossing times 2R/c̄ of a 1000-particle planet (no relaxation: SEAGen's shells on
    WoMa's profile already are in equilibrium): the radius enclosing 90 % of the mass and the central
    density (mean of the innermost 20 particles) drift by less than 5 % and 10 %."""
    pytest.importorskip("woma")
    path = tmp_path / "planet.toml"
    path.write_text(planet_toml("planet_eq", 1.0))
    sim = Simulation.from_file(path)
    a0 = sim.arrays()
    r0 = np.linalg.norm(a0["x"] - (a0["m"][:, None] * a0["x"]).sum(0) / a0["m"].sum(), axis=1)
    R = r0.max()
    t_cross = 2 * R / float(np.average(a0["soundspeed"], weights=a0["m"]))

    def radius90(a):
        r = np.linalg.norm(a["x"] - (a["m"][:, None] * a["x"]).sum(0) / a["m"].sum(), axis=1)
        o = np.argsort(r)
        return float(np.interp(0.9, np.cumsum(a["m"][o]) / a["m"].sum(), r[o])), float(a["rho"][o[:20]].mean())

    R90_0, rhoc_0 = radius90(a0)
    sim.advance_to(3.0 * t_cross)
    R90, rhoc = radius90(sim.arrays())
    print(f"t_cross {t_cross:.0f} s, R90 {R90_0:.4g} -> {R90:.4g}, rho_c {rhoc_0:.4g} -> {rhoc:.4g}")
    assert abs(R90 / R90_0 - 1) < 0.05
    assert abs(rhoc / rhoc_0 - 1) < 0.10


@pytest.mark.slow
def test_giant_impact_scenario_smoke(table_cache):
    """scenarios/giant_impact.toml, tiny (--set): builds (ANEOS planets), steps, conserves mass, and its
    outcome splits into planet, disk and escaping mass."""
    pytest.importorskip("woma")
    sim = Simulation.from_file(scenario("giant_impact"), overrides=[
        "bodies.0.n_particles=300", "bodies.1.n_particles=60", "simulation.end_time=300"])
    a0 = sim.arrays()
    # taisph's converted ANEOS tables give WoMa's profile pressure at the placed particles' (ρ, u): WoMa's
    # log-log (ρ, T) interpolation vs taisph's bilinear (ρ, u) one of the same files (measured: median
    # 0.9 %, 95th percentile 2.4 % on a 2,763-particle impactor)
    cfg_planet = sim.scenario.bodies[1]
    pb = build_planet(dict(cfg_planet.shape), 60, sim.materials, cfg_planet.material, h_factor=1.3, seed=5)
    p, _ = evaluate_eos(pb.particles.rho, pb.u, sim.materials, pb.particles.material)
    rel = np.abs(p - pb.p) / np.maximum(pb.p, 1e7)
    assert np.median(rel) < 0.03, np.median(rel)
    assert set(np.unique(a0["material_type"])) == {0, 1}
    sim.advance_to(300.0)
    a = sim.arrays()
    assert a["m"].sum() == pytest.approx(a0["m"].sum(), rel=1e-12) and np.all(np.isfinite(a["x"]))
    out, cls = classify(a["x"], a["v"], a["m"], a["rho"], 6.674e-11)
    assert out.planet_mass + out.disk_mass + out.escaping_mass == pytest.approx(a["m"].sum())
    assert out.planet_mass > 0.9 * a["m"].sum()


# a three-layer body given its mass and the two inner radii (WoMa finds the outer radius): SESAME iron core,
# basalt mantle, water ocean, isothermal at 300 K under 1 kbar (at 1 bar WoMa's inversion of the SESAME
# water table gives vapour densities there and no profile is found: "R tends to R_max")
SPEC3 = {"type": "planet", "surface_temperature": 300.0, "surface_pressure": 1.0e8, "mass": 1.0e23,
         "layers": [{"material": "iron_sesame", "radius": 8.0e5, "T_rho": "power=0"},
                    {"material": "basalt_sesame", "radius": 1.7e6, "T_rho": "power=0"},
                    {"material": "water_sesame", "T_rho": "power=0"}]}


@pytest.mark.slow
def test_three_layer_and_radius_given_planets(table_cache):
    """Layers given by radii: WoMa's profile has the asked mass and inner radii, and the placed particles'
    layer masses are the profile's to the placement's error (SEAGen's shells; measured below 1 %)."""
    pytest.importorskip("woma")
    mats = [load_material("water_sesame"), load_material("basalt_sesame"), load_material("iron_sesame")]
    pb = build_planet(SPEC3, 3000, mats, "water_sesame", h_factor=1.3, seed=3)
    prof, body = pb.profile, pb.particles
    print("3 layers: R", prof.radius, "R_layer", prof.layer_radii, "M_layer", prof.layer_masses,
          "particles", body.layer_masses(), "n", body.n)
    assert prof.mass == pytest.approx(1.0e23, rel=2e-3)
    # WoMa puts a boundary on its profile grid (step R / num_prof = 2.2 km; measured -0.10 %, -0.05 %)
    np.testing.assert_allclose(prof.layer_radii[:2], [8.0e5, 1.7e6], atol=2 * prof.radius / 1000)
    assert prof.layer_masses.sum() == pytest.approx(prof.mass, rel=1e-3)
    assert prof.radius > 1.7e6 and np.all(np.diff(prof.layer_radii) > 0)
    np.testing.assert_allclose(body.layer_masses(), prof.layer_masses, rtol=0.02)
    assert [mats[k].name for k in np.unique(body.material[body.layer == 2])] == ["water_sesame"]
    r = np.linalg.norm(body.x - body.com, axis=1)
    for k, (lo, hi) in enumerate(zip(np.r_[0.0, prof.layer_radii[:-1]], prof.layer_radii, strict=True)):
        rk = r[body.layer == k]   # each layer's particles between its radii (to a shell width)
        assert rk.min() >= lo - 0.5 * body.spacing and rk.max() <= hi
    # equal masses asked: the same layer masses, to the same error
    eq = build_planet(dict(SPEC3, particle_mass=prof.mass / 2500), None, mats, "water_sesame", h_factor=1.3,
                      seed=3)
    # n = round(M_SEAGen / m): SEAGen integrates this profile to 0.4 % less mass (measured n = 2490)
    assert eq.particles.n == pytest.approx(2500, rel=0.01) and np.ptp(eq.particles.m) == 0.0
    np.testing.assert_allclose(eq.particles.layer_masses(), prof.layer_masses, rtol=0.02)
    # one layer of given radius (mass found), two layers of given mass and core radius (outer radius found)
    one = build_planet({"type": "planet", "radius": 1.5e6, "surface_temperature": 1500.0,
                        "layers": [{"material": "basalt_sesame", "T_rho": "power=0"}]}, 1000, mats,
                       "basalt_sesame", h_factor=1.3, seed=1)
    assert one.profile.radius == pytest.approx(1.5e6, abs=2 * 1.5e6 / 1000)
    assert one.particles.mass == pytest.approx(one.profile.mass, rel=1e-2)
    assert 4 / 3 * np.pi * 1.5e6**3 * 2500 < one.profile.mass < 4 / 3 * np.pi * 1.5e6**3 * 3500
    two = build_planet({"type": "planet", "mass": 1.0e23, "surface_temperature": 1500.0,
                        "layers": [{"material": "iron_sesame", "radius": 9.0e5, "T_rho": "power=0"},
                                   {"material": "basalt_sesame", "T_rho": "power=0"}]}, 1000, mats,
                       "basalt_sesame", h_factor=1.3, seed=1)
    assert two.profile.layer_radii[0] == pytest.approx(9.0e5, abs=2 * two.profile.radius / 1000)
    assert two.profile.mass == pytest.approx(1.0e23, rel=2e-3)
    np.testing.assert_allclose(two.particles.layer_masses(), two.profile.layer_masses, rtol=0.02)


IMPACT_TOML = (textwrap.dedent("""
    [simulation]
    name = "equal_mass_impact"
    dim = 3
    end_time = 1.0
    [gravity]
    enabled = true
""") + planet_body_toml("target", 2000)
               + textwrap.dedent("""    [[bodies]]
    name = "impactor"
    material = "basalt_sesame"
    flaws = false
    [bodies.shape]
    type = "planet"
    surface_temperature = 1500.0
    mass = 2.0e22
    particle_mass = "{match}"
    [[bodies.shape.layers]]
    material = "basalt_sesame"
    T_rho = "power=0"
    [impact]
    projectile = "impactor"
    target = "target"
    speed = 2.0e3
    angle_deg = 45.0
    separation = 5.0e5
    [materials.basalt_sesame]
    has_strength = false
    """))


@pytest.mark.slow
def test_impactor_takes_the_targets_particle_mass(table_cache, tmp_path):
    """``particle_mass = "target"``: the impactor's particles weigh what the target's do (SEAGen alone:
    its count levels leave them tens of per cent apart), through the scene and [impact]."""
    pytest.importorskip("woma")
    path = tmp_path / "impact.toml"
    path.write_text(IMPACT_TOML.format(match="target"))
    sim = Simulation.from_file(path)
    a = sim.arrays()
    body = a["body"]
    m_t, m_i = a["m"][body == 0], a["m"][body == 1]
    print(f"target {m_t.size} x {m_t.mean():.5g} kg, impactor {m_i.size} x {m_i.mean():.5g} kg")
    # n = round(M / m): the masses agree to 1/(2n) (target: SEAGen's masses, equal to ~10⁻³)
    assert np.ptp(m_i) == 0.0 and m_i.mean() == pytest.approx(m_t.mean(), rel=1.0 / m_i.size + 1e-3)
    assert m_i.sum() == pytest.approx(2.0e22, rel=5e-3) and np.ptp(m_t) / m_t.mean() < 0.02
    # SEAGen alone for the impactor at the same count: a different particle mass
    mats = [load_material("basalt_sesame"), load_material("iron_sesame")]
    shape = {k: v for k, v in sim.scenario.bodies[1].shape.items() if k != "particle_mass"}
    alone = build_planet(shape, m_i.size, mats, "basalt_sesame", h_factor=1.3, seed=1).particles
    print(f"SEAGen alone: {alone.n} x {alone.m.mean():.5g} kg")
    assert abs(alone.m.mean() / m_t.mean() - 1) > 0.05
    # a name that is no body is refused
    path.write_text(IMPACT_TOML.format(match="moon"))
    with pytest.raises(ConfigError, match=r"bodies.1.shape.particle_mass.*moon"):
        Simulation.from_file(path)


def test_size_estimate_of_a_planet_given_its_particle_mass(tmp_path):
    """``taisph validate``'s size check before anything is built: n = M / m, or the named body's
    n_particles scaled by the mass ratio (no WoMa needed)."""
    from taisph.config.loader import load_scenario
    from taisph.run import estimate_size

    path = tmp_path / "impact.toml"
    path.write_text(IMPACT_TOML.format(match="target"))
    est = estimate_size(load_scenario(path))
    assert est.counts == [("bodies.0", 2000), ("bodies.1", 400)]   # 2000 x 2e22 / 1e23
    path.write_text(IMPACT_TOML.replace('particle_mass = "{match}"', "particle_mass = 1.0e20"))
    assert estimate_size(load_scenario(path)).counts[1] == ("bodies.1", 200)
