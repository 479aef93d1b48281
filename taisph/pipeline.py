"""The whole chain in one call: SPH run -> fragments -> hand-off -> REBOUND -> water report -> plots.

    from taisph.pipeline import run_pipeline
    result = run_pipeline("scenarios/wet_planetesimals.toml", system="early_disk", out_dir="runs/wet")
    print(result.table_text)

Stages and their files (all in the run directory, see the README's "Output" section):

=========  =====================================================  ==========================================
stage      writes                                                 reused when
=========  =====================================================  ==========================================
sph        scenario.toml, snapshots/, conserved.csv,              the last snapshot is at end_time (a run
           checkpoint.h5 (:class:`taisph.run.Runner`)             stopped earlier is resumed from its
                                                                  checkpoint)
fragments  fragments/fragments_NNNNN.{h5,csv}, aggregates_...,    its stamp matches: same snapshot (content
           summary_NNNNN.json, pipeline.json (stamp)              hash), linking length, exclusion
nbody      nbody/report.json, resolved.bin, perfect.bin,          its stamp matches: same fragment tables
           history_*.csv, pipeline.json (stamp)                   (hash), system, orbit, years, mass cut ...
report     report.json (all of the above in one JSON file)        always written
plots      plots/*.png (:mod:`taisph.plot`)                       always redrawn
=========  =====================================================  ==========================================

``redo=["fragments"]`` (CLI ``--redo fragments``) recomputes that stage and every later one. A stage
that runs makes the stamps of the later stages stale (their input hashes change), so nothing downstream
is reused by mistake.

Crash safety. The fragments and N-body stages write into a hidden temporary directory beside their final
one and commit it, stamp included, with :func:`taisph.io.atomic.atomic_directory`; a stamp lists every
output with its size and SHA-256 and is honoured only if all of them match (:func:`_valid_stamp`). A
pipeline killed at any point therefore leaves each stage either complete (old or new) or absent, never a
stamp beside another run's files; ``report.json`` is removed as soon as an earlier stage starts to rerun.
The SPH stage resumes from its checkpoint; the fragments and N-body stages restart. Ctrl-C and SIGTERM
raise :class:`PipelineStopped`, whose text is one line naming the stage and what a rerun does there.

Collision orbit. In order: the ``collision`` argument (``--collision`` has no CLI form; use the table),
``[pipeline] collision`` of the scenario, the system's ``[collision]``, and else the default of
:func:`default_collision_orbit`: the orbit of the embryo whose water mass fraction is closest to that of
the colliding pair (nearest the star among equals); that embryo is replaced by the fragments.

Settings, in order of precedence: the keyword arguments of :func:`run_pipeline` (the CLI's options), the
scenario's ``[pipeline]`` table (:class:`taisph.config.pipeline.PipelineConfig`), the defaults there.
"""

from __future__ import annotations

import functools
import json
import math
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from taisph.analysis.fragment_tables import read_fragment_tables, write_tables
from taisph.analysis.fragments import analyse_run, select_snapshot
from taisph.config import Scenario, load_scenario
from taisph.config.loader import read_toml, validate_scenario
from taisph.config.pipeline import PipelineConfig
from taisph.errors import ConfigError, RunDirError
from taisph.interrupts import terminate_as_interrupt
from taisph.io.atomic import atomic_directory, atomic_path, is_temp_file, recover_directory
from taisph.io.conserved import ConservedLog
from taisph.io.digest import file_sha256
from taisph.io.lock import entries, exclusive
from taisph.io.snapshots import list_snapshots, reached, read_snapshot_attrs, snapshot_index
from taisph.nbody import handoff, run_nbody
from taisph.nbody.report import report_text
from taisph.nbody.system import PRESET_DIR, CollisionOrbit, available_presets, load_system
from taisph.plot import plot_run
from taisph.run import Runner, run_dir_of

STAGES = ("sph", "fragments", "nbody", "plots")
STAMP = "pipeline.json"
REPORT = "report.json"


class PipelineStopped(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped :func:`run_pipeline`; ``str(exc)`` is the one line saying in which stage
    and what running the same command again will do (the CLI prints it and exits with 130)."""


def _stop_message(stage: str, run_dir: Path) -> str:
    """What a rerun does after a stop in ``stage`` (the SPH loop itself says it in :func:`_stage_sph`)."""
    if stage == "sph":
        if (run_dir / "checkpoint.h5").is_file():
            return ("stopped in the sph stage; the checkpoint is written: run the same command again to resume "
                    "the SPH run from it")
        if (run_dir / "scenario.toml").is_file():
            return ("stopped in the sph stage while the run was set up, before its first checkpoint: run the "
                    "same command with --redo sph to start it again")
        return "stopped in the sph stage before anything was written: run the same command again to start it"
    if stage == "fragments":
        return ("stopped in the fragments stage; its tables were being written aside and are not kept: run "
                "the same command again to find the fragments again (the SPH run is reused)")
    if stage == "nbody":
        return ("stopped in the nbody stage; its archives were being written aside and are not kept: run the "
                "same command again to restart the N-body integration from t = 0 (the SPH run and the fragment "
                "tables are reused)")
    return (f"stopped in the {stage} stage: run the same command again to reuse every stage and write the "
            "report and plots anew")


@contextmanager
def _stopped_in(stage: str, run_dir: Path) -> Iterator[None]:
    """Turn Ctrl-C / SIGTERM inside ``stage`` into :class:`PipelineStopped` with the stage's message."""
    try:
        yield
    except PipelineStopped:
        raise
    except KeyboardInterrupt:
        raise PipelineStopped(_stop_message(stage, run_dir)) from None


def _sigterm_stops(func):
    """Run ``func`` with SIGTERM (a batch scheduler's time limit) raising KeyboardInterrupt as Ctrl-C does
    (:func:`taisph.interrupts.terminate_as_interrupt`), so that every stage stops with its one line; the SPH
    run's own deferred handler (:class:`taisph.run.Runner`) takes over during its loop and restores this one."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with terminate_as_interrupt():
            try:
                return func(*args, **kwargs)
            except PipelineStopped:
                raise
            except KeyboardInterrupt:   # between two stages: nothing is half-written
                raise PipelineStopped("stopped outside the stages (nothing was being written): run the same "
                                      "command again to reuse the finished stages and run the others") from None

    return wrapper


@dataclass
class PipelineResult:
    """What :func:`run_pipeline` did and produced (paths are inside ``run_dir``)."""

    run_dir: Path
    report: dict                         # the content of report.json
    report_path: Path
    stages: dict[str, str]               # stage -> "ran" | "resumed" | "reused" | "skipped"
    wall_s: dict[str, float]             # stage -> seconds
    fragments_summary: dict              # taisph.analysis.fragments.summarise
    water_report: dict                   # taisph.nbody.report.water_report (nbody/report.json)
    plots: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def table_text(self) -> str:
        """The water-delivery table as plain text."""
        return report_text(self.water_report)


# --------------------------------------------------------------------------------------------------
# helpers


def _read_stamp(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _write_stamp(stage_dir: Path, stamp: dict, outputs: list[str]) -> None:
    """Write the stage's stamp into ``stage_dir`` (still the temporary directory): its inputs and, for each
    output file, the size and SHA-256 that :func:`_valid_stamp` checks before the stage is reused."""
    files = {}
    for name in outputs:
        p = stage_dir / name
        files[name] = {"size": p.stat().st_size, "sha256": file_sha256(p)}
    _write_json(stage_dir / STAMP, {**stamp, "outputs": files})


def _valid_stamp(stage_dir: Path, inputs: dict) -> dict | None:
    """The stage's stamp if it was made from ``inputs`` and every output it lists is there with the
    recorded size and checksum; else None (the stage runs again)."""
    stamp = _read_stamp(stage_dir / STAMP)
    if not isinstance(stamp, dict) or stamp.get("inputs") != inputs or not isinstance(stamp.get("outputs"), dict):
        return None
    for name, rec in stamp["outputs"].items():
        p = stage_dir / name
        try:
            if p.stat().st_size != rec["size"] or file_sha256(p) != rec["sha256"]:
                return None
        except (OSError, KeyError, TypeError):
            return None
    return stamp


def _write_json(path: Path, data: dict) -> None:
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        json.dump(data, f, indent=2, default=_json_default)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _sph_part(scenario: Scenario) -> dict:
    """The part of a resolved scenario that determines the SPH run (not [runtime], not [pipeline])."""
    data = scenario.model_dump(mode="json", exclude_none=True)
    data.pop("runtime", None)
    data.pop("pipeline", None)
    return data


def _first_difference(a, b, prefix: str = "") -> tuple[str, object, object] | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            d = _first_difference(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
            if d is not None:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _first_difference(x, y, f"{prefix}.{i}")
            if d is not None:
                return d
        return None
    return None if a == b else (prefix, a, b)


def resolve_system_path(system: str, scenario_file: Path | None) -> str:
    """A preset name stays as it is; a relative file path is taken relative to the scenario's folder
    (unless it exists relative to the working directory)."""
    if system in available_presets() and not system.endswith(".toml"):
        return system
    p = Path(system)
    if not p.is_absolute() and not p.exists() and scenario_file is not None:
        cand = Path(scenario_file).parent / p
        if cand.exists():
            return str(cand)
    return str(p)


def _system_fingerprint(system) -> dict:
    """Name, files and their hashes, seed: enough to tell whether the system changed."""
    files = [Path(system.source)] + [PRESET_DIR / f"{p}.toml" for p in system.presets]
    return {"name": system.name, "source": str(system.source), "seed": system.seed,
            "files": {str(f): file_sha256(f) for f in files if f.is_file()}}


# --------------------------------------------------------------------------------------------------
# the collision orbit


def default_collision_orbit(system, water_fraction: float):
    """The default place of the collision: the orbit of the system's embryo (``kind = "embryo"``; if
    there is none, any body that is not a giant) whose water mass fraction is closest to
    ``water_fraction`` (the colliding pair's), the one closest to the star (smallest a) among equals.
    That body is replaced by the fragments. Raises ConfigError if the system has no candidate."""
    cands = [b for b in system.bodies if b.kind == "embryo"] or [b for b in system.bodies if b.kind != "giant"]
    if not cands:
        raise ConfigError(system.source, "collision", None,
                          "the system has no embryo to put the collision on: give a [collision] table in the "
                          "system file or [pipeline] collision in the scenario")
    best = min(cands, key=lambda b: (round(abs(b.water_fraction - water_fraction), 12), b.a))
    return CollisionOrbit(body=best.name)


def _collision_orbit(collision, pcfg_collision, system, water_fraction: float, source: str | None):
    chosen, where = None, ""
    if collision is not None:
        chosen, where = collision, "collision (argument)"
    elif pcfg_collision is not None:
        chosen, where = pcfg_collision, "[pipeline] collision"
    if chosen is not None:
        if isinstance(chosen, CollisionOrbit):
            orbit = chosen
        else:
            try:
                orbit = CollisionOrbit.model_validate(dict(chosen))
            except ValidationError as exc:
                err = exc.errors()[0]
                key = ".".join(["pipeline.collision", *(str(p) for p in err.get("loc", ()))])
                raise ConfigError(source, key, chosen, err["msg"].removeprefix("Value error, ")) from None
        if orbit.body is not None and orbit.body not in system.names:
            raise ConfigError(source, "pipeline.collision.body", orbit.body,
                              f"no body of that name in system {system.name}; bodies: {system.names}")
        return orbit, where
    if system.collision is not None:
        return system.collision, f"[collision] of {system.source}"
    return default_collision_orbit(system, water_fraction), "default (embryo closest in water fraction)"


# --------------------------------------------------------------------------------------------------
# the stages


def _stage_sph(scenario_path: Path, scenario: Scenario, overrides: list[str], run_dir: Path, redo: bool,
               progress: bool, arch: str | None, log) -> tuple[str, dict]:
    end = scenario.simulation.end_time
    stored = run_dir / "scenario.toml"
    if not redo and stored.is_file():
        old = validate_scenario(read_toml(stored), str(stored))
        diff = _first_difference(_sph_part(old), _sph_part(scenario))
        resume_overrides: list[str] = []
        if diff is not None:
            key, was, now = diff
            extends = (key == "simulation.end_time" and isinstance(was, float) and isinstance(now, float)
                       and now > was)
            if not extends:
                raise RunDirError(f"{run_dir} holds a run of another scenario ({key} = {was!r} there, "
                                  f"{now!r} now): use --redo sph to replace it, or another --out")
            if _first_difference({**_sph_part(old), "simulation": {**_sph_part(old)["simulation"],
                                                                    "end_time": now}},
                                 _sph_part(scenario)) is not None:
                raise RunDirError(f"{run_dir} holds a run of another scenario (besides end_time): use --redo "
                                  "sph to replace it, or another --out")
            resume_overrides = [f"simulation.end_time={now!r}"]
        if not resume_overrides and reached(run_dir, end):
            log(f"sph: reused ({run_dir} holds a finished run, t = {end:g} s)")
            return "reused", {}
        if (run_dir / "checkpoint.h5").is_file():
            runner = Runner.resume(run_dir, resume_overrides)
            log(f"sph: resuming {run_dir} at t = {runner.sim.t:.6g} s of {end:g} s")
            state = "resumed"
        else:
            raise RunDirError(f"{run_dir} has a scenario.toml but no checkpoint.h5: use --redo sph")
    else:
        if not redo and entries(run_dir):
            raise RunDirError(f"{run_dir} is not empty and holds no SPH run (no scenario.toml): use --redo sph "
                              "to write into it anyway, or another --out")
        runner = Runner.fresh(scenario_path, run_dir, overrides, overwrite=redo, arch=arch)
        log(f"sph: {runner.sim.n:,} particles, dim {runner.sim.dim}, to t = {end:g} s -> {run_dir}")
        state = "ran"
    (run_dir / REPORT).unlink(missing_ok=True)   # a report on disk always describes the stages on disk
    runner.continue_hint = "run the same command again to resume the SPH run from it"
    try:
        summary = runner.run(progress=progress)
    except KeyboardInterrupt:   # Runner.run wrote the checkpoint of the last complete step, or had it
        raise PipelineStopped(f"stopped in the sph stage at t = {runner.checkpoint_t:.6g} s of {end:g} s; the "
                              "checkpoint is written: run the same command again to resume the SPH run "
                              "from it") from None
    if summary.t_end < end * (1.0 - 1e-9):
        raise RunDirError(f"the SPH run stopped at t = {summary.t_end:.6g} s before end_time = {end:g} s "
                          f"(simulation.max_steps = {scenario.simulation.max_steps}); raise max_steps and run "
                          "the pipeline again to resume it")
    return state, {"steps": summary.steps, "wall_s": summary.wall_s,
                   "particle_steps_per_s": summary.particle_steps_per_s}


def _sph_report(run_dir: Path, scenario: Scenario, extra: dict) -> dict:
    snaps = list_snapshots(run_dir)
    attrs = read_snapshot_attrs(snaps[-1])
    out = {"scenario_name": scenario.simulation.name, "dim": scenario.simulation.dim,
           "n_particles": int(attrs.get("n_particles", 0)), "t_end_s": float(attrs.get("time", 0.0)),
           "steps": int(attrs.get("step", 0)), "snapshots": len(snaps),
           "gravity": bool(scenario.gravity.enabled), **extra}
    csv_path = run_dir / "conserved.csv"
    if csv_path.is_file():
        log = ConservedLog.read(csv_path)
        if len(log["time"]) > 1:
            e0, e1 = float(log["e_total"][0]), float(log["e_total"][-1])
            scale = max(abs(e0), float(log["e_kin"][0]) + abs(float(log["e_int"][0])))
            out["energy_error_rel"] = abs(e1 - e0) / scale if scale > 0 else abs(e1 - e0)
            out["mass_error_rel"] = abs(float(log["mass"][-1]) - float(log["mass"][0])) / float(log["mass"][0])
    return out


def _stage_fragments(run_dir: Path, pcfg: PipelineConfig, linking_length: float, exclude_damaged: bool,
                     redo: bool, log) -> tuple[str, Path, dict]:
    snap = select_snapshot(run_dir, pcfg.snapshot)
    tag = f"{snapshot_index(snap):05d}"
    out = run_dir / "fragments"
    h5 = out / f"fragments_{tag}.h5"
    inputs = {"snapshot": snap.name, "snapshot_sha256": file_sha256(snap), "linking_length": linking_length,
              "exclude_damaged": exclude_damaged, "h_rule": "mean"}
    recover_directory(out)
    stamp = None if redo else _valid_stamp(out, inputs)
    if stamp is not None and h5.name in stamp["outputs"] and f"summary_{tag}.json" in stamp["outputs"]:
        summary = json.loads((out / f"summary_{tag}.json").read_text())
        log(f"fragments: reused ({h5})")
        return "reused", h5, summary
    log(f"fragments: finding fragments and aggregates in {snap}")
    (run_dir / REPORT).unlink(missing_ok=True)   # a report on disk always describes the stages on disk
    res = analyse_run(run_dir, snapshot_index(snap), linking_length, exclude_damaged=exclude_damaged,
                      write=False)
    # the tables of other snapshots (``taisph fragments RUN_DIR --snapshot K``) are kept
    with atomic_directory(out, keep_others=True) as tmp:
        files = write_tables(tmp, tag, res.fragments, res.aggregates, res.summary)
        _write_stamp(tmp, {"stage": "fragments", "inputs": inputs}, [p.name for p in files.values()])
    log(f"fragments: {res.summary['n_fragments']} fragments, {res.summary['n_aggregates']} bound aggregates "
        f"at t = {res.summary['time']:.6g} s ({h5})")
    return "ran", h5, res.summary


def _stage_nbody(run_dir: Path, fragments_h5: Path, system, orbit, where: str, pcfg: PipelineConfig,
                 years: float, mass_cut: float, redo: bool, log, notes: list[str]) -> tuple[str, dict]:
    out = run_dir / "nbody"
    table, _ = read_fragment_tables(fragments_h5, pcfg.handoff)
    inputs = {"fragments": fragments_h5.name, "fragments_sha256": file_sha256(fragments_h5),
              "handoff": pcfg.handoff, "system": _system_fingerprint(system),
              "collision": orbit.model_dump(), "collision_from": where, "nbody_years": years,
              "mass_cut_kg": mass_cut, "integrator": pcfg.integrator, "n_samples": pcfg.n_samples,
              "perfect_merging": pcfg.perfect_merging, "density": pcfg.density}
    report_path = out / REPORT
    recover_directory(out)
    stamp = None if redo else _valid_stamp(out, inputs)
    if stamp is not None and REPORT in stamp["outputs"]:
        log(f"nbody: reused ({report_path})")
        notes.extend(stamp.get("notes", []))
        return "reused", json.loads(report_path.read_text())
    stage_notes = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        setup = handoff(table, system, orbit, mass_cut, density=pcfg.density)
    for w in caught:
        stage_notes.append(f"hand-off: {w.message}")
    el = setup.collision_elements
    log(f"nbody: {len(setup.fragment_names)} {pcfg.handoff} >= {mass_cut:.3g} kg handed into {system.name} "
        f"on a = {el['a']:.4g} au, e = {el['e']:.3g} ({where}"
        + (f"; replaces {setup.replaced_body}" if setup.replaced_body else "") + f"); {years:g} yr")
    for n in stage_notes:
        log(f"  note: {n}")
    (run_dir / REPORT).unlink(missing_ok=True)   # a report on disk always describes the stages on disk
    # everything is written into a temporary directory and committed with its stamp at the end: a run
    # stopped half-way leaves the previous nbody/ (or none), never its own partial archives
    with atomic_directory(out) as tmp:
        result = run_nbody(setup, years, tmp, pcfg.integrator, perfect_merging=pcfg.perfect_merging,
                           n_samples=pcfg.n_samples)
        water = json.loads(result.report_path.read_text())
        for rec in (water.get("resolved"), water.get("perfect_merging")):
            if isinstance(rec, dict) and rec.get("archive"):   # the archives' paths after the commit
                rec["archive"] = str(out / Path(rec["archive"]).name)
        _write_json(tmp / REPORT, water)
        _write_stamp(tmp, {"stage": "nbody", "inputs": inputs, "notes": stage_notes},
                     sorted(p.name for p in tmp.iterdir() if p.is_file() and not is_temp_file(p)))
    notes.extend(stage_notes)
    return "ran", water


# --------------------------------------------------------------------------------------------------
# the pipeline


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


@_sigterm_stops
def run_pipeline(
    scenario: str | Path,
    system: str | Path | None = None,
    out_dir: str | Path | None = None,
    *,
    overrides: Sequence[str] | None = None,
    nbody_years: float | None = None,
    mass_cut: float | None = None,
    collision=None,
    redo: Sequence[str] | str | None = None,
    linking_length: float | None = None,
    exclude_damaged: bool | None = None,
    plots: bool = True,
    progress: bool = False,
    arch: str | None = None,
    log: Callable[[str], None] | None = _stderr,
) -> PipelineResult:
    """Run (or resume) every stage of the pipeline for ``scenario`` into ``out_dir``.

    ``system``: a preset name (``taisph.nbody.available_presets()``) or a system TOML file; default the
    scenario's ``[pipeline] system``, else ``"early_disk"``. ``out_dir``: the run directory (default
    ``runs/<simulation.name>``). ``overrides``: ``key.path=value`` strings as for ``taisph run --set``.
    ``nbody_years`` (yr), ``mass_cut`` (kg), ``collision`` (a :class:`taisph.nbody.CollisionOrbit` or
    dict), ``linking_length`` (h), ``exclude_damaged`` override the ``[pipeline]`` table.
    ``redo``: stage names (``sph``, ``fragments``, ``nbody``) to recompute with every later stage.
    ``log``: a callable for progress lines (None: silent).
    """
    log = log or (lambda msg: None)
    scenario_path = Path(scenario)
    overrides = list(overrides or [])
    redo_set = {redo} if isinstance(redo, str) else set(redo or [])
    unknown = redo_set - set(STAGES)
    if unknown:
        raise ConfigError(None, "redo", sorted(unknown)[0], f"unknown stage; stages are {', '.join(STAGES)}")
    first = min((STAGES.index(s) for s in redo_set), default=len(STAGES))
    redo_from = {s for s in STAGES if STAGES.index(s) >= first}

    extra = overrides + ([f"runtime.arch={arch}"] if arch else [])
    cfg = load_scenario(scenario_path, extra)
    pcfg = cfg.pipeline or PipelineConfig()
    src = str(scenario_path)
    years = float(nbody_years if nbody_years is not None else pcfg.nbody_years)
    cut = float(mass_cut if mass_cut is not None else pcfg.mass_cut)
    if not (years > 0 and math.isfinite(years)):
        raise ConfigError(src, "pipeline.nbody_years", years, "must be a finite number > 0 (years)")
    if not (cut >= 0 and math.isfinite(cut)):
        raise ConfigError(src, "pipeline.mass_cut", cut, "must be a finite number >= 0 (kg)")
    b = float(linking_length if linking_length is not None else pcfg.linking_length)
    if not (b > 0 and math.isfinite(b)):
        raise ConfigError(src, "pipeline.linking_length", b, "must be a finite number > 0 (units of h)")
    excl = bool(exclude_damaged if exclude_damaged is not None else pcfg.exclude_damaged)
    run_dir = run_dir_of(cfg, out_dir)

    system_name = str(system) if system is not None else resolve_system_path(pcfg.system, scenario_path)
    spec = load_system(system_name)
    if collision is not None or pcfg.collision is not None:
        # an explicit orbit is checked now, not after the SPH run (only the default needs the fragments)
        _collision_orbit(collision, pcfg.collision, spec, 0.0, src)

    with exclusive(run_dir, what="pipeline run directory"):   # one process at a time (taisph.io.lock)
        stages: dict[str, str] = {}
        wall: dict[str, float] = {}
        notes: list[str] = []

        t0 = time.perf_counter()
        with _stopped_in("sph", run_dir):
            stages["sph"], sph_extra = _stage_sph(scenario_path, cfg, overrides, run_dir, "sph" in redo_from,
                                                  progress, arch, log)
        wall["sph"] = time.perf_counter() - t0
        # whatever the SPH stage did, the fragments stage checks the snapshot's hash against its stamp
        t0 = time.perf_counter()
        with _stopped_in("fragments", run_dir):
            stages["fragments"], frag_h5, frag_summary = _stage_fragments(run_dir, pcfg, b, excl,
                                                                          "fragments" in redo_from, log)
        wall["fragments"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        wf = frag_summary["total_water_mass"] / frag_summary["total_mass"] if frag_summary["total_mass"] > 0 else 0.0
        orbit, where = _collision_orbit(collision, pcfg.collision, spec, wf, src)
        with _stopped_in("nbody", run_dir):
            stages["nbody"], water = _stage_nbody(run_dir, frag_h5, spec, orbit, where, pcfg, years, cut,
                                                  "nbody" in redo_from, log, notes)
        wall["nbody"] = time.perf_counter() - t0

        with _stopped_in("report", run_dir):
            log(f"report: writing {run_dir / REPORT}" + (" and the plots" if plots else ""))
            report = {
                "taisph_pipeline": 1,
                "scenario": src,
                "run_dir": str(run_dir),
                "stages": stages,
                "wall_s": wall,
                "settings": {"system": system_name, "nbody_years": years, "mass_cut_kg": cut, "linking_length": b,
                             "exclude_damaged": excl, "handoff": pcfg.handoff, "collision": orbit.model_dump(),
                             "collision_from": where, "integrator": pcfg.integrator},
                "sph": _sph_report(run_dir, cfg, sph_extra),
                "fragments": frag_summary,
                "water": water,
                "notes": notes,
            }
            report_path = run_dir / REPORT
            _write_json(report_path, report)

            plot_files: list[Path] = []
            if plots:
                t0 = time.perf_counter()
                plot_files = plot_run(run_dir)
                wall["plots"] = time.perf_counter() - t0
                stages["plots"] = "ran"
                log(f"plots: {len(plot_files)} PNGs in {run_dir / 'plots'}")
            else:
                stages["plots"] = "skipped"
            report["stages"], report["wall_s"] = stages, wall
            report["plots"] = [str(p) for p in plot_files]
            _write_json(report_path, report)
        return PipelineResult(run_dir=run_dir, report=report, report_path=report_path, stages=stages, wall_s=wall,
                              fragments_summary=frag_summary, water_report=water, plots=plot_files, notes=notes)


__all__ = ["STAGES", "PipelineResult", "PipelineStopped", "default_collision_orbit", "read_fragment_tables",
           "resolve_system_path", "run_pipeline"]
