"""Generic tasks of the execution layer: plain functions of paths and plain values, run on any worker.

:func:`run_scenario` brings one scenario's run directory to its end time, whatever state it is in:

==========================================  =============================================================
run directory                               what happens (``state`` in the returned dict)
==========================================  =============================================================
absent or empty                             a fresh run (``"ran"``)
same scenario, checkpoint before end_time   resumed from ``checkpoint.h5`` (``"resumed"``): a task retried
                                            after its worker died continues where the checkpoint is
same scenario, extended ``end_time``        resumed to the new end time (``"resumed"``)
same scenario, a snapshot at end_time       nothing run; the stored summary (``"reused"``)
another scenario                            :class:`taisph.errors.RunDirError`, nothing touched
==========================================  =============================================================

"Same scenario" compares the resolved scenario (every default filled in) without ``[runtime]`` and
``[pipeline]``, which do not change the SPH result.  The summary of a finished run is stored as
``RUN_DIR/task.json`` so that reuse reads no snapshot; it is sealed with its SHA-256
(:mod:`taisph.io.json_seal`), and one that fails the seal is not reused: the run is resumed from its
checkpoint at its end instead, which gives the same summary but the wall times of this call.

The task does not initialise Taichi: on a Dask worker :class:`taisph.parallel.engine.TaichiRuntime` has
done it; in a plain process the caller (or the scenario's ``[runtime]`` table) does.
"""

from __future__ import annotations

import time
from pathlib import Path

from taisph.config import Scenario, load_scenario
from taisph.config.loader import read_toml, validate_scenario
from taisph.errors import RunDirError
from taisph.io.json_seal import read_sealed_cache, write_sealed_json
from taisph.io.lock import exclusive
from taisph.io.snapshots import reached
from taisph.run import Runner

SUMMARY = "task.json"
#: the keys of the stored summary (sealed: taisph.io.json_seal; a damaged one is not reused)
SUMMARY_KEYS = ("run_dir", "state", "t_end", "end_time", "complete", "steps", "n_particles", "snapshots",
                "sph_wall_s", "particle_steps_per_s", "conservation")


def _sph_part(scenario: Scenario) -> dict:
    data = scenario.model_dump(mode="json", exclude_none=True)
    data.pop("runtime", None)
    data.pop("pipeline", None)
    return data


def _differences(a, b, prefix: str = "") -> list[str]:
    """Dotted keys at which two nested dicts/lists differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in list(a) + [k for k in b if k not in a]:
            out += _differences(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += _differences(x, y, f"{prefix}.{i}")
        return out
    return [] if a == b else [prefix]


def run_scenario(scenario_path: str | Path, run_dir: str | Path, overrides: list[str] | None = None, *,
                 require_end: bool = True) -> dict:
    """Run, resume or reuse the run of ``scenario_path`` (with ``--set``-style ``overrides``) in ``run_dir``.

    Returns a plain dict: ``run_dir``, ``state`` (``ran``/``resumed``/``reused``), ``t_end`` (s, reached),
    ``end_time`` (s, asked), ``complete`` (``t_end`` reached ``end_time``), ``steps``, ``n_particles``,
    ``snapshots``, ``wall_s`` (this call), ``sph_wall_s`` (the integration of the call that finished
    it), ``particle_steps_per_s`` and ``conservation`` (relative errors of mass, momentum, angular
    momentum, energy, as :meth:`taisph.run.Runner.conservation_errors`).  With ``require_end`` a run
    that stops before ``end_time`` (``simulation.max_steps``) raises :class:`RunDirError`; without, its
    summary says ``complete = False`` and the run can be resumed later with a larger ``max_steps``.

    Where another process writes ``run_dir`` (the same collision of two campaigns sharing a collisions
    directory, a task Dask runs twice), this waits for it and then reuses or resumes its run
    (:func:`taisph.io.lock.exclusive`).
    """
    wall0 = time.perf_counter()
    scenario_path = Path(scenario_path)
    run_dir = Path(run_dir)
    with exclusive(run_dir, wait=True):   # a run another process writes (a shared collisions directory): wait
        return _run_scenario(scenario_path, run_dir, overrides, require_end, wall0)


def _run_scenario(scenario_path: Path, run_dir: Path, overrides: list[str] | None, require_end: bool,
                  wall0: float) -> dict:
    overrides = list(overrides or [])
    scenario = load_scenario(scenario_path, overrides)
    end = scenario.simulation.end_time
    stored = run_dir / "scenario.toml"
    resume_overrides: list[str] = []
    if stored.is_file():
        old = validate_scenario(read_toml(stored), str(stored))
        diff = _differences(_sph_part(old), _sph_part(scenario))
        if diff == ["simulation.end_time"] and end > old.simulation.end_time:
            resume_overrides = [f"simulation.end_time={end!r}"]
        elif "simulation.max_steps" in diff and set(diff) <= {"simulation.max_steps", "simulation.end_time"}:
            resume_overrides = [f"simulation.max_steps={scenario.simulation.max_steps}",
                                f"simulation.end_time={end!r}"]
        elif diff:
            raise RunDirError(f"{run_dir} holds a run of another scenario ({diff[0]} differs): remove it or "
                              "choose another run directory")
        summary_file = run_dir / SUMMARY
        finished = not resume_overrides and reached(run_dir, end)
        # a damaged summary is not reused: the run is resumed at its end, the same summary but the wall times
        summary = read_sealed_cache("run summary", summary_file, SUMMARY_KEYS) if finished else None
        if summary is not None:
            summary.update(state="reused", wall_s=time.perf_counter() - wall0, run_dir=str(run_dir))
            return summary
        if (run_dir / "checkpoint.h5").is_file():
            runner = Runner.resume(run_dir, resume_overrides)
            state = "resumed"
        else:   # stopped between writing scenario.toml and the first checkpoint: nothing to keep
            runner = Runner.fresh(scenario_path, run_dir, overrides, overwrite=True)
            state = "ran"
    else:
        runner = Runner.fresh(scenario_path, run_dir, overrides, overwrite=False)
        state = "ran"
    runner.continue_hint = "continue the sweep or the loop with its --resume, which resumes this run from there"
    result = runner.run(progress=False)
    complete = result.t_end >= end * (1.0 - 1e-9)
    summary = {"run_dir": str(run_dir), "state": state, "t_end": result.t_end, "end_time": end,
               "complete": complete, "steps": result.steps, "n_particles": result.n_particles,
               "snapshots": result.outputs, "sph_wall_s": result.wall_s,
               "particle_steps_per_s": result.particle_steps_per_s, "conservation": dict(result.conservation)}
    if complete:
        write_sealed_json(run_dir / SUMMARY, summary, indent=2)
    elif require_end:
        raise RunDirError(f"the run in {run_dir} stopped at t = {result.t_end:.6g} s before end_time = {end:g} s "
                          f"(simulation.max_steps = {scenario.simulation.max_steps}); run it again with a larger "
                          "max_steps to resume it")
    summary["wall_s"] = time.perf_counter() - wall0
    return summary


__all__ = ["SUMMARY", "run_scenario"]
