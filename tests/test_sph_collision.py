"""The sph outcome of the collision loop (taisph.parallel.sph_collision): the generated scenario reproduces the
measured collision, and the outcome conserves mass, water, core and momentum and is rotated back onto the
heliocentric axes.

Tolerances. Masses: the layered bodies get the mass rho V of their exact layer volumes (taisph.setup.bodies),
so body, water and core masses equal the collision's to round-off (1e-12). Contact speed and angle: the
impact set-up places the bodies' centres of mass exactly on the two-body orbit (a lattice does not move its
centre of mass), so the point-mass orbit integrated here from the set-up (rtol 1e-11) reaches contact with
the asked speed and angle to 1e-7 — the lattice enters only through the particles' spread about the
centre of mass, which point-mass gravity of a sphere does not see. Conservation in the outcome: sums of the
same particles in other groupings, round-off (1e-12 of the total; momenta of Σ m|v|).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from taisph.config import load_scenario
from taisph.errors import ConfigError
from taisph.parallel.sph_collision import (
    G_SI,
    collision_scenario,
    contact_state,
    frame_rotation,
    resolve_sph,
    scenario_hash,
    strength_on,
)
from taisph.setup.scene import build_scene
from taisph.simulation import scenario_materials

M_T, M_P = 9.5e20, 3.0e20
R_T, R_P = 500e3, 350e3   # N-body radii (the SPH radii follow from the composition)
ROT = np.array([[0.0, -0.6, 0.8], [0.0, 0.8, 0.6], [-1.0, 0.0, 0.0]])   # some heliocentric orientation


def _collision(angle_deg: float, v_over_vesc: float = 2.0) -> dict:
    """A collision as evolve measures it: heliocentric axes ROT, contact at distance R_T + R_P."""
    v_esc = math.sqrt(2 * G_SI * (M_T + M_P) / (R_T + R_P))
    v = v_over_vesc * v_esc
    th = math.radians(angle_deg)
    d = ROT @ ((R_T + R_P) * np.array([math.cos(th), math.sin(th), 0.0]))   # x_p - x_t
    u = ROT @ np.array([-v, 0.0, 0.0])                                       # v_p - v_t
    m = M_T + M_P
    x0, v0 = np.array([1.5e11, 2.0e10, 1.0e9]), np.array([-3.0e3, 2.9e4, 1.0e2])   # the pair's orbit
    body = lambda name, mass, r, wf, cf, x, vv: {  # noqa: E731
        "name": name, "mass": mass, "radius": r, "water_fraction": wf, "core_fraction": cf,
        "x": list(x0 + x), "v": list(v0 + vv)}
    return {"id": f"t-{angle_deg:g}", "time_yr": 1.0,
            "target": body("T", M_T, R_T, 0.1, 0.25, -(M_P / m) * d, -(M_P / m) * u),
            "projectile": body("P", M_P, R_P, 0.3, 0.0, (M_T / m) * d, (M_T / m) * u),
            "v_imp": v, "angle_deg": angle_deg, "v_esc": v_esc}


def _contact_by_integration(scene, r_contact: float):
    """Integrate the two body centres of mass as point masses until |x_p - x_t| = r_contact."""
    com = []
    for b in (0, 1):
        sel = scene.body == b
        m = scene.m[sel]
        com.append((m.sum(), (m[:, None] * scene.x[sel]).sum(0) / m.sum(), (m[:, None] * scene.v[sel]).sum(0) / m.sum()))
    (mt, xt, vt), (mp, xp, vp) = com
    mu = G_SI * (mt + mp)

    def rhs(_, y):
        d = y[:3]
        return np.concatenate([y[3:], -mu * d / np.linalg.norm(d) ** 3])

    event = lambda _, y: np.linalg.norm(y[:3]) - r_contact  # noqa: E731
    event.terminal = True
    sol = solve_ivp(rhs, (0.0, 1e6), np.concatenate([xp - xt, vp - vt]), events=event, rtol=1e-11, atol=1e-6)
    y = sol.y_events[0][0]
    return y[:3], y[3:]


@pytest.mark.parametrize("angle", [0.0, 60.0])
def test_generated_scenario_reproduces_the_collision(tmp_path, angle):
    c = _collision(angle)
    text, der = collision_scenario(c, {"n_particles": 400})
    path = tmp_path / "s.toml"
    path.write_text(text)
    cfg = load_scenario(path)
    mats = scenario_materials(cfg, str(path))
    scene = build_scene(cfg, mats, str(path))
    water = np.array([m.is_water for m in mats])
    iron = np.array([m.name == "iron" for m in mats])
    for b, key in ((0, "target"), (1, "projectile")):   # bodies are listed target first
        sel = scene.body == b
        m = scene.m[sel]
        mat = scene.material[sel]
        body = c[key]
        assert m.sum() == pytest.approx(body["mass"], rel=1e-12)
        assert m[water[mat]].sum() == pytest.approx(body["water_fraction"] * body["mass"], rel=1e-12)
        assert m[iron[mat]].sum() == pytest.approx(body["core_fraction"] * body["mass"], rel=1e-12, abs=1e-30)
    r_contact = der["r_target"] + der["r_projectile"]
    d, u = _contact_by_integration(scene, r_contact)
    assert np.linalg.norm(u) == pytest.approx(c["v_imp"], rel=1e-7)
    cos_angle = -(d @ u) / (np.linalg.norm(d) * np.linalg.norm(u))
    assert math.degrees(math.acos(min(1.0, cos_angle))) == pytest.approx(angle, abs=1e-5)
    # the analytic contact point used for the frame rotation is the integrated one
    d_a, u_a = contact_state(M_P, M_T, der["r_projectile"], der["r_target"], c["v_imp"], angle,
                             der["separation"], G_SI)
    np.testing.assert_allclose(d_a, d, rtol=0, atol=1e-7 * r_contact)
    np.testing.assert_allclose(u_a, u, rtol=0, atol=1e-7 * c["v_imp"])
    # the rotation maps the set-up's contact geometry onto the heliocentric one
    rot = frame_rotation(d_a, u_a, np.subtract(c["projectile"]["x"], c["target"]["x"]),
                         np.subtract(c["projectile"]["v"], c["target"]["v"]))
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-12)
    u_h = np.subtract(c["projectile"]["v"], c["target"]["v"])
    np.testing.assert_allclose(rot @ u_a, u_h, rtol=0, atol=1e-9 * c["v_imp"])
    # identical inputs, identical file name; another speed, another
    assert scenario_hash(collision_scenario(c, {"n_particles": 400})[0]) == scenario_hash(text)
    assert scenario_hash(collision_scenario(_collision(angle, 2.1), {"n_particles": 400})[0]) != scenario_hash(text)


@pytest.mark.parametrize("angle", [0.0, 60.0])
def test_outcome_conserves_and_is_in_heliocentric_axes(tmp_path, angle):
    c = _collision(angle)
    settings = {"n_particles": 150, "end_time_factor": 0.15}
    out = resolve_sph(c, tmp_path, settings)
    assert out["model"] == "sph" and out["complete"] and out["state"] == "ran"
    rem = out["remnants"]
    assert rem and [r["mass"] for r in rem] == sorted((r["mass"] for r in rem), reverse=True)
    m_tot = M_T + M_P
    w_tot = 0.1 * M_T + 0.3 * M_P
    core_tot = 0.25 * M_T
    assert sum(r["mass"] for r in rem) + out["debris_mass"] == pytest.approx(m_tot, rel=1e-12)
    assert sum(r["water_mass"] for r in rem) + out["debris_water"] == pytest.approx(w_tot, rel=1e-12)
    assert sum(r["core_mass"] for r in rem) + out["debris_core"] == pytest.approx(core_tot, rel=1e-12)
    mx = sum(r["mass"] * np.array(r["x"]) for r in rem) + out["debris_mass"] * np.array(out["debris_x"])
    mv = sum(r["mass"] * np.array(r["v"]) for r in rem) + out["debris_mass"] * np.array(out["debris_v"])
    scale_x = sum(r["mass"] * np.linalg.norm(r["x"]) for r in rem) + m_tot * out["r_target"]
    scale_v = m_tot * c["v_imp"]
    assert np.linalg.norm(mx) < 1e-12 * scale_x
    assert np.linalg.norm(mv) < 1e-12 * scale_v
    # the orbital angular momentum of the pair comes back along the heliocentric one (SPH conserves it to
    # ~1e-7 over this run; the magnitude uses the SPH radii, the direction must be the heliocentric one)
    if angle > 0:
        L = sum(r["mass"] * np.cross(r["x"], r["v"]) + np.array(r["spin"]) for r in rem)
        L = L + out["debris_mass"] * np.cross(out["debris_x"], out["debris_v"])
        d_h = np.subtract(c["projectile"]["x"], c["target"]["x"])
        u_h = np.subtract(c["projectile"]["v"], c["target"]["v"])
        L_h = np.cross(d_h, u_h)
        cos_ = L @ L_h / (np.linalg.norm(L) * np.linalg.norm(L_h))
        assert cos_ > 1 - 1e-6
        mu = M_T * M_P / m_tot
        L_sph = mu * (out["r_target"] + out["r_projectile"]) * c["v_imp"] * math.sin(math.radians(angle))
        assert np.linalg.norm(L) == pytest.approx(L_sph, rel=1e-4)
    # identical inputs: the finished run is reused and gives the same outcome
    again = resolve_sph(c, tmp_path, settings)
    assert again["state"] == "reused" and again["run_dir"] == out["run_dir"]
    assert again["remnants"] == out["remnants"]


def test_strength_rule_and_bad_settings():
    # P_c = 3 G M^2 / (8 pi R^4) against 10 x the tensile strength of the outer material
    assert strength_on(2700 * 4 / 3 * math.pi * 1e4**3, 1e4, "basalt")          # 10 km rock: ~0.1 MPa
    assert not strength_on(2700 * 4 / 3 * math.pi * 1e6**3, 1e6, "basalt")      # 1000 km rock: ~1 GPa
    c = _collision(30.0)
    for bad in ({"n_particles": 0}, {"relax": "maybe"}, {"strength": "maybe"}, {"spacing": 3.0},
                {"scheme": "euler"}, {"direct_gravity_max": 0}, {"direct_gravity_max": 2.5}):
        with pytest.raises(ConfigError):
            collision_scenario(c, bad)
    c["projectile"]["water_fraction"] = 0.9
    c["projectile"]["core_fraction"] = 0.2
    with pytest.raises(ConfigError, match="projectile.water_fraction"):
        collision_scenario(c, {})


def _scheme_and_gravity(text: str, tmp_path) -> tuple[str, str]:
    path = tmp_path / "g.toml"
    path.write_text(text)
    cfg = load_scenario(path)
    return cfg.integrator.scheme, cfg.gravity.method


def test_scheme_and_gravity_method_rules(tmp_path):
    """scheme "auto": the leapfrog for strengthless bodies, rk2_adaptive with strength (or as asked);
    direct gravity up to direct_gravity_max particles (the volume estimate), the tree above."""
    c = _collision(30.0)
    text, der = collision_scenario(c, {"n_particles": 1000})
    assert not der["strength"] and der["scheme"] == "leapfrog"
    assert _scheme_and_gravity(text, tmp_path) == ("leapfrog", "direct")
    text, _ = collision_scenario(c, {"n_particles": 1000, "direct_gravity_max": 600})
    assert _scheme_and_gravity(text, tmp_path) == ("leapfrog", "tree")
    text, _ = collision_scenario(c, {"n_particles": 3000})
    assert _scheme_and_gravity(text, tmp_path) == ("leapfrog", "tree")
    text, _ = collision_scenario(c, {"n_particles": 1000, "scheme": "rk2_adaptive"})
    assert _scheme_and_gravity(text, tmp_path) == ("rk2_adaptive", "direct")
    small = _collision(30.0)
    for key, r in (("target", 10e3), ("projectile", 5e3)):
        small[key].update(mass=2700.0 * 4.0 / 3.0 * math.pi * r**3, water_fraction=0.0, core_fraction=0.0)
    text, der = collision_scenario(small, {"n_particles": 1000})
    assert der["strength"] and _scheme_and_gravity(text, tmp_path) == ("rk2_adaptive", "direct")
    text, _ = collision_scenario(small, {"n_particles": 1000, "scheme": "leapfrog"})
    assert _scheme_and_gravity(text, tmp_path)[0] == "leapfrog"


def test_small_bodies_get_strength_and_flaws(tmp_path):
    """10 km rocky bodies: P_c ~ 0.1 MPa << 10 x 10 MPa, so strength, fracture and Weibull flaws are on."""
    c = _collision(30.0)
    for key, r in (("target", 10e3), ("projectile", 5e3)):
        c[key].update(mass=2700.0 * 4.0 / 3.0 * math.pi * r**3, water_fraction=0.0, core_fraction=0.0)
    text, der = collision_scenario(c, {"n_particles": 300})
    assert der["strength"]
    path = tmp_path / "s.toml"
    path.write_text(text)
    cfg = load_scenario(path)
    mats = scenario_materials(cfg, str(path))
    assert [m.name for m in mats] == ["basalt"] and mats[0].has_strength
    scene = build_scene(cfg, mats, str(path))
    assert scene.flaw_thresholds is not None and (scene.extra["n_flaws"] > 0).all()
    assert scene.m.sum() == pytest.approx(c["target"]["mass"] + c["projectile"]["mass"], rel=1e-12)


def test_relaxed_bodies_in_the_generated_scenario(tmp_path):
    """settings.relax = true: both bodies on their layered hydrostatic profiles and [relax] per_body; the
    masses and the centres of mass of the set-up (so the impact) are unchanged by the profile."""
    c = _collision(30.0)
    plain, _ = collision_scenario(c, {"n_particles": 150})
    text, der = collision_scenario(c, {"n_particles": 150, "relax": True})
    assert scenario_hash(text) != scenario_hash(plain)
    cfgs = []
    for name, t in (("plain", plain), ("relaxed", text)):
        path = tmp_path / f"{name}.toml"
        path.write_text(t)
        cfgs.append((load_scenario(path), path))
    cfg, path = cfgs[1]
    assert cfg.relax.per_body and all(b.hydrostatic for b in cfg.bodies)
    assert cfg.relax.damping == 0.01   # strengthless bodies: the fluid damping
    scenes = [build_scene(k, scenario_materials(k, str(p)), str(p)) for k, p in cfgs]
    for b in (0, 1):
        sel = [sc.body == b for sc in scenes]
        m = [sc.m[s_] for sc, s_ in zip(scenes, sel, strict=True)]
        assert m[1].sum() == pytest.approx(m[0].sum(), rel=1e-12)
        com = [(mm[:, None] * sc.x[s_]).sum(0) / mm.sum() for mm, sc, s_ in zip(m, scenes, sel, strict=True)]
        np.testing.assert_allclose(com[1], com[0], rtol=0, atol=1e-9 * der["r_target"])
        rho = scenes[1].rho[sel[1]]
        assert rho.max() > rho.min() * 1.001     # compressed towards the centre, not uniform
