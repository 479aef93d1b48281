"""The ``taisph`` command line: a thin layer over the Python API.

    taisph run SCENARIO.toml [--out DIR] [--arch cpu|gpu|cuda|vulkan|metal] [--set key.path=value ...]
    taisph run --resume RUN_DIR [--set simulation.end_time=...]
    taisph validate SCENARIO.toml [--set ...]
    taisph materials [NAME ...]
    taisph fragments RUN_DIR [--snapshot N|last] [--linking-length B] [--exclude-damaged]
                     [--target BODY [--include-damaged] [--json]]
    taisph fragments SNAPSHOT.hdf5 [--format swift] [--linking-length B] [--out DIR] [--swift-material ID=NAME]
    taisph export-swift SCENARIO.toml OUT.hdf5 [--set ...] [--units SI|cgs|planetary|earth] [--box-size M]
    taisph pipeline SCENARIO.toml [--system SYSTEM.toml|PRESET] [--out DIR] [--set ...] [--nbody-years T]
                    [--mass-cut M] [--redo STAGE]
    taisph plot RUN_DIR|SWEEP_DIR
    taisph sweep SCENARIO.toml --vary key.path=v1,v2,... [--vary ...] | --grid FILE.csv   (taisph.campaign.cli)
    taisph qstar SCENARIO.toml --vary-projectile radius|speed --range LO,HI

Errors caused by input print one line (file, key, value, reason) and exit with status 2; so do
errors of the file system (a read-only or missing output directory, a name too long).  Ctrl-C exits
with status 130 and one line, at any moment: during start-up (imports, ``ti.init``) it is held until
start-up is done, so that it never lands inside the import of a compiled extension, and one that a library
swallows during set-up still stops the run before its first step (:mod:`taisph.interrupts`).  SIGTERM and
SIGHUP (a hung-up terminal; not under ``nohup``) stop a command as Ctrl-C does, and a terminal or reader
that went away never fails a command (:mod:`taisph.streams`).

Imports: this module imports only the standard library, :mod:`taisph.errors`, :mod:`taisph.interrupts`,
:mod:`taisph.streams` and
the light command modules at the top, so that ``taisph --help`` and one-line errors of the argument parser
are instant; each command imports what it needs (numpy, pydantic, h5py, and Taichi, whose import alone takes
about a second) inside its function.
No import here is inside a function to break a cycle.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from taisph import caches, streams
from taisph.campaign import cli as campaign_cli
from taisph.errors import TaisphError, WriteError, one_line
from taisph.evolve import cli as evolve_cli
from taisph.interrupts import startup as _startup


class UsageError(TaisphError):
    """A command line argparse refuses (unknown option, missing value ...): one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``error`` raises :class:`UsageError` (which :func:`main` prints as
    ``taisph: error: ...``, status 2) instead of printing the usage block and exiting.  Subcommand parsers
    are of the same class (``add_subparsers`` uses the parent's class)."""

    def error(self, message: str):
        hint = ""
        if "expected one argument" in message:
            hint = " (a value that starts with '-' is written --option=VALUE, e.g. --set=KEY=-1)"
        raise UsageError(f"{self.prog}: {message}{hint}; see '{self.prog} --help'")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="taisph", description="SPH for colliding solid, self-gravitating bodies")
    p.add_argument("--version", action="store_true", help="print the version and exit")
    sub = p.add_subparsers(dest="command")

    r = sub.add_parser("run", help="run a scenario (or resume a run directory)")
    r.add_argument("scenario", nargs="?", help="scenario TOML file")
    r.add_argument("--out", help="run directory (default runs/<simulation.name>)")
    r.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its checkpoint")
    r.add_argument("--arch", choices=["cpu", "gpu", "cuda", "vulkan", "metal"], help="Taichi backend")
    r.add_argument("--threads", type=int, help="CPU threads, >= 1 (default: every core this process may use)")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set setup.spacing=0.2 (repeatable); with --resume "
                        "only simulation.end_time, simulation.output_interval, simulation.max_steps, "
                        "runtime.threads")
    r.add_argument("--overwrite", action="store_true", help="replace the outputs of an existing run directory")
    r.add_argument("--max-particles", type=float, default=None, metavar="N",
                   help="refuse scenarios with more particles than this (default 2e7; inf: no count "
                        "limit, the memory check stays)")
    r.add_argument("--quiet", action="store_true", help="no progress display")

    v = sub.add_parser("validate", help="check a scenario file and print the resolved scenario")
    v.add_argument("scenario")
    v.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    v.add_argument("--max-particles", type=float, default=None, metavar="N",
                   help="refuse scenarios with more particles than this (default 2e7; inf: no count "
                        "limit, the memory check stays)")

    m = sub.add_parser("materials", help="table of the material library")
    m.add_argument("names", nargs="*")
    _add_pipeline_parsers(sub)
    evolve_cli.add_parser(sub)
    campaign_cli.add_parsers(sub)
    return p


def _add_pipeline_parsers(sub) -> None:
    """Parsers of ``fragments``, ``pipeline`` and ``plot``."""
    f = sub.add_parser("fragments", help="fragments and bound aggregates of a snapshot of a run directory "
                                         "(or of a SWIFT planetary snapshot file)")
    f.add_argument("run_dir", metavar="RUN_DIR|SNAPSHOT.hdf5")
    f.add_argument("--format", choices=["auto", "taisph", "swift"], default="auto",
                   help="a taisph run directory or a SWIFT snapshot file (default: recognised from the path)")
    f.add_argument("--out", metavar="DIR",
                   help="SWIFT snapshot: directory of the tables (default: fragments/ beside the file)")
    f.add_argument("--swift-material", action="append", default=[], metavar="ID=NAME",
                   help="SWIFT snapshot: name the SWIFT material ID after a taisph library material (its water "
                        "flag too), e.g. 190=ice for the custom Tillotson id export-swift gave to ice (repeatable)")
    f.add_argument("--snapshot", default="last", metavar="N|last", help="output index (default: the last)")
    f.add_argument("--linking-length", type=float, default=1.0, metavar="B",
                   help="friends-of-friends linking length in units of h (default 1)")
    f.add_argument("--exclude-damaged", action="store_true", help="leave fully damaged particles out")
    f.add_argument("--target", metavar="BODY",
                   help="report the fragments of this body as a laboratory would: masses over its mass, "
                        "speeds in its initial rest frame, cumulative distribution (damaged particles "
                        "excluded unless --include-damaged)")
    f.add_argument("--include-damaged", action="store_true",
                   help="with --target: link fully damaged particles too")
    f.add_argument("--json", action="store_true", help="with --target: print the result as JSON")

    x = sub.add_parser("export-swift", help="write a scenario's initial particles as SWIFT planetary initial "
                                            "conditions (HDF5)")
    x.add_argument("scenario", metavar="SCENARIO.toml")
    x.add_argument("out", metavar="OUT.hdf5")
    x.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (repeatable)")
    x.add_argument("--units", choices=["SI", "cgs", "planetary", "earth"], default="SI",
                   help="unit system of the file (default SI; planetary: 1e24 kg, 1e6 m, 1 s as SWIFT's examples)")
    x.add_argument("--box-size", type=float, metavar="M",
                   help="box edge, m (default 50 x the largest distance of a particle from the origin)")
    x.add_argument("--overwrite", action="store_true", help="replace OUT.hdf5 if it exists")

    q = sub.add_parser("pipeline", help="SPH run -> fragments -> N-body hand-off -> water report -> plots")
    q.add_argument("scenario", metavar="SCENARIO.toml")
    q.add_argument("--system", metavar="SYSTEM.toml|PRESET",
                   help="planetary system: a system file or a preset (default [pipeline] system, else early_disk)")
    q.add_argument("--out", help="run directory (default runs/<simulation.name>)")
    q.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (repeatable)")
    q.add_argument("--nbody-years", type=float, metavar="T", help="length of the N-body run, yr")
    q.add_argument("--mass-cut", type=float, metavar="M", help="kg: lighter fragments are not integrated")
    q.add_argument("--redo", action="append", default=[], metavar="STAGE",
                   choices=["sph", "fragments", "nbody"], help="recompute this stage and the later ones")
    q.add_argument("--arch", choices=["cpu", "gpu", "cuda", "vulkan", "metal"], help="Taichi backend")
    q.add_argument("--threads", type=int, help="CPU threads, >= 1 (default: every core this process may use)")
    q.add_argument("--quiet", action="store_true", help="no progress display")

    g = sub.add_parser("plot", help="PNG plots of a run directory (or of a sweep directory) into DIR/plots/")
    g.add_argument("run_dir", metavar="RUN_DIR|SWEEP_DIR")


def _init_runtime(scenario_runtime, arch: str | None, threads: int | None):
    from taisph import runtime

    rt = runtime.init(arch or scenario_runtime.arch, scenario_runtime.precision,
                      threads if threads is not None else scenario_runtime.threads)
    _startup.release()   # start-up is done: a Ctrl-C held until now stops the command here
    return rt


def _max_particles(value: float | None):
    from taisph.run import DEFAULT_MAX_PARTICLES

    if value is None:
        return DEFAULT_MAX_PARTICLES
    if not value >= 1:
        raise TaisphError(f"--max-particles {value:g}: must be >= 1")
    if value == float("inf"):   # no count limit; the memory check stays
        return None
    return int(value)


def cmd_run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from taisph.config import load_scenario
    from taisph.io.lock import exclusive
    from taisph.run import Runner, plan_resume, run_dir_of

    console = Console(stderr=True, soft_wrap=True)   # status lines stay one line (never wrapped at 80 columns)
    max_particles = _max_particles(args.max_particles)
    with contextlib.ExitStack() as held:
        if args.resume:
            for given, what in ((args.scenario, f"a scenario file ({args.scenario})"), (args.out, "--out"),
                                (args.overwrite, "--overwrite")):
                if given:
                    raise TaisphError(f"taisph run --resume {args.resume}: {what} cannot be given with --resume (a "
                                      "resumed run keeps RUN_DIR/scenario.toml; change only simulation.end_time, "
                                      "simulation.output_interval, simulation.max_steps or runtime.threads with --set)")
            plan = plan_resume(args.resume, args.overrides)
            held.enter_context(exclusive(plan.run_dir))   # one process at a time writes a run directory
            rt = _init_runtime(plan.scenario.runtime, args.arch, args.threads)
            runner = Runner.resume(args.resume, plan=plan)
            console.print(f"resuming {args.resume} at t = {runner.sim.t:.6g} s (step {runner.sim.step_count})",
                          markup=False)
        else:
            if not args.scenario:
                raise TaisphError("taisph run: give a SCENARIO.toml or --resume RUN_DIR")
            arch = [f"runtime.arch={args.arch}"] if args.arch else []
            scenario = load_scenario(args.scenario, args.overrides + arch)
            rt = _init_runtime(scenario.runtime, args.arch, args.threads)
            held.enter_context(exclusive(run_dir_of(scenario, args.out)))
            runner = Runner.fresh(args.scenario, args.out, args.overrides, overwrite=args.overwrite,
                                  arch=args.arch, scenario=scenario, max_particles=max_particles)
        for note in runner.notes:
            print(f"taisph: {note}", file=sys.stderr, flush=True)
        console.print(f"{runner.sim.n:,} particles, dim {runner.sim.dim}; {rt.describe()}", markup=False)
        rep = getattr(runner.sim, "relax_report", None)
        if rep is not None:
            state = "settled" if rep.settled else "NOT settled (raise relax.max_steps or lower relax.damping)"
            console.print(f"relaxation: {state} after {rep.steps} steps ({rep.time:.3g} s): max|v| = "
                          f"{rep.v_max:.3g} m/s = {rep.v_max / rep.v_ref:.2g} v_ref")
        try:
            summary = runner.run(progress=not args.quiet)
        except KeyboardInterrupt:
            console.print(f"stopped at t = {runner.checkpoint_t:.6g} s; the checkpoint is written: continue with "
                          f"'taisph run --resume {runner.run_dir}'", markup=False)
            return 130
        table = Table(title=f"taisph run {runner.scenario.simulation.name}: done", show_header=False)
        for k, v in summary.lines():
            table.add_row(k, v)
        Console().print(table)
        return 0


def _checked_scene(path: str, overrides: list[str], max_particles: int | None):
    """Load a scenario and build its materials and particles on the CPU, so that material, size, geometry
    and initial-state errors show before anything runs; returns (scenario, materials, scene)."""
    from taisph import runtime
    from taisph.config import load_scenario
    from taisph.run import check_initial_state, check_size
    from taisph.setup.scene import build_scene
    from taisph.simulation import scenario_materials

    scenario = load_scenario(path, overrides)
    if not runtime.is_initialised():   # (in-process callers, e.g. the tests, have their runtime already)
        runtime.init("cpu", scenario.runtime.precision)
    _startup.release()
    materials = scenario_materials(scenario, path)
    check_size(scenario, path, max_particles)
    scene = build_scene(scenario, materials, path)
    check_initial_state(scene.rho, scene.u, scene.m, scene.body, scene.material, materials, scenario, path)
    return scenario, materials, scene


def cmd_validate(args) -> int:
    from taisph.config import scenario_to_toml

    scenario, _, scene = _checked_scene(args.scenario, args.overrides, _max_particles(args.max_particles))
    print(scenario_to_toml(scenario))
    print(f"# {len(scene.m):,} particles", file=sys.stderr)
    print(f"# {args.scenario}: valid ({len(scenario.bodies)} bodies)", file=sys.stderr)
    return 0


def cmd_materials(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from taisph.materials.library import material_table

    _startup.release()
    rows = material_table(args.names or None, tables=True)
    table = Table(title="taisph material library")
    if rows:
        for key in rows[0]:
            table.add_column(key)
        for row in rows:
            table.add_row(*[_fmt(v) for v in row.values()])
    Console(width=200).print(table)
    return 0


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "; ".join(str(x) for x in v)
    return str(v)


def _snapshot_arg(text: str) -> str | int:
    if text == "last":
        return "last"
    try:
        return int(text)
    except ValueError:
        raise TaisphError(f"--snapshot {text!r}: give an output index (0, 1, ...) or 'last'") from None


def cmd_fragments(args) -> int:
    from taisph.analysis.fragments import analyse_run, analyse_swift, summary_text
    from taisph.io.swift import is_swift_file

    _startup.release()
    if not args.linking_length > 0:
        raise TaisphError(f"--linking-length {args.linking_length}: must be > 0 (units of h)")
    path = Path(args.run_dir)
    swift = args.format == "swift" or (args.format == "auto" and path.is_file() and is_swift_file(path))
    if swift:
        for given, what in ((args.target, "--target"), (args.snapshot != "last", "--snapshot"),
                            (args.exclude_damaged, "--exclude-damaged")):
            if given:
                raise TaisphError(f"taisph fragments {path}: {what} applies to taisph run directories, not to a "
                                  "SWIFT snapshot (no bodies, one output per file, no damage)")
        result = analyse_swift(path, args.linking_length, out_dir=args.out, names=_swift_names(args.swift_material))
        for note in result.fragments.meta.get("swift_notes", []):
            print(f"note: {note}", file=sys.stderr)
        print(f"SWIFT snapshot (read with {result.fragments.meta['reader']}, units converted to SI)")
        print(summary_text(result))
        print(f"tables: {result.files['fragments_csv'].parent}/ ({', '.join(p.name for p in result.files.values())})")
        return 0
    if args.out is not None or args.swift_material:
        raise TaisphError("--out and --swift-material apply to SWIFT snapshots; a run directory's tables go to "
                          "RUN_DIR/fragments/")
    if path.is_file():
        raise TaisphError(f"taisph fragments {path}: a file that is not a SWIFT snapshot (give a run directory, "
                          "or a SWIFT HDF5 file with Header and PartType0)")
    if args.target is not None:
        import json

        from taisph.analysis.outcome import outcome_text, target_outcome

        o = target_outcome(args.run_dir, args.target, _snapshot_arg(args.snapshot), args.linking_length,
                           exclude_damaged=not args.include_damaged)
        print(json.dumps(o.as_dict(), indent=1) if args.json else outcome_text(o))
        return 0
    result = analyse_run(args.run_dir, _snapshot_arg(args.snapshot), args.linking_length,
                         exclude_damaged=args.exclude_damaged)
    print(summary_text(result))
    print(f"tables: {result.files['fragments_csv'].parent}/ ({', '.join(p.name for p in result.files.values())})")
    return 0


def _swift_names(items: list[str]) -> dict[int, tuple[str, bool]]:
    """``--swift-material ID=NAME`` -> {ID: (NAME, NAME is water)} with NAME a library material."""
    from taisph.materials.library import load_material

    out = {}
    for item in items:
        sid, _, name = item.partition("=")
        try:
            key = int(sid)
        except ValueError:
            raise TaisphError(f"--swift-material {item!r}: give ID=NAME, ID a SWIFT material ID (e.g. 190=ice)"
                              ) from None
        out[key] = (name, bool(load_material(name).is_water))
    return out


def cmd_export_swift(args) -> int:
    from taisph.io.swift import scene_to_swift
    from taisph.run import DEFAULT_MAX_PARTICLES

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise TaisphError(f"{out} exists: give --overwrite to replace it")
    if args.box_size is not None and not args.box_size > 0:
        raise TaisphError(f"--box-size {args.box_size:g}: must be > 0 (m)")
    scenario, materials, scene = _checked_scene(args.scenario, args.overrides, DEFAULT_MAX_PARTICLES)
    export = scene_to_swift(out, scene, materials, scenario, args.scenario, units=args.units, box_size=args.box_size)
    for note in export.notes:
        print(f"note: {note}", file=sys.stderr)
    ids = ", ".join(f"{name} -> {sid}" for name, sid in export.material_ids.items())
    print(f"{out}: {export.n_particles:,} particles, box {export.box_size:.6g} m, units {export.units}; "
          f"SWIFT material IDs: {ids}")
    print(export.eos_yaml())
    return 0


def cmd_pipeline(args) -> int:
    from taisph.config import load_scenario
    from taisph.pipeline import PipelineStopped, run_pipeline

    def log(msg: str) -> None:   # plain lines (no rich markup: messages name TOML [tables])
        print(msg, file=sys.stderr, flush=True)

    rt = _init_runtime(load_scenario(args.scenario, args.overrides).runtime, args.arch, args.threads)
    log(f"taisph pipeline {args.scenario}; {rt.describe()}")
    try:
        result = run_pipeline(args.scenario, args.system, args.out, overrides=args.overrides,
                              nbody_years=args.nbody_years, mass_cut=args.mass_cut, redo=args.redo,
                              progress=not args.quiet, arch=args.arch, log=log)
    except PipelineStopped as exc:   # one line: the stage that stopped and what a rerun does there
        log(str(exc))
        return 130
    except OSError as exc:   # a full disk after the sph stage: each stage's outputs are committed whole or not
        raise WriteError.of(exc, args.out or "the run directory", "the stages finished before are kept: free "
                            "space, then run the same command again") from exc
    except KeyboardInterrupt:
        log("stopped before the first stage: run the same command again")
        return 130
    from taisph.analysis.fragments import summary_text

    print(summary_text(result.fragments_summary))
    print(result.table_text, end="")
    for note in result.notes:
        print(f"note: {note}")
    stages = ", ".join(f"{k} {v} ({result.wall_s[k]:.1f} s)" if k in result.wall_s else f"{k} {v}"
                       for k, v in result.stages.items())
    print(f"stages: {stages}")
    print(f"report: {result.report_path}; plots: {result.run_dir / 'plots'}")
    return 0


def cmd_plot(args) -> int:
    _startup.release()
    if (Path(args.run_dir) / "sweep.json").is_file():   # a sweep directory: outcome vs the varied keys
        from taisph.campaign.plot import plot_sweep as plot
    else:
        from taisph.plot import plot_run as plot
    for path in plot(args.run_dir):
        print(path)
    return 0


COMMANDS = {"run": cmd_run, "validate": cmd_validate, "materials": cmd_materials, "fragments": cmd_fragments,
            "pipeline": cmd_pipeline, "plot": cmd_plot, "export-swift": cmd_export_swift,
            "evolve": evolve_cli.cmd_evolve, "sweep": campaign_cli.cmd_sweep, "qstar": campaign_cli.cmd_qstar}


def _versions() -> str:
    """taisph's version and those of the libraries whose results it depends on (what a bug report needs;
    Taichi's own import banner is off, :mod:`taisph`)."""
    from importlib import metadata

    from taisph import __version__

    libs = []
    for name in ("taichi", "rebound", "numpy", "dask", "distributed", "h5py"):
        try:
            libs.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            libs.append(f"{name} missing")
    return f"taisph {__version__} ({', '.join(libs)}; python {sys.version.split()[0]})"


def _working_directory_exists() -> None:
    """A shell whose directory was removed under it (another job cleaned it, a checkout dropped it) starts
    the command in a directory that is gone.  ``taisph run`` then ended with ``taisph: error: No such file or
    directory``, naming nothing, and ``taisph sweep`` with a page of traceback (``Nanny failed to start``, exit
    1), its workers started in that directory; now one line names it, exit 2."""
    try:
        os.getcwd()
    except FileNotFoundError:
        gone = os.environ.get("PWD") or "the current directory"
        raise TaisphError(f"the working directory {gone} no longer exists (removed while the shell was in it): "
                          "cd to one that exists and run the command again") from None


def _end_on_a_full_file_system(argv: list[str] | None, exc: BaseException) -> None:
    """The command (not a call of :func:`main` from Python) that stops because a file system takes no more
    data ends here, exit 2, without Taichi's write of its kernel cache: written onto that file system, the
    cache's index is cut short and the next process deletes every cached kernel (:mod:`taisph.caches`)."""
    if argv is None and caches.file_system_full(exc):
        _startup.restore()
        caches.end_keeping_the_kernel_cache(2)


def main(argv: list[str] | None = None) -> int:
    if argv is None:            # the command itself, not a call from Python: outlive a hung-up terminal
        streams.install()
    _startup.hold()
    try:
        parser = _parser()
        args = parser.parse_args(argv)
        if args.version:
            print(_versions())
            return 0
        if args.command is None:
            parser.print_help()
            return 2
        _working_directory_exists()
        return COMMANDS[args.command](args)
    except TaisphError as exc:
        print(f"taisph: error: {one_line(exc)}", file=sys.stderr)
        _end_on_a_full_file_system(argv, exc)
        return 2
    except OSError as exc:   # the file system refused: read-only or missing directory, name too long, disk full
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"taisph: error: {exc.strerror or ' '.join(str(exc).split())}{where}", file=sys.stderr)
        _end_on_a_full_file_system(argv, exc)
        return 2
    except KeyboardInterrupt:
        print("taisph: interrupted", file=sys.stderr)
        return 130
    finally:
        _startup.restore()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
