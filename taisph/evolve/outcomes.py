"""Collision outcome models of the loop without SPH: perfect merging and the Leinhardt & Stewart scaling law.

Both take the contract's collision dict (SI, heliocentric axes; :mod:`taisph.evolve.collision`) and
return the contract's outcome dict: remnants relative to the pair's centre of mass, sorted by mass, and a
debris budget. Conservation (to round-off): sum of remnant masses + debris_mass = m_t + m_p, the same for
water and core mass; sum m x = sum m v = 0 over the remnants (the debris sits at the centre of mass at
rest in that frame, so it carries no momentum there).

**merge** — perfect merging: one body with all the mass, water and core at the centre of mass.

**scaling** — Leinhardt & Stewart (2012, ApJ 745, 79; "LS12"), with their gravity-regime parameters
c* = 1.9 and mu_bar = 0.36 ("hydrodynamic planets"), rho_1 = 1000 kg/m^3:

* Q_R = mu V^2 / (2 M_tot), mu = M_t M_p / M_tot (eq. 1); R_C1 = (3 M_tot / (4 pi rho_1))^(1/3);
* Q*_RD,gamma=1 = c* (4/5) pi rho_1 G R_C1^2 (eq. 28);
  Q*_RD = Q*_RD,gamma=1 [(gamma + 1)^2 / (4 gamma)]^(2/(3 mu_bar) - 1), gamma = M_p / M_t (eq. 23);
* oblique impacts (b = sin theta): interacting length l = (R_t + R_p)(1 - b), interacting fraction of the
  projectile alpha = (3 R_p l^2 - l^3) / (4 R_p^3) for l < 2 R_p, else 1 (eq. 11);
  mu_alpha = alpha M_p M_t / (alpha M_p + M_t); Q*'_RD = Q*_RD (mu / mu_alpha)^(2 - 3 mu_bar / 2) (eq. 15);
* largest remnant: M_lr = (1 - Q_R / (2 Q*'_RD)) M_tot (the universal law, eq. 5) for Q_R < 1.8 Q*'_RD,
  M_lr = 0.1 M_tot (Q_R / (1.8 Q*'_RD))^(-3/2) beyond (super-catastrophic, eq. 44);
* erosion of the target begins where M_lr = M_t: Q_R,erosion = 2 Q*'_RD (1 - M_t / M_tot);
* grazing when b > b_crit = R_t / (R_t + R_p): below Q_R,erosion it is a hit-and-run (the target
  keeps its mass, M_lr = M_t) unless V < V_cr of Kokubo & Genda (2010, ApJ 714, L21) eq. 3,
  V_cr / V_esc = 2.43 Gamma^2 Theta^(5/2) - 0.0408 Gamma + 1.86 Theta^(5/2) + 1.08,
  Gamma = (M_t - M_p) / M_tot, Theta = 1 - b: graze-and-merge (LS12 sect. 4.3);
* V <= V_esc (mutual escape speed): merging.
* second remnant: in the hit-and-run regime the projectile's fate is the "reverse impact" (LS12 sect.
  4.3): the projectile as target, hit head-on by the interacting part of the target (alpha for the
  target's radius), the same law; otherwise, with the debris' cumulative size distribution
  N(> D) ~ D^-beta, beta = 2.85 (LS12 sect. 4.5, eq. 37 with one largest and one second remnant),
  M_slr = (3 - beta) / beta (M_tot - M_lr).
* remnants lighter than ``min_remnant_fraction`` M_tot join the debris (not integrated).

**Water partition** (our rule, the "onion peel", stated as a bound): bodies are layered core / rock
mantle / water shell (water outermost). Mass leaving the remnants (the debris, and in a hit-and-run
what the projectile loses) is taken from the outermost layers first — water, then mantle rock, then core
— of the material it comes from (both bodies pooled in the accretion/erosion regimes; the projectile
alone in a hit-and-run); the rest is shared by the remnants in proportion to their masses. Impact
simulations of layered bodies find that collisions strip the outer (ice/mantle) layers preferentially
(Marcus et al. 2010, ApJ 719, L45, for icy bodies; Carter et al. 2015 for mantles): peeling the
outermost layer first is the limit of that finding, so this rule gives an UPPER bound on the water lost
per collision (the opposite bound, debris of the mean composition, loses the least); SPH (``sph``
outcome) measures it.

**Placement** (our rule, so that remnants never re-collide at once): a single remnant sits at the centre
of mass at rest. Two remnants are placed on the line of the relative velocity at contact, their
centres 1.05 (R_1 + R_2) apart (no overlap), the pair's centre of mass fixed, receding along the
relative velocity with a speed that makes them mutually unbound: in a hit-and-run the relative orbital
energy of the pair at contact is kept (v^2 = V^2 - 2 G M/(R_t + R_p) + 2 G M'/d), otherwise 1.05 times
the mutual escape speed at separation d (the second remnant of LS12 escapes the largest). Radii from
the pair's mean density (volume of the pair / its mass).
"""

from __future__ import annotations

import math

import numpy as np

from taisph.nbody.units import G_SI

RHO_1 = 1000.0  # kg/m^3, LS12's normalising density
C_STAR = 1.9  # LS12, gravity regime ("hydrodynamic planets")
MU_BAR = 0.36  # LS12, velocity exponent of the gravity regime
ETA_SUPERCAT = -1.5  # LS12 eq. 44
SUPERCAT_RATIO = 1.8  # Q_R / Q*'_RD where the super-catastrophic regime begins (LS12)
BETA_SFD = 2.85  # LS12, exponent of the cumulative size distribution of the debris
SEPARATION_FACTOR = 1.05  # remnants start 1.05 (R1 + R2) apart
ESCAPE_FACTOR = 1.05  # second remnants of disruptive collisions recede at 1.05 v_esc(d)
MERGE_REGIMES = ("merging", "graze-and-merge")


def q_rd_star_equal(m_tot: float) -> float:
    """Q*_RD for equal masses, head-on (LS12 eq. 28): c* 4/5 pi rho_1 G R_C1^2 (J/kg)."""
    r_c1 = (3.0 * m_tot / (4.0 * math.pi * RHO_1)) ** (1.0 / 3.0)
    return C_STAR * 0.8 * math.pi * RHO_1 * G_SI * r_c1**2


def q_rd_star(m_t: float, m_p: float) -> float:
    """Q*_RD for mass ratio gamma = m_p / m_t, head-on (LS12 eq. 23)."""
    gamma = m_p / m_t
    return q_rd_star_equal(m_t + m_p) * ((gamma + 1.0) ** 2 / (4.0 * gamma)) ** (2.0 / (3.0 * MU_BAR) - 1.0)


def interacting_fraction(r_body: float, length: float) -> float:
    """Fraction of a sphere of radius r_body within depth ``length`` (LS12 eq. 11; 1 if l >= 2 r)."""
    if length >= 2.0 * r_body:
        return 1.0
    length = max(length, 0.0)
    return (3.0 * r_body * length**2 - length**3) / (4.0 * r_body**3)


def q_rd_star_oblique(m_t: float, m_p: float, r_t: float, r_p: float, b: float) -> float:
    """Q*'_RD of LS12 eq. 15: the head-on value corrected by (mu / mu_alpha)^(2 - 3 mu_bar / 2)."""
    alpha = interacting_fraction(r_p, (r_t + r_p) * (1.0 - b))
    mu = m_t * m_p / (m_t + m_p)
    mu_alpha = alpha * m_p * m_t / (alpha * m_p + m_t)
    return q_rd_star(m_t, m_p) * (mu / mu_alpha) ** (2.0 - 1.5 * MU_BAR)


def largest_remnant(m_tot: float, q_r: float, q_rd_prime: float) -> float:
    """M_lr: universal law (LS12 eq. 5) below 1.8 Q*'_RD, super-catastrophic law (eq. 44) above."""
    ratio = q_r / q_rd_prime
    if ratio < SUPERCAT_RATIO:
        return m_tot * (1.0 - 0.5 * ratio)
    return m_tot * 0.1 / SUPERCAT_RATIO**ETA_SUPERCAT * ratio**ETA_SUPERCAT


def v_graze_merge(m_t: float, m_p: float, v_esc: float, b: float) -> float:
    """Critical speed of Kokubo & Genda (2010, eq. 3) between graze-and-merge and hit-and-run."""
    gam = (m_t - m_p) / (m_t + m_p)
    th = (1.0 - b) ** 2.5
    return v_esc * (2.43 * gam**2 * th - 0.0408 * gam + 1.86 * th + 1.08)


def scaling_masses(c: dict) -> dict:
    """Regime and remnant masses of LS12 for the collision dict ``c`` (see module doc)."""
    t, p = c["target"], c["projectile"]
    m_t, m_p, r_t, r_p = t["mass"], p["mass"], t["radius"], p["radius"]
    m_tot = m_t + m_p
    v, v_esc = c["v_imp"], c["v_esc"]
    b = math.sin(math.radians(c["angle_deg"]))
    mu = m_t * m_p / m_tot
    q_r = 0.5 * mu * v**2 / m_tot
    q_prime = q_rd_star_oblique(m_t, m_p, r_t, r_p, b)
    q_erosion = 2.0 * q_prime * (1.0 - m_t / m_tot)
    b_crit = r_t / (r_t + r_p)
    out = {"Q_R": q_r, "Q_RD_prime": q_prime, "Q_R_erosion": q_erosion, "b": b, "b_crit": b_crit}
    if v <= v_esc:
        return {**out, "regime": "merging", "m_lr": m_tot, "m_slr": 0.0, "hit_and_run": False}
    if b > b_crit and v < v_graze_merge(m_t, m_p, v_esc, b):
        return {**out, "regime": "graze-and-merge", "m_lr": m_tot, "m_slr": 0.0, "hit_and_run": False}
    if b > b_crit and q_r < q_erosion:
        # the reverse impact: the projectile hit head-on by the interacting part of the target
        m_int = interacting_fraction(r_t, (r_t + r_p) * (1.0 - b)) * m_t
        m_tot_r = m_p + m_int
        q_r_rev = 0.5 * (m_p * m_int / m_tot_r) * v**2 / m_tot_r
        q_star_rev = q_rd_star(m_p, m_int)
        if q_r_rev < 2.0 * q_star_rev * (1.0 - m_p / m_tot_r):
            m_slr = m_p
        else:
            m_slr = min(m_p, largest_remnant(m_tot_r, q_r_rev, q_star_rev))
        return {**out, "regime": "hit-and-run", "m_lr": m_t, "m_slr": m_slr, "hit_and_run": True,
                "Q_R_reverse": q_r_rev, "Q_RD_reverse": q_star_rev}
    m_lr = largest_remnant(m_tot, q_r, q_prime)
    if q_r < q_erosion:
        regime = "partial accretion"
    elif q_r < SUPERCAT_RATIO * q_prime:
        regime = "partial erosion"
    else:
        regime = "super-catastrophic"
    m_slr = min((3.0 - BETA_SFD) / BETA_SFD * (m_tot - m_lr), m_lr)
    return {**out, "regime": regime, "m_lr": m_lr, "m_slr": m_slr, "hit_and_run": False}


def _layers(body: dict) -> np.ndarray:
    """[water, mantle rock, core] masses (kg) of a body of the collision dict."""
    m = body["mass"]
    w = body["water_fraction"] * m
    core = body["core_fraction"] * m
    return np.array([w, max(m - w - core, 0.0), core])


def peel(layers: np.ndarray, mass_out: float) -> tuple[np.ndarray, np.ndarray]:
    """Take ``mass_out`` from [water, mantle, core] outermost first: (what stays, what leaves)."""
    left = np.array(layers, dtype=np.float64)
    gone = np.zeros(3)
    rest = max(mass_out, 0.0)
    for k in range(3):
        take = min(left[k], rest)
        left[k] -= take
        gone[k] += take
        rest -= take
    return left, gone


def _relative_geometry(c: dict) -> tuple[np.ndarray, float]:
    """Unit vector of the relative velocity at contact (projectile - target) and its speed."""
    dv = np.asarray(c["projectile"]["v"], float) - np.asarray(c["target"]["v"], float)
    speed = float(np.linalg.norm(dv))
    if speed == 0.0:
        dx = np.asarray(c["projectile"]["x"], float) - np.asarray(c["target"]["x"], float)
        return dx / np.linalg.norm(dx), 0.0
    return dv / speed, speed


def _remnant(mass: float, layers: np.ndarray, radius: float, x: np.ndarray, v: np.ndarray) -> dict:
    return {"mass": float(mass), "x": [float(a) for a in x], "v": [float(a) for a in v],
            "water_mass": float(layers[0]), "core_mass": float(layers[2]), "radius": float(radius)}


def _mean_density(c: dict) -> float:
    t, p = c["target"], c["projectile"]
    volume = 4.0 / 3.0 * math.pi * (t["radius"] ** 3 + p["radius"] ** 3)
    return (t["mass"] + p["mass"]) / volume


def _radius(mass: float, density: float) -> float:
    return (3.0 * mass / (4.0 * math.pi * density)) ** (1.0 / 3.0)


def merge_outcome(c: dict) -> dict:
    """Perfect merging: one remnant at the centre of mass with everything."""
    lt, lp = _layers(c["target"]), _layers(c["projectile"])
    m = c["target"]["mass"] + c["projectile"]["mass"]
    layers = lt + lp
    layers[1] = m - layers[0] - layers[2]  # mass exactly conserved
    r = _radius(m, _mean_density(c))
    return {"model": "merge", "regime": "merging", "remnants": [_remnant(m, layers, r, np.zeros(3), np.zeros(3))],
            "debris_mass": 0.0, "debris_water": 0.0, "debris_core": 0.0, "run_dir": None, "particles": 0,
            "wall_s": 0.0}


def _two_remnants(c: dict, m1: float, m2: float, l1: np.ndarray, l2: np.ndarray, density: float,
                  hit_and_run: bool) -> list[dict]:
    """Two remnants on the relative-velocity line, receding, mutually unbound (module doc)."""
    u, speed = _relative_geometry(c)
    r1, r2 = _radius(m1, density), _radius(m2, density)
    d = SEPARATION_FACTOR * (r1 + r2)
    m = m1 + m2
    if hit_and_run:
        m_pair = c["target"]["mass"] + c["projectile"]["mass"]
        r_contact = c["target"]["radius"] + c["projectile"]["radius"]
        v2 = speed**2 - 2.0 * G_SI * m_pair / r_contact + 2.0 * G_SI * m / d
        v_out = math.sqrt(max(v2, (ESCAPE_FACTOR**2) * 2.0 * G_SI * m / d))
    else:
        v_out = ESCAPE_FACTOR * math.sqrt(2.0 * G_SI * m / d)
    x1, x2 = -(m2 / m) * d * u, (m1 / m) * d * u
    v1, v2_ = -(m2 / m) * v_out * u, (m1 / m) * v_out * u
    return [_remnant(m1, l1, r1, x1, v1), _remnant(m2, l2, r2, x2, v2_)]


def scaling_outcome(c: dict, min_remnant_fraction: float = 1.0e-3) -> dict:
    """LS12 largest and second remnant, debris, onion-peel water partition, placement (module doc)."""
    s = scaling_masses(c)
    t, p = c["target"], c["projectile"]
    m_tot = t["mass"] + p["mass"]
    if s["regime"] in MERGE_REGIMES:
        out = merge_outcome(c)
        out.update(model="scaling", regime=s["regime"], scaling=s)
        return out
    lt, lp = _layers(t), _layers(p)
    lt[1] = t["mass"] - lt[0] - lt[2]
    lp[1] = p["mass"] - lp[0] - lp[2]
    density = _mean_density(c)
    m_min = min_remnant_fraction * m_tot
    if s["hit_and_run"]:
        m1, m2 = t["mass"], s["m_slr"]
        l2, gone = peel(lp, p["mass"] - m2)
        l2[1] = m2 - l2[0] - l2[2]
        l1 = lt
        if m2 < m_min:  # the projectile is shattered into debris
            gone, m2 = gone + l2, 0.0
    else:
        m1, m2 = s["m_lr"], s["m_slr"]
        if m2 < m_min:
            m2 = 0.0
        if m1 < m_min:
            m1 = 0.0
        kept, gone = peel(lt + lp, m_tot - m1 - m2)
        share = m1 / (m1 + m2) if m1 + m2 > 0 else 1.0
        l1, l2 = kept * share, kept - kept * share
    if m1 > 0 and m2 > 0:
        remnants = _two_remnants(c, m1, m2, l1, l2, density, s["hit_and_run"])
    elif m1 > 0:
        remnants = [_remnant(m1, l1, _radius(m1, density), np.zeros(3), np.zeros(3))]
    else:
        remnants = []
    remnants.sort(key=lambda r: -r["mass"])
    debris_mass = m_tot - sum(r["mass"] for r in remnants)
    return {"model": "scaling", "regime": s["regime"], "remnants": remnants,
            "debris_mass": float(debris_mass), "debris_water": float(t["water_fraction"] * t["mass"]
                                                                   + p["water_fraction"] * p["mass"]
                                                                   - sum(r["water_mass"] for r in remnants)),
            "debris_core": float(gone[2]), "run_dir": None, "particles": 0, "wall_s": 0.0, "scaling": s}


def resolve_local(model: str, c: dict, min_remnant_fraction: float = 1.0e-3) -> dict:
    """The outcome of ``merge`` or ``scaling`` (the ``sph`` outcome runs on the engine)."""
    if model == "merge":
        return merge_outcome(c)
    if model == "scaling":
        return scaling_outcome(c, min_remnant_fraction)
    raise ValueError(f"no local outcome model {model!r}")
