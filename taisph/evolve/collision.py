"""A collision measured from the N-body state, and the pair replaced by the outcome's remnants.

REBOUND (collision search ``"direct"``, resolve ``"halt"``) stops after the step in which two spheres
overlap while approaching (receding overlaps are not reported). :func:`colliding_pair` finds that pair
(the deepest overlap among the approaching ones); :func:`measure` turns it into the contract's collision
dict (SI units, heliocentric axes):

* the two-body relative motion is followed back to contact, r = R_t + R_p, with its invariants: the
  relative speed at contact from the energy, v_imp^2 = v^2 + 2 G M (1/R - 1/d), and the impact angle
  (0 = head-on) from the angular momentum h = |r x v|, sin(theta) = h / (R v_imp) — exact for the pair
  (the star's tidal term over the overlap is neglected); the direction of the line of centres at contact
  from the straight-line rewind of the current state (the overlap is a small part of a step);
* positions and velocities of the two bodies at contact: the pair's centre of mass now plus the contact
  geometry (line of centres e_r, relative velocity -v_imp cos(theta) e_r + v_imp sin(theta) e_t in the
  plane of r and v);
* v_esc = sqrt(2 G (M_t + M_p) / (R_t + R_p)); target = the more massive body.
* ``radius_factor`` f (``[evolve] radius_factor``, default 1): the N-body particles' radii are f times the
  bodies' — a numerical choice that multiplies the collision rate by f^2 (no gravitational focusing)
  down to f (strong focusing). The collision is then measured for the real bodies: the speed at the
  physical contact (from the energy, so it includes the fall from f R to R), and the impact angle as
  the same fraction of the cross-section, sin(theta) = b_f / (f R) at the search-sphere contact — so the
  angles keep the distribution of real impacts (dP = sin 2theta dtheta); the outcome models see the
  real radii.

:func:`replace_pair` removes the pair and adds the remnants at the centre of mass (position and
velocity now) plus their relative states; what is not integrated (debris) is returned for the budget,
carrying the centre-of-mass momentum of its mass. Remnants whose spheres overlap while approaching, or
that are mutually bound while overlapping, are merged before they are added (REBOUND would report them
at once, and a bound overlapping pair merges in every outcome model); receding unbound overlaps stay
(REBOUND does not report them and they separate).
"""

from __future__ import annotations

import math

import numpy as np
import rebound

from taisph.nbody.units import AU, M_SUN, V_UNIT, YR


def add_particle(sim: rebound.Simulation, name: str, **state: float) -> None:
    """``sim.add(**state)`` and name the particle with memory owned by the simulation (a name given to
    ``sim.add`` points into a buffer of a temporary Particle that Python frees)."""
    sim.add(**state)
    sim.particles[sim.N - 1].name = name


def index_of(sim: rebound.Simulation, name: str) -> int:
    """Index of the particle called ``name``."""
    for k in range(sim.N):
        if sim.particles[k].name == name:
            return k
    raise KeyError(name)


def colliding_pair(sim: rebound.Simulation) -> tuple[int, int] | None:
    """Indices (i < j) of the approaching overlapping pair with the deepest overlap, or None."""
    n = sim.N
    if n < 2:
        return None
    ps = sim.particles
    x = np.array([ps[k].xyz for k in range(n)])
    v = np.array([ps[k].vxyz for k in range(n)])
    r = np.array([ps[k].r for k in range(n)])
    dx = x[None, :, :] - x[:, None, :]
    dv = v[None, :, :] - v[:, None, :]
    d = np.linalg.norm(dx, axis=2)
    overlap = (r[None, :] + r[:, None]) - d
    approaching = (dx * dv).sum(axis=2) < 0
    mask = np.triu(np.ones((n, n), bool), 1) & (overlap > 0) & approaching
    if not mask.any():
        return None
    depth = np.where(mask, overlap / (r[None, :] + r[:, None]), -np.inf)
    i, j = np.unravel_index(int(np.argmax(depth)), depth.shape)
    return int(i), int(j)


def contact_state(dx: np.ndarray, dv: np.ndarray, r_sum: float, gm: float, radius_factor: float = 1.0) -> dict:
    """Relative state at contact of a two-body pair now at separation dx, velocity dv (any units, G M = gm).

    Returns v_imp (at the physical contact r_sum), angle_deg, the contact line of centres ``e_r`` (unit)
    and the relative velocity ``dv_c`` at contact (see module doc). With ``radius_factor`` f > 1 the
    N-body search spheres are f times the bodies: the angle is that of the search-sphere contact,
    sin(theta) = h / (f r_sum v_f) (the same fraction of the cross-section), the speed that of the
    physical contact."""
    dx, dv = np.asarray(dx, float), np.asarray(dv, float)
    d = float(np.linalg.norm(dx))
    v2 = float(dv @ dv)
    v_imp = math.sqrt(max(v2 + 2.0 * gm * (1.0 / r_sum - 1.0 / d), 0.0))
    r_search = radius_factor * r_sum
    v_f = math.sqrt(max(v2 + 2.0 * gm * (1.0 / r_search - 1.0 / d), 0.0))
    h = float(np.linalg.norm(np.cross(dx, dv)))
    sin_t = min(h / (r_search * v_f), 1.0) if v_f > 0 else 0.0
    # straight-line rewind to |dx + dv tau| = r_search (tau <= 0 for an overlap, >= 0 before contact)
    a, b, cc = v2, 2.0 * float(dx @ dv), d * d - r_search * r_search
    disc = b * b - 4 * a * cc
    if a > 0 and disc >= 0:
        tau = (-b - math.sqrt(disc)) / (2 * a)
        rc = dx + dv * tau
    else:
        rc = dx
    e_r = rc / np.linalg.norm(rc)
    perp = dv - (dv @ e_r) * e_r
    pn = float(np.linalg.norm(perp))
    e_t = perp / pn if pn > 0 else np.zeros(3)
    cos_t = math.sqrt(max(1.0 - sin_t * sin_t, 0.0))
    dv_c = v_imp * (-cos_t * e_r + sin_t * e_t)
    return {"v_imp": v_imp, "angle_deg": math.degrees(math.asin(sin_t)), "e_r": e_r, "dv_c": dv_c}


def measure(sim: rebound.Simulation, i: int, j: int, bodies: dict[str, dict], cid: str,
            radius_factor: float = 1.0) -> dict:
    """The contract's collision dict for particles i, j (``bodies``: name -> {water, core} in kg); the
    particles' radii are ``radius_factor`` times the bodies' (module doc)."""
    ps = sim.particles
    a, b = (i, j) if ps[i].m >= ps[j].m else (j, i)
    pt, pp = ps[a], ps[b]
    star = ps[0]
    mt, mp = pt.m, pp.m
    m = mt + mp
    x_com = (mt * np.array(pt.xyz) + mp * np.array(pp.xyz)) / m - np.array(star.xyz)
    v_com = (mt * np.array(pt.vxyz) + mp * np.array(pp.vxyz)) / m - np.array(star.vxyz)
    dx = np.array(pp.xyz) - np.array(pt.xyz)
    dv = np.array(pp.vxyz) - np.array(pt.vxyz)
    r_sum = (pt.r + pp.r) / radius_factor
    cs = contact_state(dx, dv, r_sum, sim.G * m, radius_factor)
    rel_x = {"t": -(mp / m) * r_sum * cs["e_r"], "p": (mt / m) * r_sum * cs["e_r"]}
    rel_v = {"t": -(mp / m) * cs["dv_c"], "p": (mt / m) * cs["dv_c"]}

    def body(p: rebound.Particle, key: str) -> dict:
        mass = p.m * M_SUN
        inv = bodies[p.name]
        return {"name": p.name, "mass": mass, "radius": p.r / radius_factor * AU,
                "water_fraction": inv["water"] / mass, "core_fraction": inv["core"] / mass,
                "water_mass": inv["water"], "core_mass": inv["core"],
                "x": ((x_com + rel_x[key]) * AU).tolist(), "v": ((v_com + rel_v[key]) * V_UNIT).tolist()}

    return {"id": cid, "time_yr": sim.t / YR, "target": body(pt, "t"), "projectile": body(pp, "p"),
            "v_imp": cs["v_imp"] * V_UNIT, "angle_deg": cs["angle_deg"],
            "v_esc": math.sqrt(2.0 * sim.G * m / r_sum) * V_UNIT}


def _merge_overlapping(remnants: list[dict], g: float) -> list[dict]:
    """Merge remnant pairs (SI) that overlap while approaching or while mutually bound (module doc)."""
    rem = [dict(r) for r in remnants]
    changed = True
    while changed and len(rem) > 1:
        changed = False
        for k in range(len(rem)):
            for q in range(k + 1, len(rem)):
                a, b = rem[k], rem[q]
                dx = np.subtract(b["x"], a["x"])
                dv = np.subtract(b["v"], a["v"])
                d = float(np.linalg.norm(dx))
                if d >= a["radius"] + b["radius"]:
                    continue
                bound = float(dv @ dv) * d < 2.0 * g * (a["mass"] + b["mass"])
                if float(dx @ dv) < 0 or bound:
                    m = a["mass"] + b["mass"]
                    rem[k] = {"mass": m,
                              "x": ((a["mass"] * np.asarray(a["x"]) + b["mass"] * np.asarray(b["x"])) / m).tolist(),
                              "v": ((a["mass"] * np.asarray(a["v"]) + b["mass"] * np.asarray(b["v"])) / m).tolist(),
                              "water_mass": a["water_mass"] + b["water_mass"],
                              "core_mass": a.get("core_mass", 0.0) + b.get("core_mass", 0.0),
                              "radius": (a["radius"] ** 3 + b["radius"] ** 3) ** (1.0 / 3.0)}
                    del rem[q]
                    changed = True
                    break
            if changed:
                break
    rem.sort(key=lambda r: -r["mass"])
    return rem


def replace_pair(sim: rebound.Simulation, collision: dict, outcome: dict, bodies: dict[str, dict],
                 g_si: float, radius_factor: float = 1.0) -> dict:
    """Replace the collision's pair in ``sim`` by the outcome's remnants; update ``bodies`` (name ->
    {water, core, kind}). Returns {names, debris: {mass, water, core, momentum}, merged_remnants}."""
    t, p = collision["target"], collision["projectile"]
    ps = sim.particles
    pt, pp = ps[index_of(sim, t["name"])], ps[index_of(sim, p["name"])]
    m = pt.m + pp.m
    x_com = (pt.m * np.array(pt.xyz) + pp.m * np.array(pp.xyz)) / m
    v_com = (pt.m * np.array(pt.vxyz) + pp.m * np.array(pp.vxyz)) / m
    remnants = _merge_overlapping(outcome["remnants"], g_si)
    kind = bodies[t["name"]].get("kind", "embryo")
    for name in (t["name"], p["name"]):
        sim.remove(index_of(sim, name))
        bodies.pop(name)
    names = []
    for k, r in enumerate(remnants):
        name = t["name"] if k == 0 else (p["name"] if k == 1 else f"{t['name']}.{collision['id']}.{k}")
        add_particle(sim, name, m=r["mass"] / M_SUN, r=radius_factor * r["radius"] / AU,
                x=x_com[0] + r["x"][0] / AU, y=x_com[1] + r["x"][1] / AU, z=x_com[2] + r["x"][2] / AU,
                vx=v_com[0] + r["v"][0] / V_UNIT, vy=v_com[1] + r["v"][1] / V_UNIT,
                vz=v_com[2] + r["v"][2] / V_UNIT)
        bodies[name] = {"water": r["water_mass"], "core": r.get("core_mass", 0.0), "kind": kind}
        names.append(name)
    m_rem = sum(r["mass"] for r in remnants)
    m_deb = t["mass"] + p["mass"] - m_rem
    w_deb = t["water_mass"] + p["water_mass"] - sum(r["water_mass"] for r in remnants)
    c_deb = t["core_mass"] + p["core_mass"] - sum(r.get("core_mass", 0.0) for r in remnants)
    # the debris moves with the centre of mass, plus whatever momentum the remnants do not carry in the
    # pair's frame (an SPH outcome's debris has its own centre-of-mass velocity): total momentum exact
    p_rem = sum((r["mass"] * np.asarray(r["v"], float) for r in remnants), np.zeros(3))
    p_deb = (t["mass"] + p["mass"] - m_rem) * v_com * V_UNIT - p_rem
    return {"names": names, "merged_remnants": len(outcome["remnants"]) - len(remnants),
            "debris": {"mass": m_deb, "water": w_deb, "core": c_deb, "momentum": p_deb.tolist()}}
