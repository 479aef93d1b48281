"""A run: a simulation with its run directory — outputs, checkpoints, resume, progress and summary.

Run directory (see the README's "Output" section)::

    RUN_DIR/scenario.toml      resolved scenario, every default filled in
    RUN_DIR/snapshots/         snap_00000.h5 ... one HDF5 file per output, run.xdmf for ParaView
    RUN_DIR/conserved.csv      time, step, n, mass, momentum, angular momentum, energies per output
    RUN_DIR/checkpoint.h5      the state at the last output (and every ``checkpoint_wall`` seconds)
    RUN_DIR/failed_state.h5    only if the state went bad: the state at that moment

Every file is written atomically (temporary file, then rename), so a run killed at any moment leaves
the last good snapshot and checkpoint, and ``taisph run --resume RUN_DIR`` continues from there to the
same result as a run straight through.
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
from rich.live import Live

from taisph.config import Scenario, load_scenario, scenario_to_toml
from taisph.config.loader import apply_overrides, read_toml, validate_scenario
from taisph.errors import RunDirError, StateError
from taisph.io import (
    ConservedLog,
    atomic_write_text,
    read_checkpoint,
    write_checkpoint,
    write_snapshot,
    write_xdmf,
)
from taisph.io.atomic import atomic_path
from taisph.io.conserved import DEFAULT_COLUMNS
from taisph.io.snapshots import snapshot_path
from taisph.setup.relax import relax_if_requested
from taisph.simulation import Simulation

COLUMNS = DEFAULT_COLUMNS   # time, step, n, mass, momentum, angular momentum, energies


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
        sim_cfg = scenario.simulation
        self.output_interval = sim_cfg.output_interval or sim_cfg.end_time / 10.0
        self.n_outputs = max(1, int(math.ceil(sim_cfg.end_time / self.output_interval - 1e-9)))
        self.next_output = 0
        self.log: ConservedLog | None = None
        self.initial: dict[str, float] | None = None
        self.scales: dict[str, float] = {}

    # ------------------------------------------------------------------ construction
    @classmethod
    def fresh(cls, path: str | Path, run_dir: str | Path | None = None, overrides: list[str] | None = None,
              overwrite: bool = False, arch: str | None = None) -> Runner:
        extra = list(overrides or [])
        if arch:
            extra.append(f"runtime.arch={arch}")
        scenario = load_scenario(path, extra)
        run_dir = Path(run_dir) if run_dir else Path("runs") / scenario.simulation.name
        if run_dir.exists() and any(run_dir.iterdir()):
            if not overwrite:
                raise RunDirError(f"run directory {run_dir} is not empty: continue it with "
                                  f"'taisph run --resume {run_dir}', or pass --overwrite")
            # everything derived from the old run goes, so no later stage mixes old tables with new snapshots
            for name in ("snapshots", "checkpoint.h5", "conserved.csv", "failed_state.h5", "scenario.toml",
                         "fragments", "nbody", "plots", "report.json", "pipeline.json"):
                p = run_dir / name
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
        run_dir.mkdir(parents=True, exist_ok=True)
        runner = cls(scenario, run_dir, source=str(path))
        if scenario.relax is not None:
            # damped relaxation of a self-gravitating body before t = 0 (fresh runs only; a resumed run
            # continues from its checkpoint, which holds the relaxed state)
            relax_if_requested(runner.sim)   # keeps its report as runner.sim.relax_report
        atomic_write_text(run_dir / "scenario.toml", scenario_to_toml(scenario))
        runner.log = ConservedLog(run_dir / "conserved.csv", COLUMNS)
        runner._output()
        return runner

    @classmethod
    def resume(cls, run_dir: str | Path, overrides: list[str] | None = None) -> Runner:
        run_dir = Path(run_dir)
        scen_file = run_dir / "scenario.toml"
        ckpt = run_dir / "checkpoint.h5"
        if not scen_file.is_file() or not ckpt.is_file():
            raise RunDirError(f"{run_dir} is not a resumable run directory (needs scenario.toml and "
                              "checkpoint.h5)")
        data = apply_overrides(read_toml(scen_file), overrides, str(scen_file))
        scenario = validate_scenario(data, str(scen_file))
        runner = cls(scenario, run_dir, source=str(scen_file))
        arrays, meta = read_checkpoint(ckpt)
        runner.sim.restore(arrays, meta["simulation"])
        runner.next_output = int(meta["next_output"])
        runner.initial = meta.get("initial")
        runner.scales = meta.get("scales", {})
        if overrides:
            atomic_write_text(scen_file, scenario_to_toml(scenario))
        runner.log = ConservedLog(run_dir / "conserved.csv", COLUMNS, resume=True)
        runner.log.truncate_after(runner.sim.t * (1 + 1e-12))
        return runner

    # ------------------------------------------------------------------ outputs
    def _output(self) -> None:
        sim = self.sim
        write_snapshot(self.run_dir, self.next_output, sim.arrays(), sim.attrs())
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
        self.next_output += 1
        self._checkpoint()
        write_xdmf(self.run_dir)

    def _checkpoint(self) -> None:
        meta = {"simulation": self.sim.checkpoint_meta(), "next_output": self.next_output,
                "initial": self.initial, "scales": self.scales}
        write_checkpoint(self.run_dir / "checkpoint.h5", self.sim.checkpoint_arrays(), meta)
        self._last_ckpt_wall = time.time()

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
        """Integrate to the end time, writing every output; returns the summary."""
        sim = self.sim
        end = self.scenario.simulation.end_time
        max_steps = self.scenario.simulation.max_steps
        wall0 = time.time()
        steps0 = sim.step_count
        self._last_ckpt_wall = wall0
        reporter = _Progress(sim, end, enabled=progress)
        stop = _DeferredStop()
        try:
            with reporter, stop:
                while self.next_output <= self.n_outputs and sim.step_count < max_steps:
                    t_out = min(end, self.next_output * self.output_interval)

                    def callback(s, t_out=t_out):
                        reporter.update()
                        if time.time() - self._last_ckpt_wall > self.checkpoint_wall:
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
        except KeyboardInterrupt:
            self._checkpoint()
            raise
        wall = time.time() - wall0
        steps = sim.step_count - steps0
        return RunSummary(run_dir=self.run_dir, steps=sim.step_count, rejected=sim.rejected,
                          rhs_evaluations=sim.rhs_count, wall_s=wall, n_particles=sim.n, t_end=sim.t,
                          particle_steps_per_s=sim.n * steps / wall if wall > 0 else 0.0,
                          conservation=self.conservation_errors(), outputs=self.next_output, session_steps=steps)


class _DeferredStop:
    """SIGINT and SIGTERM during a run only set a flag; the run stops at the next step boundary.

    A KeyboardInterrupt raised between two kernel launches of a step would leave the state half-updated
    (the arrays of the start of the step swapped, the corrector not applied) and the checkpoint written on
    the way out would hold that state.  With the flag the checkpoint is always of a complete step, and
    SIGTERM (what batch schedulers send at the time limit) stops a run the same way as Ctrl-C.  Only in
    the main thread (Python delivers signals there); elsewhere signals behave as before.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._old: dict = {}

    def __enter__(self) -> _DeferredStop:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()

    def _handler(self, signum, frame) -> None:
        self.received = signum

    def check(self) -> None:
        if self.received is not None:
            raise KeyboardInterrupt(signal.Signals(self.received).name)


def _write_failed(path: Path, sim) -> None:

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        for k, v in sim.state.to_numpy().items():
            f.create_dataset(k, data=v)
        f.attrs["time"] = sim.t
        f.attrs["step"] = sim.step_count


class _Progress:
    """Live progress: simulated time / end time, step, dt, N, wall-clock rate and time left."""

    def __init__(self, sim, end: float, enabled: bool) -> None:
        self.sim, self.end, self.enabled = sim, end, enabled
        self.tty = sys.stderr.isatty()
        self.wall0 = time.time()
        self.step0 = sim.step_count
        self.t0 = sim.t
        self._last = 0.0
        self._live = None

    def __enter__(self):
        if self.enabled and self.tty:
            self._live = Live(self._text(), refresh_per_second=4, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc):
        if self._live is not None:
            self._live.update(self._text())
            self._live.__exit__(*exc)

    def _text(self) -> str:
        sim = self.sim
        wall = time.time() - self.wall0
        steps = sim.step_count - self.step0
        rate = sim.n * steps / wall if wall > 0 else 0.0
        frac = (sim.t - self.t0) / max(self.end - self.t0, 1e-300)
        left = wall * (1 - frac) / frac if frac > 0 else float("nan")
        return (f"t = {sim.t:.4g} / {self.end:.4g} s ({100 * sim.t / self.end:5.1f} %)  step {sim.step_count:,}  "
                f"dt = {sim.last_dt:.3g} s ({sim.dt_limiter})  N = {sim.n:,}  {rate:,.0f} particle-steps/s  "
                f"wall {wall:.0f} s, ~{left:.0f} s left")

    def update(self) -> None:
        if self._live is not None and time.time() - self._last > 0.25:
            self._live.update(self._text())
            self._last = time.time()

    def output(self, index: int) -> None:
        if self.enabled and self._live is None:
            print(f"[output {index:3d}] {self._text()}", file=sys.stderr, flush=True)
