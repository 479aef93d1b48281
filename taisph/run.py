"""A run: a simulation with its run directory — outputs, checkpoints, resume, progress and summary.

Run directory (see the README's "Output" section)::

    RUN_DIR/scenario.toml      resolved scenario, every default filled in
    RUN_DIR/snapshots/         snap_00000.h5 ... one HDF5 file per output, run.xdmf for ParaView
    RUN_DIR/conserved.csv      time, step, n, mass, momentum, angular momentum, energies per output
    RUN_DIR/checkpoint.h5      the state at the last output (and every ``checkpoint_wall`` seconds)
    RUN_DIR/failed_state.h5    only if the state went bad: the state at that moment
    RUN_DIR/resume_log.toml    one entry per --resume: when, at which t and step, which keys changed

Every file is written atomically (temporary file, then rename), so a run killed at any moment leaves
the last good snapshot and checkpoint, and ``taisph run --resume RUN_DIR`` continues from there to the
same result as a run straight through.  A resumed run may change only :data:`RESUME_KEYS` (when and how
often it writes, not what it computes); a snapshot that cannot be read is moved to ``snapshots/damaged/``.

Before anything is allocated the size of a scenario is estimated (:func:`estimate_size`) and refused
beyond ``max_particles`` or the machine's available memory; before the first step the initial state is
checked (:func:`check_initial_state`); during the run a stable step below ``integrator.dt_collapse`` x
end time stops it, naming the limiter and the particle, with the state kept.
"""

from __future__ import annotations

import copy
import math
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import tomli_w
from rich.console import Console
from rich.live import Live

from taisph import interrupts, resources, stops
from taisph.config import Scenario, load_scenario, scenario_to_toml
from taisph.config.loader import apply_overrides, parse_value, read_toml, validate_scenario
from taisph.errors import ConfigError, RunDirError, StateError, WriteError
from taisph.io import (
    ConservedLog,
    atomic_write_text,
    hdf5,
    read_checkpoint,
    write_checkpoint,
    write_snapshot,
    write_xdmf,
)
from taisph.io.atomic import fault_point
from taisph.io.conserved import DEFAULT_COLUMNS
from taisph.io.lock import entries, exclusive
from taisph.io.snapshots import move_damaged_snapshots, snapshot_path
from taisph.setup.lattice import particle_volume
from taisph.setup.relax import relax_if_requested
from taisph.setup.shapes import make_shape
from taisph.simulation import Simulation
from taisph.state import DERIVED, EVOLVED, PRIMARY

COLUMNS = DEFAULT_COLUMNS   # time, step, n, mass, momentum, angular momentum, energies

#: the scenario keys ``--resume --set`` may change: when the run ends and how often it writes, the CPU
#: threads; everything else (physics, geometry, numerics) stays as the run started
RESUME_KEYS = ("simulation.end_time", "simulation.output_interval", "simulation.max_steps", "runtime.threads")

#: largest particle count a run takes unless told otherwise (``--max-particles``)
DEFAULT_MAX_PARTICLES = 20_000_000

#: files and folders of a run directory that ``--overwrite`` replaces
RUN_OUTPUTS = ("snapshots", "checkpoint.h5", "conserved.csv", "failed_state.h5", "scenario.toml",
               "resume_log.toml",
               "fragments", "nbody", "plots", "report.json", "pipeline.json")


def run_dir_of(scenario: Scenario, out: str | Path | None = None) -> Path:
    """The run directory: ``out`` where given, else ``runs/<simulation.name>``."""
    return Path(out) if out else Path("runs") / scenario.simulation.name


def _remove_outputs(run_dir: Path) -> None:
    """Delete the :data:`RUN_OUTPUTS` of ``run_dir`` (``--overwrite``, or a fresh run that failed to start)."""
    for name in RUN_OUTPUTS:
        p = run_dir / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


_NEIGHBOUR_WIDTH = {1: 16, 2: 48, 3: 112}   # neighbour-list slots per particle (taisph.sph.neighbors)
_EOS_NEEDS_U = ("ideal_gas", "tillotson")   # EOS whose pressure needs u >= 0 (thermal energy)


# ---------------------------------------------------------------------------------------------- size guard
@dataclass
class SizeEstimate:
    counts: list[tuple[str, int]]      # (body key, particles)
    bytes_per_particle: int

    @property
    def n(self) -> int:
        return sum(c for _, c in self.counts)

    @property
    def bytes(self) -> float:
        return float(self.n) * self.bytes_per_particle


def bytes_per_particle(dim: int, precision: str) -> int:
    """Bytes one particle needs: the state arrays (:mod:`taisph.state`: primary, derived, the integrator's
    copies of the evolved ones), the neighbour list and grid, the set-up's numpy arrays (about the
    primary arrays again, in float64), and a checkpoint while it is written (the primary arrays and the
    rates, twice: built in memory, then its image; :func:`taisph.io.hdf5.write_file`).  A lower bound:
    flaws and gravity trees come on top."""
    real = 8 if precision == "f64" else 4
    per = {"sca": 1, "vec": dim, "ten": dim * dim}
    state = sum(per[kind] * (real if typ == "f" else 4) for kind, typ in (*PRIMARY.values(), *DERIVED.values()))
    state += sum(2 * per[PRIMARY[name][0]] * real for name, _ in EVOLVED) + 4
    neighbours = 4 * (_NEIGHBOUR_WIDTH[dim] + 5) + 8 * (dim + 1)
    setup = 8 * (2 * dim + 8)
    primary = sum(per[kind] * (real if typ == "f" else 4) for kind, typ in PRIMARY.values())
    kept = sum(per[PRIMARY[name][0]] * real for name, _ in EVOLVED) + (dim + 3) * real   # + max_mu, pot, list
    checkpoint = 2 * (primary + kept)
    return int(state + neighbours + setup + checkpoint)


def estimate_size(scenario: Scenario, source: str | None = None) -> SizeEstimate:
    """Particles per body, from its shape's volume and its lattice spacing, before anything is built.

    A lattice fills a volume V with V / v_p sites, v_p the volume per lattice point of its kind and spacing
    (:func:`taisph.setup.lattice.particle_volume`: s^d cubic, s³/√2 hcp in 3D, √3/2 s² in 2D), capped at
    1e300: a spacing whose v_p overflows holds no site, one whose v_p underflows to 0 the cap.
    """
    dim = scenario.simulation.dim
    counts = []
    for i, b in enumerate(scenario.bodies):
        key = f"bodies.{i}"
        if b.n_particles is not None and b.spacing is None:
            counts.append((key, int(b.n_particles)))
            continue
        if b.shape.get("type") == "planet" and "particle_mass" in b.shape:   # n = M / m (taisph.setup.planet)
            counts.append((key, _planet_count(scenario, b)))
            continue
        spacing = b.spacing if b.spacing is not None else scenario.setup.spacing * b.spacing_factor
        try:
            volume = make_shape(dict(b.shape), prefix=f"{key}.shape").volume(dim)
        except ConfigError as exc:
            raise ConfigError(source, exc.key, exc.value, exc.reason) from None
        vp = particle_volume(b.lattice, spacing, dim)
        sites = volume / vp if vp > 0.0 else (math.inf if volume > 0.0 else 0.0)
        counts.append((key, int(min(sites, 1e300))))
    return SizeEstimate(counts, bytes_per_particle(dim, scenario.runtime.precision))


def _planet_mass(shape) -> float | None:
    """A planet shape's mass as given (the body's, or the sum of its layers'), None if WoMa finds it."""
    if isinstance(shape.get("mass"), (int, float)):
        return float(shape["mass"])
    layers = shape.get("layers") or []
    masses = [ly.get("mass") for ly in layers if isinstance(ly, dict)]
    if masses and all(isinstance(mm, (int, float)) for mm in masses):
        return float(sum(masses))
    return None


def _planet_count(scenario: Scenario, b) -> int:
    """Estimated count of a planet body given ``shape.particle_mass`` (kg, or another body's name: that
    body's n_particles scaled by the mass ratio); 1 where the masses are not given (WoMa finds them)."""
    pm, mass = b.shape["particle_mass"], _planet_mass(b.shape)
    if isinstance(pm, str):
        other = next((o for o in scenario.bodies if o.name == pm), None)
        m_other = _planet_mass(other.shape) if other is not None else None
        if other is None or other.n_particles is None or mass is None or not m_other:
            return 1 if other is None or other.n_particles is None else int(other.n_particles)
        return max(int(other.n_particles * mass / m_other), 1)
    if mass is None or isinstance(pm, bool) or not isinstance(pm, (int, float)) or pm <= 0:
        return 1
    return max(int(min(mass / pm, 1e300)), 1)


def check_size(scenario: Scenario, source: str | None = None,
               max_particles: int | None = DEFAULT_MAX_PARTICLES) -> SizeEstimate:
    """Refuse a scenario whose particle count exceeds ``max_particles`` or whose estimated memory exceeds
    the available memory, naming the numbers and the largest body; returns the estimate."""
    est = estimate_size(scenario, source)
    key, biggest = max(est.counts, key=lambda kc: kc[1])
    spacing_key = f"{key}.spacing" if scenario.bodies[int(key.split(".")[1])].spacing is not None \
        else "setup.spacing"
    gib = est.bytes / 2**30
    if max_particles is not None and est.n > max_particles:
        raise ConfigError(source, spacing_key, _spacing_of(scenario, key),
                          f"gives about {est.n:.3g} particles ({key}: {biggest:.3g}), ~{gib:.3g} GiB; the "
                          f"limit is {max_particles:.3g} (raise it with --max-particles)")
    avail = resources.memory_available()
    if avail is not None and est.bytes > avail.bytes:
        raise ConfigError(source, spacing_key, _spacing_of(scenario, key),
                          f"gives about {est.n:.3g} particles x {est.bytes_per_particle} bytes = {gib:.3g} GiB, "
                          f"more than the {avail.bytes / 2**30:.3g} GiB {avail.source}")
    return est


def _spacing_of(scenario: Scenario, key: str):
    b = scenario.bodies[int(key.split(".")[1])]
    if b.spacing is not None:
        return b.spacing
    if b.n_particles is not None:
        return f"n_particles = {b.n_particles}"
    return scenario.setup.spacing


# ------------------------------------------------------------------------------------- initial state check
def check_initial_state(rho: np.ndarray, u: np.ndarray, m: np.ndarray, body: np.ndarray, material: np.ndarray,
                        materials, scenario: Scenario, source: str | None = None) -> None:
    """Refuse an unphysical initial state: density or mass not finite and > 0, u not finite, or u < 0 in a
    material whose EOS takes the pressure from the thermal energy (ideal gas p = (γ-1)ρu, Tillotson).

    Names the body, the scenario key that set the quantity, its value and how many particles are affected.
    """
    def fail(mask: np.ndarray, quantity: str, values: np.ndarray, reason: str) -> None:
        i = int(np.flatnonzero(mask)[0])
        ib = int(body[i])
        b = scenario.bodies[ib]
        key = f"bodies.{ib}"
        if quantity == "u":
            key += ".pressure" if b.pressure is not None else (".layers" if b.layers and b.u == 0.0 else ".u")
            shown = b.pressure if b.pressure is not None else float(values[i])
        elif quantity == "rho":
            key += ".rho" if b.rho is not None else ".material"
            shown = b.rho if b.rho is not None else float(values[i])
        else:
            key += ".shape"
            shown = float(values[i])
        raise ConfigError(source, key, shown, f"body {b.name!r}: {reason} ({int(mask.sum()):,} of its "
                                              f"particles, first: {quantity} = {float(values[i]):.6g})")

    for name, values, unit in (("rho", rho, "kg/m^3"), ("m", m, "kg")):
        bad = ~(np.isfinite(values) & (values > 0))
        if bad.any():
            fail(bad, name, values, f"initial {name} must be finite and > 0 {unit}")
    bad = ~np.isfinite(u)
    if bad.any():
        fail(bad, "u", u, "initial u must be finite")
    needs_u = np.array([mt.eos in _EOS_NEEDS_U for mt in materials])[material]
    bad = needs_u & (u < 0.0)
    if bad.any():
        eos = materials[int(material[np.flatnonzero(bad)[0]])].eos
        what = "negative pressure: the ideal gas has p = (gamma-1) rho u >= 0" if eos == "ideal_gas" \
            else f"the {eos} EOS needs u >= 0 J/kg"
        fail(bad, "u", u, f"initial u < 0 ({what})")


# ------------------------------------------------------------------------------------------ resume planning
@dataclass
class ResumePlan:
    """What ``--resume`` will do: the run's scenario before and after the allowed overrides."""

    run_dir: Path
    scenario: Scenario           # as it will continue
    started: Scenario            # as RUN_DIR/scenario.toml has it
    changes: list[tuple[str, object, object]]   # (key, before, after)


def _get(model, key: str):
    node = model
    for part in key.split("."):
        node = getattr(node, part)
    return node


def plan_resume(run_dir: str | Path, overrides: list[str] | None = None) -> ResumePlan:
    """Check that ``run_dir`` can be resumed and that ``overrides`` change only :data:`RESUME_KEYS` (another key
    given the value the run has is no change: a job script may pass its ``--set`` to every attempt)."""
    run_dir = Path(run_dir)
    scen_file = run_dir / "scenario.toml"
    if not run_dir.is_dir():
        raise RunDirError(f"run directory {run_dir} does not exist")
    if not scen_file.is_file() or not (run_dir / "checkpoint.h5").is_file():
        raise RunDirError(f"{run_dir} is not a resumable run directory (needs scenario.toml and "
                          "checkpoint.h5)")
    data = read_toml(scen_file)
    started = validate_scenario(copy.deepcopy(data), str(scen_file))
    for item in overrides or []:
        key = item.split("=", 1)[0].strip()
        if "=" in item and key not in RESUME_KEYS and validate_scenario(
                apply_overrides(copy.deepcopy(data), [item], str(scen_file)), str(scen_file)) != started:
            raise ConfigError(str(scen_file), key, parse_value(item.split("=", 1)[1]),
                              f"cannot change on --resume: the run continues with the physics, geometry and "
                              f"numerics it started with (allowed: {', '.join(RESUME_KEYS)}); start a new "
                              "run for this")
    scenario = validate_scenario(apply_overrides(data, overrides, str(scen_file)), str(scen_file))
    changes = [(k, _get(started, k), _get(scenario, k)) for k in RESUME_KEYS if _get(started, k) != _get(scenario, k)]
    return ResumePlan(run_dir, scenario, started, changes)


@dataclass
class RunSummary:
    run_dir: Path
    steps: int
    rejected: int
    rhs_evaluations: int
    wall_s: float
    n_particles: int
    t_end: float
    particle_steps_per_s: float
    conservation: dict[str, float] = field(default_factory=dict)
    outputs: int = 0
    session_steps: int = 0   # steps taken by this invocation (differs from ``steps`` after --resume)

    def lines(self) -> list[tuple[str, str]]:
        c = self.conservation
        return [
            ("output", str(self.run_dir)),
            ("particles", f"{self.n_particles:,}"),
            ("simulated time", f"{self.t_end:.6g} s"),
            ("steps", f"{self.steps:,} ({self.rejected} rejected, {self.rhs_evaluations:,} RHS evaluations)"),
            ("wall time", f"{self.wall_s:.1f} s"),
            ("particle-steps/s", f"{self.particle_steps_per_s:,.0f} (over the {self.session_steps:,} steps of this "
                                 "invocation)"),
            ("mass error", f"{c.get('mass', 0.0):.2e} (relative)"),
            ("momentum error", f"{c.get('momentum', 0.0):.2e} (relative to Σm|v|)"),
            ("angular momentum error", f"{c.get('angular_momentum', 0.0):.2e} (relative to Σm|r×v|)"),
            ("energy error", f"{c.get('energy', 0.0):.2e} (relative to max(|E₀|, E_kin,0 + E_int,0))"),
            ("snapshots", f"{self.outputs}"),
        ]


class Runner:
    """Runs a scenario into a run directory, with outputs, checkpoints and resume."""

    def __init__(self, scenario: Scenario, run_dir: Path, source: str | None = None,
                 checkpoint_wall: float = 600.0) -> None:
        self.scenario = scenario
        self.run_dir = Path(run_dir)
        self.source = source
        self.sim = Simulation(scenario, source=source)
        self.checkpoint_wall = checkpoint_wall
        self.output_origin: tuple[int, float] = (0, 0.0)   # output k is at t0 + (k - k0) * interval
        self._schedule()
        self.next_output = 0
        self.log: ConservedLog | None = None
        self.initial: dict[str, float] | None = None
        self.scales: dict[str, float] = {}
        self.notes: list[str] = []   # one-line remarks for the user (damaged snapshots moved, resume changes)
        self.checkpointed: tuple[float, int] | None = None   # (t, step) of the checkpoint on disk
        self.stopped_in_a_step = False   # StoppedBeforeAStep: the state in memory may be half a step on
        #: how to go on after a failed write, for the message (the pipeline resumes its own run)
        self.continue_hint = f"continue with 'taisph run --resume {self.run_dir}'"

    def _schedule(self) -> None:
        sim_cfg = self.scenario.simulation
        self.output_interval = sim_cfg.output_interval or sim_cfg.end_time / 10.0
        k0, t0 = self.output_origin
        self.n_outputs = max(1, k0 + int(math.ceil((sim_cfg.end_time - t0) / self.output_interval - 1e-9)))

    def output_time(self, index: int) -> float:
        k0, t0 = self.output_origin
        return min(self.scenario.simulation.end_time, t0 + (index - k0) * self.output_interval)

    # ------------------------------------------------------------------ construction
    @classmethod
    def fresh(cls, path: str | Path, run_dir: str | Path | None = None, overrides: list[str] | None = None,
              overwrite: bool = False, arch: str | None = None, scenario: Scenario | None = None,
              max_particles: int | None = DEFAULT_MAX_PARTICLES) -> Runner:
        """A new run of the scenario file ``path`` (or of ``scenario``, already loaded from it) into
        ``run_dir``.  Everything is validated and built before the run directory is touched: a scenario that
        fails leaves an existing run as it was (also with ``overwrite``) and creates no empty directory."""
        if scenario is None:
            extra = list(overrides or [])
            if arch:
                extra.append(f"runtime.arch={arch}")
            scenario = load_scenario(path, extra)
        run_dir = run_dir_of(scenario, run_dir)
        if run_dir.exists() and not run_dir.is_dir():
            raise RunDirError(f"run directory {run_dir} is a file, not a directory: give another --out")
        existing = bool(entries(run_dir))
        if existing and not overwrite:
            if (run_dir / "checkpoint.h5").is_file():
                raise RunDirError(f"run directory {run_dir} is not empty: continue it with "
                                  f"'taisph run --resume {run_dir}', or pass --overwrite")
            raise RunDirError(f"run directory {run_dir} is not empty but holds no checkpoint (a run stopped "
                              "before its first output, or other files): pass --overwrite to start it again, "
                              "or give another --out")
        check_size(scenario, str(path), max_particles)
        runner = cls(scenario, run_dir, source=str(path))
        sim = runner.sim
        check_initial_state(sim.state.get("rho"), sim.state.get("u"), sim.state.get("m"), sim.state.get("body"),
                            sim.state.get("mat"), sim.materials, scenario, str(path))
        if scenario.relax is not None:
            # damped relaxation of a self-gravitating body before t = 0 (fresh runs only; a resumed run
            # continues from its checkpoint, which holds the relaxed state)
            relax_if_requested(runner.sim)   # keeps its report as runner.sim.relax_report
        # only now, with the new run built, does the old one go: everything derived from it, so that no
        # later stage mixes old tables with new snapshots.  Under the directory's lock (taisph.io.lock): the
        # check above is made again, as another process may have started a run in it since
        with exclusive(run_dir):
            existing = bool(entries(run_dir))
            if existing and not overwrite:
                raise RunDirError(f"run directory {run_dir} is not empty: another process started a run in it "
                                  f"just now; continue it with 'taisph run --resume {run_dir}' once it ends")
            if existing:
                _remove_outputs(run_dir)
            try:
                run_dir.mkdir(parents=True, exist_ok=True)   # made by the lock, unless it goes unlocked
                atomic_write_text(run_dir / "scenario.toml", scenario_to_toml(scenario))
                runner.log = ConservedLog(run_dir / "conserved.csv", COLUMNS)
                runner._output()
            except OSError as exc:
                if not existing:
                    _remove_outputs(run_dir)
                again = "nothing was kept: run the same command again" if not existing else \
                    "run it again with --overwrite"
                raise WriteError(f"cannot write the run directory {run_dir}: {exc.strerror or exc}"
                                  f"{f' ({exc.filename})' if exc.filename else ''}; {again} once the file "
                                  "system takes it") from None
            except BaseException:
                if not existing:
                    _remove_outputs(run_dir)
                raise
        return runner

    @classmethod
    def resume(cls, run_dir: str | Path, overrides: list[str] | None = None,
               plan: ResumePlan | None = None) -> Runner:
        """Continue the run in ``run_dir`` from its checkpoint.  ``overrides`` may change only
        :data:`RESUME_KEYS` (``plan``: the result of :func:`plan_resume`, if the caller made it already).
        Snapshots that cannot be read are moved to ``snapshots/damaged/`` (see :attr:`notes`)."""
        plan = plan or plan_resume(run_dir, overrides)
        run_dir = plan.run_dir
        scen_file = run_dir / "scenario.toml"
        scenario = plan.scenario
        runner = cls(scenario, run_dir, source=str(scen_file))
        with exclusive(run_dir):   # taisph.io.lock: no other process writes it meanwhile
            arrays, meta = read_checkpoint(run_dir / "checkpoint.h5")
            runner.sim.restore(arrays, meta["simulation"])
            runner.checkpointed = (runner.sim.t, runner.sim.step_count)
            runner.next_output = int(meta["next_output"])
            runner.initial = meta.get("initial")
            runner.scales = meta.get("scales", {})
            origin = meta.get("output_origin")
            runner.output_origin = (int(origin[0]), float(origin[1])) if origin else (0, 0.0)
            t = runner.sim.t
            changed = {k for k, _, _ in plan.changes}
            if "simulation.end_time" in changed and scenario.simulation.end_time <= t * (1 + 1e-12):
                raise ConfigError(str(scen_file), "simulation.end_time", scenario.simulation.end_time,
                                  f"the run is already at t = {t:.6g} s: give a later end time")
            if "simulation.output_interval" in changed:   # the new interval counts from now, no index gaps
                runner.output_origin = (runner.next_output - 1, t)
            runner._schedule()
            moved = move_damaged_snapshots(run_dir)
            k = runner.next_output - 1
            last = snapshot_path(run_dir, k)
            rewrite = k >= 0 and meta.get("written_with_output") == k and not last.exists()
            for old, new, why in moved:
                lost = "written again from the checkpoint, which holds its state" if rewrite and old == last else \
                    "its output is lost, the run continues from its checkpoint"
                runner.notes.append(f"snapshot {old} is damaged ({why}): moved to {new}; {lost}")
            if rewrite:   # the checkpoint was written with this output: the same snapshot, to the last bit
                write_snapshot(run_dir, k, runner.sim.arrays(), runner.sim.attrs())
                write_xdmf(run_dir)
            if plan.changes:
                atomic_write_text(scen_file, scenario_to_toml(scenario))
                runner.notes.append("changed on resume: " + ", ".join(f"{k} {a} -> {b}" for k, a, b in plan.changes))
            _append_resume_log(run_dir, t, runner.sim.step_count, plan.changes)
            runner.log = ConservedLog(run_dir / "conserved.csv", COLUMNS, resume=True)
            runner.log.truncate_after(t * (1 + 1e-12))
        return runner

    # ------------------------------------------------------------------ outputs
    def _output(self) -> None:
        """Output ``next_output``: its row of the conservation log, its snapshot, the checkpoint, the XDMF index,
        in this order; after each of the first three a :func:`taisph.io.atomic.fault_point`
        ``output:<k>:logged``, ``…:snapshot``, ``…:checkpoint`` (tests/test_pipeline_faults.py).

        The row comes before the snapshot: a run whose last snapshot is at the end time counts as finished
        (a rerun reuses it), so that snapshot must never be on disk without its row (a kill between the
        two left the log one row short, and a reused run reported another energy error).  A row without
        its snapshot is dropped by the resume (:meth:`ConservedLog.truncate_after`)."""
        sim = self.sim
        k = self.next_output
        # first: where the integrator keeps no rates, the energy's gravity solve at the output's positions
        # replaces a_grav of the step's last stage, so that the snapshot shows the a_grav of its own x and the
        # checkpoint holds it too (a resume can write this snapshot again; restart.SHOWN)
        row = sim.conserved()
        if self.initial is None:
            self.initial = {k: float(v) for k, v in row.items()}
            st = sim.state
            m, x, v = st.get("m"), st.get("x"), st.get("v")
            x3 = np.zeros((sim.n, 3))
            v3 = np.zeros((sim.n, 3))
            x3[:, : sim.dim], v3[:, : sim.dim] = x, v
            self.scales = {
                "momentum": float((m * np.linalg.norm(v3, axis=1)).sum()),
                "angular_momentum": float((m * np.linalg.norm(np.cross(x3, v3), axis=1)).sum()),
                "energy": float(max(abs(row["e_total"]), row["e_kin"] + abs(row["e_int"]))),
            }
        self.log.append(row)
        fault_point(f"output:{k}:logged")
        write_snapshot(self.run_dir, k, sim.arrays(), sim.attrs())
        fault_point(f"output:{k}:snapshot")
        self.next_output += 1
        self._checkpoint(with_output=True)
        fault_point(f"output:{k}:checkpoint")
        write_xdmf(self.run_dir)

    def _checkpoint(self, with_output: bool = False) -> None:
        """``with_output``: written with the snapshot just written, whose state it holds (a resume that finds
        that snapshot damaged writes it again)."""
        meta = {"simulation": self.sim.checkpoint_meta(), "next_output": self.next_output,
                "initial": self.initial, "scales": self.scales, "output_origin": list(self.output_origin),
                "written_with_output": self.next_output - 1 if with_output else None}
        write_checkpoint(self.run_dir / "checkpoint.h5", self.sim.checkpoint_arrays(), meta)
        self.checkpointed = (self.sim.t, self.sim.step_count)
        self._last_ckpt_wall = time.monotonic()
        stops.checkpoint_written()

    @property
    def checkpoint_t(self) -> float:
        """The time of the checkpoint on disk, where a stopped run goes on from (``sim.t`` if none is written
        yet): a run stopped in the middle of a step (:class:`StoppedBeforeAStep`) is not at ``sim.t``."""
        return self.checkpointed[0] if self.checkpointed is not None else self.sim.t

    def conservation_errors(self) -> dict[str, float]:
        row = self.sim.conserved()
        ini = self.initial or row
        sc = self.scales or {}

        def rel(diff: float, scale: float) -> float:
            return diff / scale if scale > 0 else diff

        dp = math.sqrt(sum((row[k] - ini[k]) ** 2 for k in ("px", "py", "pz")))
        dl = math.sqrt(sum((row[k] - ini[k]) ** 2 for k in ("Lx", "Ly", "Lz")))
        return {
            "mass": rel(abs(row["mass"] - ini["mass"]), ini["mass"]),
            "momentum": rel(dp, sc.get("momentum", 0.0)),
            "angular_momentum": rel(dl, sc.get("angular_momentum", 0.0)),
            "energy": rel(abs(row["e_total"] - ini["e_total"]), sc.get("energy", 0.0)),
        }

    # ------------------------------------------------------------------ the loop
    def run(self, progress: bool = True) -> RunSummary:
        """Integrate to the end time, writing every output; returns the summary.  Holds the run directory's
        lock (:func:`taisph.io.lock.exclusive`) meanwhile: another process writing it raises
        :class:`taisph.errors.DirectoryInUse` before the first step."""
        if self.stopped_in_a_step:
            raise RunDirError(f"this run stopped in the middle of a step, and its state in memory is not that "
                              f"of a step: continue from its checkpoint, Runner.resume('{self.run_dir}') or "
                              f"'taisph run --resume {self.run_dir}'")
        # in a Dask task, its command's stop reaches the run (taisph.stops); it starts from its checkpoint or
        # its set-up, and each step and checkpoint is reported
        with exclusive(self.run_dir), stops.registered_run(saved=True):
            return self._run(progress)

    def _run(self, progress: bool) -> RunSummary:
        sim = self.sim
        end = self.scenario.simulation.end_time
        max_steps = self.scenario.simulation.max_steps
        dt_floor = self.scenario.integrator.dt_collapse * end
        wall0 = time.monotonic()
        steps0 = sim.step_count
        self._last_ckpt_wall = wall0
        reporter = _Progress(sim, end, enabled=progress)
        stop = _DeferredStop(nothing_to_save=lambda: self.checkpointed is not None
                             and self.checkpointed[1] == sim.step_count)
        try:
            with reporter, stop:
                stop.check()   # a Ctrl-C of the set-up: stop before the first step
                while self.next_output <= self.n_outputs and sim.step_count < max_steps:
                    t_out = self.output_time(self.next_output)

                    def callback(s, t_out=t_out):
                        stops.step_taken()
                        reporter.update()
                        if float(s.dt_limits.min()) < dt_floor:
                            raise StateError(_collapse_message(s, dt_floor, end))
                        if time.monotonic() - self._last_ckpt_wall > self.checkpoint_wall:
                            self._checkpoint()
                        stop.check()   # Ctrl-C / SIGTERM: stop here, between two complete steps

                    sim.advance_to(t_out, max_steps=max_steps - sim.step_count, callback=callback)
                    if sim.t < t_out:
                        break
                    self._output()
                    reporter.output(self.next_output - 1)
        except StateError as exc:
            bad = self.run_dir / "failed_state.h5"
            _write_failed(bad, sim)
            raise StateError(f"{exc}; the state at failure is in {bad}, the last good snapshot is "
                             f"{snapshot_path(self.run_dir, self.next_output - 1)}") from None
        except StoppedBeforeAStep:   # the state may be half a step on: the checkpoint on disk is the run's
            self.stopped_in_a_step = True
            raise
        except (KeyboardInterrupt, stops.Stopped):
            self._checkpoint()
            raise
        except OSError as exc:   # a full disk, a quota, a failing device: every file written so far is whole
            kept = "" if self.checkpointed is None else \
                f" at t = {self.checkpointed[0]:.6g} s (step {self.checkpointed[1]})"
            raise WriteError.of(exc, f"to {self.run_dir}", f"the run directory keeps its last checkpoint{kept} "
                                f"and every file written before, each whole: free space, then "
                                f"{self.continue_hint}") from exc
        wall = time.monotonic() - wall0
        steps = sim.step_count - steps0
        return RunSummary(run_dir=self.run_dir, steps=sim.step_count, rejected=sim.rejected,
                          rhs_evaluations=sim.rhs_count, wall_s=wall, n_particles=sim.n, t_end=sim.t,
                          particle_steps_per_s=sim.n * steps / wall if wall > 0 else 0.0,
                          conservation=self.conservation_errors(), outputs=self.next_output, session_steps=steps)


class StoppedBeforeAStep(KeyboardInterrupt):
    """A stop signal reached a run that had taken no step since its checkpoint: the run stopped at once, and
    the checkpoint on disk is its state (:class:`_DeferredStop`)."""


class _DeferredStop:
    """SIGINT, SIGTERM and SIGHUP (:func:`taisph.interrupts.stop_signals`) during a run only set a flag; the
    run stops at the next step boundary.

    A KeyboardInterrupt raised between two kernel launches of a step would leave the state half-updated
    (the arrays of the start of the step swapped, the corrector not applied) and the checkpoint written on
    the way out would hold that state.  With the flag the checkpoint is always of a complete step, and
    SIGTERM (what batch schedulers send at the time limit) stops a run the same way as Ctrl-C.  Only in
    the main thread (Python delivers signals there); elsewhere signals behave as before.

    A run with no step taken since its checkpoint (``nothing_to_save``) has nothing the next step boundary
    would keep: it stops at once, :class:`StoppedBeforeAStep`, and writes no checkpoint.  Its first step can
    be far: it compiles the run's kernels, with Taichi's kernel cache cold (a fresh installation) ~8 s for
    the Sod tube and over 25 s for a loop collision on two loaded cores.  Before, Ctrl-C waited for that
    (8.4 s for the Sod tube; 0.5 s now).  The handler runs between two Python bytecodes only: a single
    Taichi call that compiles holds it off until it returns.
    """

    def __init__(self, nothing_to_save: Callable[[], bool] = lambda: False) -> None:
        self.received: int | None = None
        self._old: dict = {}
        self._nothing_to_save = nothing_to_save

    def __enter__(self) -> _DeferredStop:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, *interrupts.stop_signals()):
                self._old[sig] = signal.signal(sig, self._handler)
            if interrupts.startup.take():   # a Ctrl-C of the set-up that a library swallowed (taisph.interrupts)
                self.received = signal.SIGINT
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()

    def _handler(self, signum, frame) -> None:
        self.received = signum
        if self._nothing_to_save():
            raise StoppedBeforeAStep(signal.Signals(signum).name)

    def check(self) -> None:
        if self.received is not None:
            raise KeyboardInterrupt(signal.Signals(self.received).name)
        if stops.stop_requested():   # outside the main thread: the command or the worker process stops
            raise stops.Stopped("the run was asked to stop; its checkpoint is written")


def _append_resume_log(run_dir: Path, t: float, step: int, changes) -> None:
    """One ``[[resume]]`` table per resume in ``RUN_DIR/resume_log.toml`` (written atomically, earlier
    entries kept): when (UTC), the run's time and step, and each changed key with its old and new value."""
    path = run_dir / "resume_log.toml"
    before = path.read_text(encoding="utf-8") if path.is_file() else ""
    entry = {"when": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "t": float(t), "step": int(step),
             "changes": {k: {"before": a, "after": b} for k, a, b in changes if a is not None and b is not None}}
    for k, a, b in changes:   # a value set or removed (None has no TOML form): recorded as text
        if a is None or b is None:
            entry["changes"][k] = {"before": str(a), "after": str(b)}
    atomic_write_text(path, before + "\n" + tomli_w.dumps({"resume": [entry]}))


def _limiting_particle(sim, criterion: str) -> int:
    """Index of the particle that sets the step of ``criterion`` (the expressions of
    :func:`taisph.integrate.timestep.timestep`; for u and S the sound-speed scale is the local c², so the
    particle is the one changing fastest relative to its value)."""
    st = sim.state
    get = st.get
    h, c = get("sml"), get("cs")
    tiny = 1e-300
    if criterion == "courant":
        vis = sim.scenario.sph.viscosity
        return int(np.argmin(h / (c + 1.2 * (vis.alpha * c + vis.beta * get("max_mu")) + tiny)))
    if criterion == "force":
        a = np.linalg.norm(get("dvdt").reshape(sim.n, -1), axis=1)
        return int(np.argmax(a / h))
    if criterion == "rho":
        return int(np.argmax(np.abs(get("drho")) / (get("rho") + tiny)))
    if criterion == "u":
        return int(np.argmax(np.abs(get("du")) / (np.abs(get("u")) + c * c + tiny)))
    if criterion == "S":
        ds = np.abs(get("dS").reshape(sim.n, -1)).max(axis=1)
        s_ = np.abs(get("S").reshape(sim.n, -1)).max(axis=1)
        return int(np.argmax(ds / (s_ + get("rho") * c * c + tiny)))
    if criterion == "sml":
        return int(np.argmax(np.abs(get("dsml")) / h))
    return int(np.argmax(np.maximum(get("ddamage_root"), np.abs(get("dalpha_p")) / (get("alpha_p") - 0.99))))


def _collapse_message(sim, floor: float, end: float) -> str:
    criterion = sim.dt_limiter
    i = _limiting_particle(sim, criterion)
    x = sim.state.get("x").reshape(sim.n, -1)[i]
    pid = int(sim.state.get("pid")[i])
    body = sim.body_names[int(sim.state.get("body")[i])]
    where = ", ".join(f"{v:.6g}" for v in x)
    return (f"time step collapsed at t = {sim.t:.6g} s (step {sim.step_count}): the stable step "
            f"{float(sim.dt_limits.min()):.3g} s is below integrator.dt_collapse x end_time = {floor:.3g} s, "
            f"limited by the {criterion} criterion at particle {pid} (body {body!r}) at x = ({where}) m, "
            f"rho = {float(sim.state.get('rho')[i]):.6g}, u = {float(sim.state.get('u')[i]):.6g}, "
            f"p = {float(sim.state.get('p')[i]):.6g}")


def _write_failed(path: Path, sim) -> None:
    with hdf5.write_file(path) as f:
        for k, v in sim.state.to_numpy().items():
            f.create_dataset(k, data=v)
        f.attrs["time"] = sim.t
        f.attrs["step"] = sim.step_count


class _Progress:
    """Live progress: simulated time / end time, step, dt, N, wall-clock rate and time left."""

    def __init__(self, sim, end: float, enabled: bool) -> None:
        # no stderr at all (a process started with it closed, outside the command line): no progress,
        # which print() would otherwise send to stdout
        self.sim, self.end, self.enabled = sim, end, enabled and sys.stderr is not None
        self.tty = self.enabled and sys.stderr.isatty()
        self.wall0 = time.monotonic()
        self.step0 = sim.step_count
        self.t0 = sim.t
        self._last = 0.0
        self._live = None

    def __enter__(self):
        if self.enabled and self.tty:
            # on stderr, the terminal self.tty looked at: stdout carries the summary (``> summary.txt``)
            self._live = Live(self._text(), console=Console(stderr=True), refresh_per_second=4, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc):
        if self._live is not None:
            self._live.update(self._text())
            self._live.__exit__(*exc)

    def _text(self) -> str:
        sim = self.sim
        wall = time.monotonic() - self.wall0
        steps = sim.step_count - self.step0
        rate = sim.n * steps / wall if wall > 0 else 0.0
        frac = (sim.t - self.t0) / max(self.end - self.t0, 1e-300)
        left = wall * (1 - frac) / frac if frac > 0 else float("nan")
        return (f"t = {sim.t:.4g} / {self.end:.4g} s ({100 * sim.t / self.end:5.1f} %)  step {sim.step_count:,}  "
                f"dt = {sim.last_dt:.3g} s ({sim.dt_limiter})  N = {sim.n:,}  {rate:,.0f} particle-steps/s  "
                f"wall {wall:.0f} s, ~{left:.0f} s left")

    def update(self) -> None:
        if self._live is not None and time.monotonic() - self._last > 0.25:
            self._live.update(self._text())
            self._last = time.monotonic()

    def output(self, index: int) -> None:
        if self.enabled and self._live is None:
            print(f"[output {index:3d}] {self._text()}", file=sys.stderr, flush=True)
