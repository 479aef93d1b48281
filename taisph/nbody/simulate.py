"""REBOUND integration of a handed-off system, with water bookkeeping through mergers.

Units: G = 1, au, M_sun, T_UNIT (:mod:`taisph.nbody.units`); water in kg, in a Python dict keyed by the
particle's ``name`` (REBOUND 4+ replaced the integer ``hash`` by names, the permanent identifier of a
particle).

* Integrator: IAS15 (default, adaptive) or MERCURIUS (hybrid symplectic, fixed dt, default 1/20 of the
  shortest initial orbital period). Collision search ``"direct"`` (default; overlapping, approaching
  pairs at the end of a step) or, with IAS15 only, ``"line"`` (also checks the straight path within a
  step); REBOUND's MERCURIUS works with ``"direct"`` only.
* Collisions: a Python resolver merges an overlapping *approaching* pair (perfectly inelastic; pairs
  that overlap while receding, such as fragments right after the impact, are left to separate; REBOUND's
  collision search itself reports any overlap; and unbound pairs that overlap at the start, such as
  fragments sized as spheres of their volume flying apart, do not merge with each other before they have
  separated, checked at every sample): mass adds, the merged body sits
  at the pair's centre of mass with the centre-of-mass velocity (mass and momentum conserved exactly),
  radius from the summed volumes r = (r1^3 + r2^3)^(1/3), water adds. The survivor is the particle with
  the lower index, so the star (index 0) survives a collision with it and keeps its radius; the water of
  a body that falls into the star is counted as accreted by the star.
* At every sample time, bodies farther than ``r_max_au`` from the star, or on a hyperbolic heliocentric
  orbit beyond ``r_hyperbolic_au``, are removed as ejected (their mass and water recorded), and bodies
  inside the star's radius (missed by the collision search) are merged into the star.
* Water is conserved exactly: water on bodies + accreted by the star + ejected + debris (never
  integrated, see :mod:`taisph.nbody.handoff`) = water at the start, to round-off.
* Orbits are saved to a REBOUND Simulationarchive, one snapshot per sample time (``sim.save_to_file``
  after the escapers of that sample are removed), so a run can be resumed and replotted. The names of
  the particles of every snapshot are written beside it (``<archive>.names.json``) and put back by
  :func:`load_archive`: with REBOUND 5.2.2 the names read back from an archive are unreliable (seen
  here: the star of the last snapshot came back named after a removed body). Water and events are in
  ``report.json`` and ``history_*.csv``.
"""

from __future__ import annotations

import csv
import errno
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np
import rebound
from scipy.spatial import cKDTree

from taisph.interrupts import sigint_handler_kept
from taisph.io.atomic import atomic_path
from taisph.nbody.handoff import BodyState, NBodySetup
from taisph.nbody.records import NBodyResult, RunRecord
from taisph.nbody.report import water_report
from taisph.nbody.units import M_SUN, YR

INTEGRATORS = ("ias15", "mercurius")
COLLISION_SEARCHES = ("direct", "line")


class _Bookkeeper:
    """Merging collision resolver and the water ledger of one simulation."""

    def __init__(self, water: dict[str, float], star_name: str, record: RunRecord) -> None:
        self.water = water
        self.star_name = star_name
        self.record = record
        self._t = None
        self._done: set[str] = set()
        self.exempt: set[frozenset[str]] = set()  # pairs overlapping at the start, until they separate

    def merge(self, sim: rebound.Simulation, keep: int, gone: int, cause: str) -> None:
        """Merge particle ``gone`` into ``keep`` (mass, momentum, volume, water); the caller removes it."""
        ps = sim.particles
        pk, pg = ps[keep], ps[gone]
        nk, ng = pk.name, pg.name
        mk, mg = pk.m, pg.m
        m = mk + mg
        if m > 0:
            xyz = [(mk * a + mg * b) / m for a, b in zip(pk.xyz, pg.xyz, strict=True)]
            vxyz = [(mk * a + mg * b) / m for a, b in zip(pk.vxyz, pg.vxyz, strict=True)]
            pk.x, pk.y, pk.z = xyz
            pk.vx, pk.vy, pk.vz = vxyz
        pk.m = m
        if nk != self.star_name:
            pk.r = (pk.r**3 + pg.r**3) ** (1.0 / 3.0)
        w_gone = self.water.pop(ng, 0.0)
        self.water[nk] = self.water.get(nk, 0.0) + w_gone
        into_star = nk == self.star_name
        if into_star:
            self.record.mass_accreted_by_star += mg * M_SUN
        self.record.events.append({
            "t_yr": sim.t / YR, "type": "star" if into_star else "merger", "cause": cause,
            "survivor": nk, "absorbed": ng, "m_survivor_kg": mk * M_SUN, "m_absorbed_kg": mg * M_SUN,
            "water_absorbed_kg": w_gone, "water_survivor_after_kg": self.water[nk],
        })

    def resolve(self, sim_pointer, collision) -> int:
        """REBOUND collision callback: return 1 to remove p1, 2 to remove p2, 0 to keep both."""
        sim = sim_pointer.contents
        i, j = int(collision.p1), int(collision.p2)
        if i == j:
            return 0
        if sim.t != self._t:
            self._t, self._done = sim.t, set()
        ps = sim.particles
        pi, pj = ps[i], ps[j]
        ni, nj = pi.name, pj.name
        if ni in self._done or nj in self._done:  # one of them already merged in this step
            return 0
        if self.exempt and frozenset((ni, nj)) in self.exempt:
            return 0
        # overlapping but receding (e.g. fragments just after the impact): let them separate; a bound
        # pair comes back and merges when approaching
        dx = [a - b for a, b in zip(pj.xyz, pi.xyz, strict=True)]
        dv = [a - b for a, b in zip(pj.vxyz, pi.vxyz, strict=True)]
        if sum(a * b for a, b in zip(dx, dv, strict=True)) > 0:
            return 0
        keep, gone = (i, j) if i < j else (j, i)
        self.merge(sim, keep, gone, "collision")
        self._done.update((ni, nj))
        return 2 if gone == j else 1


def _add(sim: rebound.Simulation, b: BodyState) -> None:
    sim.add(m=b.m, r=b.r, x=b.x[0], y=b.x[1], z=b.x[2], vx=b.v[0], vy=b.v[1], vz=b.v[2], name=b.name)


def _sample(sim: rebound.Simulation, book: _Bookkeeper) -> dict:
    ps = sim.particles
    star = ps[0]
    bodies = {}
    for k in range(1, sim.N):
        p = ps[k]
        o = p.orbit(primary=star)
        bodies[p.name] = {"m_kg": p.m * M_SUN, "a_au": o.a, "e": o.e, "inc_deg": math.degrees(o.inc),
                          "r_au": math.dist(p.xyz, star.xyz), "water_kg": book.water.get(p.name, 0.0)}
    rec = book.record
    return {"t_yr": sim.t / YR, "bodies": bodies, "water_star_kg": book.water.get(book.star_name, 0.0),
            "water_ejected_kg": rec.water_ejected, "water_debris_kg": rec.water_debris}


def _overlapping_pairs(sim: rebound.Simulation, unbound_only: bool = False) -> set[frozenset[str]]:
    """Name pairs of particles (star excluded) whose spheres overlap now (and, if ``unbound_only``, whose
    relative speed exceeds the mutual escape speed, v^2 > 2 G (m1 + m2) / d)."""
    ps = sim.particles
    if sim.N < 3:
        return set()
    x = np.array([ps[k].xyz for k in range(1, sim.N)])
    r = np.array([ps[k].r for k in range(1, sim.N)])
    pairs = cKDTree(x).query_pairs(2.0 * r.max(), output_type="ndarray")
    d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    hit = d < r[pairs[:, 0]] + r[pairs[:, 1]]
    if unbound_only:
        v = np.array([ps[k].vxyz for k in range(1, sim.N)])
        m = np.array([ps[k].m for k in range(1, sim.N)])
        v2 = ((v[pairs[:, 0]] - v[pairs[:, 1]]) ** 2).sum(axis=1)
        hit &= v2 * d > 2.0 * sim.G * (m[pairs[:, 0]] + m[pairs[:, 1]])
    hit = pairs[hit] + 1
    return {frozenset((ps[int(i)].name, ps[int(j)].name)) for i, j in hit}


def _remove_escapers(sim: rebound.Simulation, book: _Bookkeeper, r_max: float, r_hyp: float) -> None:
    """Ejected bodies leave the simulation (recorded); bodies inside the star merge into it."""
    ps = sim.particles
    for k in range(sim.N - 1, 0, -1):
        star, p = ps[0], ps[k]
        dx = [a - b for a, b in zip(p.xyz, star.xyz, strict=True)]
        dv = [a - b for a, b in zip(p.vxyz, star.vxyz, strict=True)]
        d = math.sqrt(sum(c * c for c in dx))
        if d < star.r:
            book.merge(sim, 0, k, "inside the star's radius")
            sim.remove(k)
            continue
        energy = 0.5 * sum(c * c for c in dv) - sim.G * (star.m + p.m) / d
        if d > r_max or (energy >= 0 and d > r_hyp):
            w = book.water.pop(p.name, 0.0)
            book.record.water_ejected += w
            book.record.mass_ejected += p.m * M_SUN
            book.record.momentum_ejected = [q + p.m * c for q, c in zip(book.record.momentum_ejected, p.vxyz,
                                                                         strict=True)]
            book.record.events.append({"t_yr": sim.t / YR, "type": "ejection", "body": p.name,
                                       "m_kg": p.m * M_SUN, "water_kg": w, "r_au": d,
                                       "hyperbolic": bool(energy >= 0)})
            sim.remove(k)


def _names_path(archive: Path) -> Path:
    return archive.with_name(archive.name + ".names.json")


def load_archive(archive: Path | str, snapshot: int = -1) -> rebound.Simulation:
    """A snapshot of a run's Simulationarchive with the particles' names restored (from the
    ``.names.json`` written beside it); G = 1 units. Collision resolver and water ledger are not part of
    the archive: the water of every body at each sample is in ``history_*.csv``."""
    archive = Path(archive)
    names = json.loads(_names_path(archive).read_text())
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*function pointers.*")
        sa = rebound.Simulationarchive(str(archive))
        n = len(sa)
        k = snapshot % n
        sim = sa[k]
    if len(names) != n or len(names[k]["names"]) != sim.N:
        raise ValueError(f"{archive}: the names file does not match the archive "
                         f"({len(names)} vs {n} snapshots)")
    for i, name in enumerate(names[k]["names"]):
        sim.particles[i].name = name
    return sim


def _check_archive(archive: Path, n: int) -> None:
    """OSError unless the archive just written reads back whole with its ``n`` snapshots.

    ``save_to_file`` ignores failed writes: on a full disk it leaves a truncated archive without a word,
    which REBOUND reads back later as fewer snapshots with a warning that it is corrupted (measured with
    REBOUND 5.2.5 on a 12 kB tmpfs)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        n_read = len(rebound.Simulationarchive(str(archive)))
    if n_read != n or any("corrupt" in str(w.message) for w in caught):
        raise OSError(errno.EIO, f"the REBOUND Simulationarchive reads back {n_read} of its {n} snapshots "
                      "(a full disk or a failing device)", str(archive))


def _totals(sim: rebound.Simulation) -> dict:
    ps = sim.particles
    return {"mass": sum(ps[k].m for k in range(sim.N)),
            "momentum": [sum(ps[k].m * ps[k].vxyz[c] for k in range(sim.N)) for c in range(3)]}


def integrate(
    star: BodyState,
    bodies: list[BodyState],
    t_end_yr: float,
    archive: Path | None,
    *,
    label: str = "resolved",
    water_debris: float = 0.0,
    integrator: str = "ias15",
    collision: str | None = None,
    n_samples: int = 100,
    dt_yr: float | None = None,
    r_max_au: float = 100.0,
    r_hyperbolic_au: float | None = None,
) -> RunRecord:
    """Integrate star + bodies (heliocentric initial states) for ``t_end_yr`` and keep the water ledger."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    collision = collision or "direct"
    if collision not in COLLISION_SEARCHES:
        raise ValueError(f"collision must be one of {COLLISION_SEARCHES}, got {collision!r}")
    if integrator == "mercurius" and collision != "direct":
        raise ValueError("REBOUND's MERCURIUS works with the 'direct' collision search only")
    if not t_end_yr > 0 or n_samples < 1:
        raise ValueError("t_end_yr must be > 0 and n_samples >= 1")
    names = [star.name] + [b.name for b in bodies]
    if len(set(names)) != len(names):
        raise ValueError(f"body names must be unique: {names}")
    r_hyp = 0.5 * r_max_au if r_hyperbolic_au is None else r_hyperbolic_au

    water = {star.name: star.water, **{b.name: b.water for b in bodies}}
    rec = RunRecord(label=label, t_end_yr=t_end_yr, archive=archive, star_name=star.name,
                    kinds={star.name: "star", **{b.name: b.kind for b in bodies}},
                    water_initial=sum(water.values()) + water_debris, water_debris=water_debris)
    book = _Bookkeeper(water, star.name, rec)

    sim = rebound.Simulation()
    sim.G = 1.0
    sim.integrator = integrator
    for b in [star, *bodies]:
        _add(sim, b)
    sim.move_to_com()
    sim.collision = collision
    sim.collision_resolve = book.resolve
    if integrator == "mercurius":
        if dt_yr is None:
            # Kepler period at each body's initial distance r: 2 pi sqrt(r^3 / mu)
            periods = [2 * math.pi * math.sqrt(float(b.x @ b.x) ** 1.5 / (star.m + b.m)) for b in bodies]
            periods = periods or [YR]
            sim.dt = min(periods) / 20.0
        else:
            sim.dt = dt_yr * YR
    t_end = t_end_yr * YR
    names_log: list[dict] = []

    def save() -> None:
        if archive is not None:
            sim.save_to_file(str(archive), delete_file=not names_log)
            names_log.append({"t_yr": sim.t / YR, "names": [sim.particles[k].name for k in range(sim.N)]})

    if archive is not None:
        archive.parent.mkdir(parents=True, exist_ok=True)

    rec.totals_start = _totals(sim)
    book.exempt = _overlapping_pairs(sim, unbound_only=True)
    t0 = time.perf_counter()
    _remove_escapers(sim, book, r_max_au, r_hyp)
    rec.samples.append(_sample(sim, book))
    save()
    exact = 1 if integrator == "ias15" else 0
    for t in np.linspace(0.0, t_end, n_samples + 1)[1:]:
        with sigint_handler_kept():   # REBOUND leaves its own SIGINT handler behind (taisph.interrupts)
            sim.integrate(t, exact_finish_time=exact)
        _remove_escapers(sim, book, r_max_au, r_hyp)
        if book.exempt:
            book.exempt &= _overlapping_pairs(sim)
        rec.samples.append(_sample(sim, book))
        save()
    if archive is not None:
        _check_archive(archive, len(names_log))
        with atomic_path(_names_path(archive)) as tmp, open(tmp, "w") as f:
            json.dump(names_log, f)
    rec.wall_s = time.perf_counter() - t0
    rec.totals_end = _totals(sim)
    rec.water = dict(water)
    return rec


def _write_history(path: Path, rec: RunRecord) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_yr", "name", "kind", "m_kg", "a_au", "e", "inc_deg", "r_au", "water_kg"])
        for s in rec.samples:
            for name, b in s["bodies"].items():
                w.writerow([repr(s["t_yr"]), name, rec.kinds.get(name, ""), repr(b["m_kg"]), repr(b["a_au"]),
                            repr(b["e"]), repr(b["inc_deg"]), repr(b["r_au"]), repr(b["water_kg"])])


def run_nbody(
    setup: NBodySetup,
    t_end_yr: float,
    out_dir: Path | str,
    integrator: str = "ias15",
    *,
    perfect_merging: bool = True,
    collision: str | None = None,
    n_samples: int = 100,
    dt_yr: float | None = None,
    r_max_au: float = 100.0,
    r_hyperbolic_au: float | None = None,
    hz: tuple[float, float] | None = None,
) -> NBodyResult:
    """Integrate the handed-off system (and, if ``perfect_merging``, the perfect-merging comparison).

    Writes to ``out_dir``: ``resolved.bin`` / ``perfect.bin`` (Simulationarchives, one snapshot per
    sample, with ``.names.json`` beside them; :func:`load_archive`), ``history_resolved.csv``
    / ``history_perfect.csv`` (sampled bodies: mass, elements, water) and ``report.json``
    (:func:`taisph.nbody.report.water_report` with ``hz``, default the system's).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kw = dict(integrator=integrator, collision=collision, n_samples=n_samples, dt_yr=dt_yr, r_max_au=r_max_au,
              r_hyperbolic_au=r_hyperbolic_au)
    resolved = integrate(setup.star, setup.bodies, t_end_yr, out / "resolved.bin", label="resolved",
                         water_debris=setup.debris.water, **kw)
    _write_history(out / "history_resolved.csv", resolved)
    perfect = None
    if perfect_merging:
        perfect = integrate(setup.star, setup.perfect_bodies, t_end_yr, out / "perfect.bin",
                            label="perfect_merging", **kw)
        _write_history(out / "history_perfect.csv", perfect)
    result = NBodyResult(setup, resolved, perfect, out, integrator, float(t_end_yr),
                         tuple(hz) if hz is not None else tuple(setup.system.hz))
    report = water_report(result)
    result.report_path = out / "report.json"
    with atomic_path(result.report_path) as tmp, open(tmp, "w") as f:
        json.dump(report, f, indent=2)
    return result
