"""The closed N-body <-> collision loop: every (outcome model, realisation) a state machine.

One *system* is one outcome model (``sph``, ``scaling`` or ``merge``) applied to one realisation of the
initial conditions. Its states: ``integrating`` (REBOUND advances it to the next regular snapshot
time), ``waiting`` (a collision was submitted to the engine as an SPH task), ``done``, ``failed`` (its
last good snapshot stays on disk; ``--resume`` retries). :func:`drive` advances all systems in turns: while
one waits for its SPH future, the others integrate.

REBOUND: G = 1, au, M_sun, T_UNIT (:mod:`taisph.nbody.units`); collision search ``"direct"`` with
resolve ``"halt"`` (REBOUND raises ``rebound.Collision``); IAS15 by default (``mercurius`` / ``trace``
for long runs). The collision is measured and resolved (:mod:`taisph.evolve.collision`,
:mod:`taisph.evolve.outcomes`, ``taisph.parallel.resolve_sph``), the pair replaced by the remnants, the
debris added to the budget, and the integration continues.

Files of a system (``RUN_DIR/<model>/r<k>/``):

* ``snapshots/NNNNN.bin`` — a REBOUND Simulationarchive (one snapshot) at t = 0, at every regular time
  k * ``snapshot_every_yr`` and right after every collision; ``snapshots/NNNNN.json`` beside it holds the
  Python side of the state (particle names in order, water and core mass per body, the budgets, the
  number of finished collisions, the orbits of that moment). Both are written atomically
  (:mod:`taisph.io.atomic`), the ``.bin`` first: a snapshot counts only once its ``.json`` exists. The
  ``.json`` is sealed (:mod:`taisph.io.json_seal`) and holds the SHA-256 of its ``.bin`` and of the
  ledger's entries up to it, so a resume never hands a damaged file to REBOUND (which reads a truncated
  archive with a traceback and random bytes with a segmentation fault) nor continues from wrong numbers:
  it falls back to the last snapshot that passes, moving the later ones into ``snapshots/damaged/``.
* ``collisions.json`` — the collision ledger (inputs and outcome of each collision), written atomically.

Resume and determinism: after every snapshot the system continues from the snapshot *read back from
disk*, in an uninterrupted run as in a resumed one. After a collision the simulation is first rebuilt
(a fresh REBOUND simulation holding the particles, time and settings: clean integrator state), saved,
and read back. REBOUND restarts from its binary snapshots bit-exactly, so ``--resume`` continues every
system from its last snapshot and ends with the same collisions and water as an uninterrupted run. A
collision that was measured but not yet finished when the driver died is found again by the integration
(same state, same step) and resolved again; an SPH run already on disk with identical inputs is reused
by ``resolve_sph``.

Sinks of the budget (mass, water, core in kg): ``debris`` (collision debris, never integrated), ``star``
(bodies that hit the star), ``ejected`` (bodies beyond ``r_max_au``). Water on bodies + sinks = the
initial water, to round-off.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rebound

from taisph.errors import RunDirError
from taisph.evolve.collision import add_particle, colliding_pair, measure, replace_pair
from taisph.evolve.outcomes import merge_outcome, resolve_local
from taisph.evolve.system import EvolveSystem
from taisph.interrupts import sigint_handler_kept
from taisph.io.atomic import atomic_path, atomic_write_text
from taisph.io.digest import file_sha256
from taisph.io.json_seal import json_digest, read_sealed_json, write_sealed_json
from taisph.nbody.handoff import system_bodies
from taisph.nbody.units import G_SI, M_SUN, YR

EXACT_FINISH = {"ias15": 1, "mercurius": 0, "trace": 0}
#: the keys of a snapshot's ``.json``: always written, and written since 2026-12-24 (older files lack them)
SNAPSHOT_KEYS = ("index", "t_yr", "next_k", "names", "bodies", "n_collisions", "budget")
SNAPSHOT_OPTIONAL = ("orbits", "wall_s", "bin_sha256", "ledger_sha256")


class _Unusable(RunDirError):
    """A snapshot that cannot be resumed from; ``ledger``: because the collision ledger is damaged."""

    def __init__(self, message: str, ledger: bool = False):
        super().__init__(message)
        self.ledger = ledger


#: the key of an SPH task's result that failed with an error taisph names (taisph.evolve.sph_task.collision_task)
TASK_FAILED = "failed"


def binary_image(sim: rebound.Simulation) -> bytes:
    """The bytes of a one-snapshot Simulationarchive of ``sim``: REBOUND's binary stream (its pickling
    path, ``reb_binarydata_simulation_to_stream``), which equals what ``sim.save_to_file`` writes into a
    new file (tests/test_io_disk_full.py checks it).  Written by taisph with Python's file I/O, so that a
    full disk raises ``OSError``: ``save_to_file`` ignores failed writes and leaves a truncated file
    (measured on a 4 kB tmpfs with REBOUND 5.2.5), which the seal would then vouch for."""
    return sim.__reduce__()[1][0]


def _empty_budget() -> dict:
    sink = {"mass": 0.0, "water": 0.0, "core": 0.0}
    return {"debris": dict(sink), "star": dict(sink), "ejected": dict(sink),
            "debris_momentum": [0.0, 0.0, 0.0]}


@dataclass
class SystemRun:
    """One outcome model applied to one realisation (see module doc)."""

    model: str
    realisation: int
    directory: Path
    settings: dict
    sim: rebound.Simulation | None = None
    bodies: dict[str, dict] = field(default_factory=dict)  # name -> {water, core, kind} (kg)
    ledger: list[dict] = field(default_factory=list)
    budget: dict = field(default_factory=_empty_budget)
    snap_index: int = -1
    next_k: int = 1
    state: str = "integrating"
    pending: dict | None = None
    future: object | None = None
    error: str | None = None
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)  # what a resume found damaged (load_last)
    _ledger_digest: tuple[int, str] = field(default=(-1, ""), repr=False)  # (entries, SHA-256) of the ledger

    @property
    def label(self) -> str:
        return f"{self.model}/r{self.realisation}"

    @property
    def t_yr(self) -> float:
        return self.sim.t / YR if self.sim is not None else 0.0

    # -------------------------------------------------------------------------------------------
    # snapshots

    def _configure(self, sim: rebound.Simulation) -> None:
        sim.collision = "direct"
        sim.collision_resolve = "halt"

    def _orbits(self) -> dict:
        sim = self.sim
        star = sim.particles[0]
        out = {}
        for k in range(1, sim.N):
            p = sim.particles[k]
            o = p.orbit(primary=star)
            out[p.name] = {"m_kg": p.m * M_SUN, "a_au": o.a, "e": o.e, "inc_deg": math.degrees(o.inc),
                           "water_kg": self.bodies[p.name]["water"]}
        return out

    def save_snapshot(self) -> None:
        """Write snapshot ``snap_index + 1`` and continue from the copy read back from disk."""
        k = self.snap_index + 1
        snaps = self.directory / "snapshots"
        snaps.mkdir(parents=True, exist_ok=True)
        binary = snaps / f"{k:05d}.bin"
        image = binary_image(self.sim)
        with atomic_path(binary) as tmp:
            tmp.write_bytes(image)
        bin_sha256 = hashlib.sha256(image).hexdigest()
        names = [self.sim.particles[i].name for i in range(self.sim.N)]
        if self._ledger_digest[0] != len(self.ledger):   # the ledger only grows: hashed once per collision
            self._ledger_digest = (len(self.ledger), json_digest(self.ledger))
        state = {"index": k, "t_yr": self.sim.t / YR, "next_k": self.next_k, "names": names,
                 "bodies": self.bodies, "n_collisions": len(self.ledger), "budget": self.budget,
                 "orbits": self._orbits(), "wall_s": self.wall_s, "bin_sha256": bin_sha256,
                 "ledger_sha256": self._ledger_digest[1]}
        write_sealed_json(snaps / f"{k:05d}.json", state)
        self.snap_index = k
        self.sim = self._load_binary(binary, names)

    def _load_binary(self, path: Path, names: list[str]) -> rebound.Simulation:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*function pointers.*")
            sim = rebound.Simulationarchive(str(path))[-1]
        for i, name in enumerate(names):  # REBOUND 5.2.2 does not read names back reliably
            sim.particles[i].name = name
        self._configure(sim)
        return sim

    def _read_ledger(self, n: int, js: Path, digest: str | None) -> list[dict]:
        """The first ``n`` entries of the collision ledger, checked against snapshot ``js``'s ``digest``."""
        if n == 0:
            return []
        path = self.directory / "collisions.json"
        try:
            entries = json.loads(path.read_bytes())
        except (OSError, ValueError):
            raise _Unusable(f"collision ledger {path} cannot be read (missing or not valid JSON)", True) from None
        if not isinstance(entries, list) or len(entries) < n:
            raise _Unusable(f"collision ledger {path} is damaged: it lacks collisions that {js.name} counts", True)
        entries = entries[:n]
        if digest is not None and json_digest(entries) != digest:
            raise _Unusable(f"collision ledger {path} is damaged: its first {n} collisions do not match the "
                            f"SHA-256 in {js.name}", True)
        return entries

    def _restore(self, js: Path) -> None:
        """Restore snapshot ``js`` (its ``.json``, ``.bin`` and the ledger up to it), or raise _Unusable
        saying why it cannot be; nothing is changed unless every part passes its checks."""
        try:
            state = read_sealed_json("evolve snapshot", js, SNAPSHOT_KEYS, SNAPSHOT_OPTIONAL)
        except RunDirError as exc:
            raise _Unusable(str(exc)) from None
        binary = js.with_suffix(".bin")
        if not binary.is_file():
            raise _Unusable(f"evolve snapshot {js}: its {binary.name} is missing")
        if "bin_sha256" in state and file_sha256(binary) != state["bin_sha256"]:
            raise _Unusable(f"evolve snapshot {binary} is damaged: its content does not match the SHA-256 in "
                            f"{js.name}")
        ledger = self._read_ledger(state["n_collisions"], js, state.get("ledger_sha256"))
        try:
            sim = self._load_binary(binary, state["names"])
        except (RuntimeError, ValueError, OSError, IndexError) as exc:   # an unsealed snapshot of before
            raise _Unusable(f"evolve snapshot {binary} cannot be read by REBOUND ({exc})") from None
        self.sim, self.bodies, self.budget, self.ledger = sim, state["bodies"], state["budget"], ledger
        self._ledger_digest = (len(ledger), state["ledger_sha256"]) if "ledger_sha256" in state else (-1, "")
        self.snap_index, self.next_k = state["index"], state["next_k"]
        self.wall_s = state.get("wall_s", 0.0)
        self.state = "done" if self.t_yr >= self.settings["years"] * (1 - 1e-12) else "integrating"

    def load_last(self) -> bool:
        """Restore the last snapshot that passes its checks (and the ledger up to it); False if none does.

        A later snapshot that fails them (damaged on disk, or its ledger is) is moved into
        ``snapshots/damaged/`` with a note in :attr:`notes`; the run continues from the earlier one, which
        an uninterrupted run passed through too, so it ends the same (if none passes, all are moved)."""
        snaps = self.directory / "snapshots"
        skipped: list[tuple[Path, _Unusable]] = []
        restored = None
        for js in sorted(snaps.glob("[0-9]*.json"), reverse=True):
            try:
                self._restore(js)
            except _Unusable as exc:
                skipped.append((js, exc))
                continue
            restored = js
            break
        if skipped:
            aside = snaps / "damaged"
            aside.mkdir(exist_ok=True)
            then = f"{self.label} resumes from snapshot {restored.name}" if restored else "none is left"
            for bad, exc in skipped:
                for f in (bad, bad.with_suffix(".bin")):
                    if f.exists():
                        os.replace(f, aside / f.name)
                self.notes.append(f"{exc}; {then} (its files set aside in {aside})")
            if any(exc.ledger for _, exc in skipped) and (self.directory / "collisions.json").exists():
                shutil.copy2(self.directory / "collisions.json", aside / "collisions.json")
        return restored is not None

    def history(self) -> list[dict]:
        """Every snapshot's state (t, orbits, budget), in order; one that fails its checks is left out, with
        a note in :attr:`notes` (the report then has a gap, not a wrong point)."""
        out = []
        for js in sorted((self.directory / "snapshots").glob("[0-9]*.json")):
            try:
                out.append(read_sealed_json("evolve snapshot", js, SNAPSHOT_KEYS, SNAPSHOT_OPTIONAL))
            except RunDirError as exc:
                note = f"{exc}; the report of {self.label} leaves it out"
                if note not in self.notes:
                    self.notes.append(note)
        return out

    # -------------------------------------------------------------------------------------------
    # integration

    def _rebuild(self) -> None:
        """A fresh simulation with the same particles, time and settings (clean integrator state)."""
        old = self.sim
        sim = rebound.Simulation()
        sim.G = 1.0
        sim.integrator = self.settings["integrator"]
        for k in range(old.N):
            p = old.particles[k]
            add_particle(sim, p.name, m=p.m, r=p.r, x=p.x, y=p.y, z=p.z, vx=p.vx, vy=p.vy, vz=p.vz)
        sim.t = old.t
        sim.dt = old.dt if self.settings["integrator"] == "ias15" else self.settings["dt_code"]
        self._configure(sim)
        self.sim = sim

    def _remove_escapers(self) -> None:
        sim = self.sim
        r_max = self.settings["r_max_au"]
        for k in range(sim.N - 1, 0, -1):
            p, star = sim.particles[k], sim.particles[0]
            d = math.dist(p.xyz, star.xyz)
            if d > r_max:
                b = self.bodies.pop(p.name)
                sink = self.budget["ejected"]
                sink["mass"] += p.m * M_SUN
                sink["water"] += b["water"]
                sink["core"] += b["core"]
                sim.remove(k)

    def _into_star(self, i: int) -> None:
        p = self.sim.particles[i]
        b = self.bodies.pop(p.name)
        sink = self.budget["star"]
        sink["mass"] += p.m * M_SUN
        sink["water"] += b["water"]
        sink["core"] += b["core"]
        star = self.sim.particles[0]
        m = star.m + p.m
        for c in ("vx", "vy", "vz"):
            setattr(star, c, (star.m * getattr(star, c) + p.m * getattr(p, c)) / m)
        star.m = m
        self.sim.remove(i)

    def advance(self, submit: Callable | None) -> None:
        """Integrate to the next regular snapshot time, or until a collision (then resolve or submit it)."""
        years = self.settings["years"]
        t_target = min(self.next_k * self.settings["snapshot_every_yr"], years)
        t0 = time.perf_counter()
        try:
            with sigint_handler_kept():   # REBOUND leaves its own SIGINT handler behind (taisph.interrupts)
                self.sim.integrate(t_target * YR, exact_finish_time=EXACT_FINISH[self.settings["integrator"]])
        except rebound.Collision:
            self.wall_s += time.perf_counter() - t0
            self._collision(submit)
            return
        self.wall_s += time.perf_counter() - t0
        self._remove_escapers()
        self.next_k += 1
        self.save_snapshot()
        if self.t_yr >= years * (1 - 1e-12) or t_target >= years:
            self.state = "done"

    def _collision(self, submit: Callable | None) -> None:
        pair = colliding_pair(self.sim)
        if pair is None:  # halted without an approaching overlap now (cannot happen with "direct")
            raise RuntimeError(f"{self.label}: REBOUND halted at t = {self.t_yr} yr but no colliding pair")
        i, j = pair
        if i == 0:
            self._into_star(j)
            self._rebuild()
            self.save_snapshot()
            return
        cid = f"r{self.realisation}-c{len(self.ledger)}"
        c = measure(self.sim, i, j, self.bodies, cid, self.settings["radius_factor"])
        kinds = (self.bodies[c["target"]["name"]].get("kind"), self.bodies[c["projectile"]["name"]].get("kind"))
        giant = "giant" in kinds
        if self.model == "sph" and not giant:
            if submit is None:
                raise RuntimeError("the sph outcome needs an engine")
            self.pending = c
            self.future = submit(c)
            self.state = "waiting"
            return
        outcome = merge_outcome(c) if giant else resolve_local(self.model, c,
                                                                 self.settings["min_remnant_fraction"])
        self.finish(outcome, c)

    def finish(self, outcome: dict, c: dict | None = None) -> None:
        """Put the outcome of collision ``c`` (default: the pending one) into the simulation."""
        c = c if c is not None else self.pending
        water_before = c["target"]["water_mass"] + c["projectile"]["water_mass"]
        result = replace_pair(self.sim, c, outcome, self.bodies, G_SI, self.settings["radius_factor"])
        deb = result["debris"]
        for key in ("mass", "water", "core"):
            self.budget["debris"][key] += deb[key]
        self.budget["debris_momentum"] = [a + b for a, b in zip(self.budget["debris_momentum"], deb["momentum"],
                                                                 strict=True)]
        water_after = sum(self.bodies[n]["water"] for n in result["names"])
        entry = {"collision": c,
                 "outcome": {k: v for k, v in outcome.items()},
                 "remnant_names": result["names"], "merged_remnants": result["merged_remnants"],
                 "water_before_kg": water_before, "water_after_kg": water_after,
                 "water_lost_kg": water_before - water_after,
                 "water_retention": water_after / water_before if water_before > 0 else None,
                 "mass_ratio": c["projectile"]["mass"] / c["target"]["mass"],
                 "v_over_vesc": c["v_imp"] / c["v_esc"]}
        self.ledger.append(entry)
        atomic_write_text(self.directory / "collisions.json", json.dumps(self.ledger, indent=1))
        self.pending, self.future = None, None
        self._rebuild()
        self.save_snapshot()
        self.state = "integrating"
        if self.t_yr >= self.settings["years"]:
            self.state = "done"


# ----------------------------------------------------------------------------------------------------
# set-up


def initial_simulation(es: EvolveSystem, realisation: int, integrator: str, dt_code: float | None,
                       radius_factor: float = 1.0) -> tuple[rebound.Simulation, dict[str, dict]]:
    """The realisation's REBOUND simulation (barycentric) and body inventory (module doc of system)."""
    system = es.system
    if realisation > 0 and es.settings.perturb_deg > 0:
        rng = np.random.default_rng(es.settings.seed + realisation)
        bodies = [b.model_copy(update={"M": (b.M + float(rng.normal(0.0, es.settings.perturb_deg))) % 360.0})
                  for b in system.bodies]
        system = dataclasses.replace(system, bodies=bodies)
    star, states = system_bodies(system)
    sim = rebound.Simulation()
    sim.G = 1.0
    sim.integrator = integrator
    for b in [star, *states]:
        f = radius_factor if b is not star else 1.0
        add_particle(sim, b.name, m=b.m, r=f * b.r, x=b.x[0], y=b.x[1], z=b.x[2], vx=b.v[0], vy=b.v[1], vz=b.v[2])
    sim.move_to_com()
    if integrator != "ias15":
        sim.dt = dt_code
    inventory = {}
    for b in system.bodies:
        comp = es.composition[b.name]
        inventory[b.name] = {"water": comp.water_fraction * b.mass, "core": comp.core_fraction * b.mass,
                             "kind": b.kind}
    return sim, inventory


def default_dt_code(es: EvolveSystem) -> float:
    """1/30 of the shortest Kepler period at the bodies' initial semi-major axes (code units)."""
    if es.settings.dt_yr is not None:
        return es.settings.dt_yr * YR
    a_min = min(b.a for b in es.system.bodies)
    m_star = es.system.star.mass / M_SUN
    return 2.0 * math.pi * math.sqrt(a_min**3 / m_star) / 30.0


def loop_settings(es: EvolveSystem, years: float | None = None) -> dict:
    s = es.settings
    yrs = float(years) if years is not None else s.years
    every = s.snapshot_every_yr if s.snapshot_every_yr is not None else yrs / 200.0
    return {"years": yrs, "integrator": s.integrator, "dt_code": default_dt_code(es),
            "snapshot_every_yr": min(every, yrs), "r_max_au": s.r_max_au,
            "min_remnant_fraction": s.min_remnant_fraction, "radius_factor": s.radius_factor,
            "sph": s.sph.as_dict()}


def make_systems(es: EvolveSystem, out: Path, models: list[str], realisations: int, settings: dict,
                 resume: bool) -> list[SystemRun]:
    """A SystemRun per (model, realisation), new (snapshot 0 written) or restored from disk; on resume, a
    system with no snapshot that passes its checks starts again from its initial conditions (which the
    system file and the realisation fix), so a run stopped while it wrote the first snapshots resumes."""
    runs = []
    for model in models:
        for k in range(realisations):
            run = SystemRun(model, k, out / model / f"r{k}", settings)
            if resume and run.load_last():
                runs.append(run)
                continue
            if resume:   # stopped before its first snapshot, or none passes: the same start, again
                run.notes.append(f"{run.label}: no snapshot to resume from; it starts again from t = 0")
            run.sim, run.bodies = initial_simulation(es, k, settings["integrator"], settings["dt_code"],
                                                     settings["radius_factor"])
            run._configure(run.sim)
            run.save_snapshot()
            runs.append(run)
    return runs


def sph_key(c: dict) -> str:
    """Dask key of a collision's SPH task: a hash of its physical inputs."""
    text = json.dumps({k: c[k] for k in ("target", "projectile", "v_imp", "angle_deg")}, sort_keys=True)
    return "sph-" + hashlib.sha256(text.encode()).hexdigest()[:16]


def drive(runs: list[SystemRun], engine=None, sph_task: Callable | None = None, collisions_dir: Path | None = None,
          progress: Callable[[list[SystemRun]], None] | None = None) -> list[SystemRun]:
    """Advance every system to its end (module doc). ``engine``: a taisph.parallel Engine (``sph`` only)."""
    def submit(c: dict):
        return engine.submit(sph_task, c, str(collisions_dir), runs[0].settings["sph"], key=sph_key(c))

    sub = submit if engine is not None and sph_task is not None else None
    while True:
        active = [r for r in runs if r.state == "integrating"]
        waiting = [r for r in runs if r.state == "waiting"]
        if not active and not waiting:
            break
        for r in active:
            r.advance(sub)
        waiting = [r for r in runs if r.state == "waiting"]
        if waiting:
            busy = any(r.state == "integrating" for r in runs)
            done = engine.wait_any([r.future for r in waiting], timeout=0 if busy else None)
            for r in waiting:
                if r.future in done:
                    try:
                        outcome = r.future.result()
                    except Exception as exc:  # the task failed after its retries: keep the last snapshot
                        r.state, r.error = "failed", engine.failure(exc)
                        continue
                    if TASK_FAILED in outcome:   # an error taisph names (sph_task.collision_task): one line
                        r.state, r.error = "failed", outcome[TASK_FAILED]
                        continue
                    r.finish(outcome)
        if progress is not None:
            progress(runs)
    return runs
