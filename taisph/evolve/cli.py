"""``taisph evolve``: the closed N-body <-> collision loop from the command line.

    taisph evolve SYSTEM.toml [--outcome sph|scaling|merge] [--realisations K] [--workers N]
                  [--threads-per-worker T] [--scheduler ADDRESS] [--years T] [--out DIR] [--no-compare]
                  [--collisions-dir DIR] [--sph-isolation worker|process]
    taisph evolve --resume RUN_DIR

``--compare`` (default on) runs the same realisations with the cheap models (``scaling`` and ``merge``,
those not already selected) from the same initial conditions, side by side in the report. The run
directory holds ``evolve.json`` (the command's settings, so ``--resume`` needs nothing else),
``system.toml`` (a copy of the input), ``<model>/r<k>/`` (snapshots, ledger), ``collisions/`` (the SPH
runs), ``report.json``, ``report.txt`` and ``plots/``. Bad input prints one line and exits 2.
"""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

from rich.table import Table

from taisph import resources
from taisph.errors import ConfigError, RunDirError, SchedulerLost, WriteError
from taisph.evolve.system import OUTCOME_MODELS, SPH_ISOLATIONS, load_evolve_system
from taisph.interrupts import stopped, terminate_as_interrupt
from taisph.io.atomic import atomic_write_text
from taisph.io.digest import file_sha256
from taisph.io.json_seal import read_sealed_json, write_sealed_json

#: the keys of ``evolve.json`` a resume reads, and those older runs may lack
META_KEYS = ("system", "outcome", "models", "realisations", "years", "settings", "scheduler", "arch", "workers",
             "threads_per_worker", "collisions_dir")
META_OPTIONAL = ("system_file", "sph_isolation", "system_sha256")

# The loop, its report and the Dask engine (taichi, rebound, matplotlib, dask) are imported inside
# cmd_evolve, as taisph/cli.py does for its commands: ``taisph --version`` and the other commands do not
# pay for them.


def add_parser(subparsers) -> argparse.ArgumentParser:
    e = subparsers.add_parser("evolve", help="N-body run of a planetary system with every collision resolved "
                                             "(sph | scaling | merge), an ensemble of realisations")
    e.add_argument("system", nargs="?", help="evolve system file (TOML, a composition per body)")
    e.add_argument("--outcome", help="collision outcome model: sph | scaling | merge (default: the file's, sph)")
    e.add_argument("--realisations", type=int, help="ensemble size K (default: the file's, 1)")
    e.add_argument("--workers", type=int, help="Dask workers of the embedded cluster (default: as many as SPH "
                                                 "collisions can be in flight, one per sph realisation, at most "
                                                 "the cores)")
    e.add_argument("--threads-per-worker", type=int, help="Taichi threads per worker (default: the cores shared "
                                                          "out among the workers; 1 with --scheduler)")
    e.add_argument("--scheduler", metavar="ADDRESS", help="connect to this Dask scheduler (tcp://host:8786)")
    e.add_argument("--arch", help="Taichi backend of the workers (cpu, cuda, ...)")
    e.add_argument("--sph-isolation", choices=SPH_ISOLATIONS,
                   help="run each SPH collision in the Dask worker (default: kernels compiled once per worker) "
                        "or in a fresh child process of it (taisph/evolve/sph_task.py)")
    e.add_argument("--years", type=float, help="simulated time (default: the file's [evolve] years)")
    e.add_argument("--out", help="run directory (default runs/evolve_<system name>)")
    e.add_argument("--collisions-dir", metavar="DIR",
                   help="where the SPH collision runs live (default RUN_DIR/collisions); share it between "
                        "runs, also at the same time, to reuse every SPH collision run with identical inputs (one "
                        "that another run is computing is waited for)")
    e.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its last snapshots")
    e.add_argument("--no-compare", dest="compare", action="store_false",
                   help="do not run the scaling and merge comparisons")
    e.add_argument("--quiet", action="store_true", help="no progress display")
    e.set_defaults(compare=True)
    return e


def _progress_table(runs: list, years: float, dashboard: str | None, t0: float) -> Table:
    title = f"taisph evolve — {time.perf_counter() - t0:.0f} s" + (f" — dashboard {dashboard}" if dashboard else "")
    t = Table(title=title)
    for col in ("system", "t [yr]", "of", "bodies", "collisions done", "pending", "state"):
        t.add_column(col, justify="right")
    for r in runs:
        pending = 1 if r.state == "waiting" else 0
        t.add_row(r.label, f"{r.t_yr:.5g}", f"{years:g}", str(r.sim.N - 1 if r.sim is not None else 0),
                  str(len(r.ledger)), str(pending), r.state)
    n_wait = sum(r.state == "waiting" for r in runs)
    t.caption = (f"systems {len(runs)}, SPH collisions in flight (pending or running) {n_wait}, "
                 f"done {sum(len(r.ledger) for r in runs)}")
    return t


def _models(outcome: str, compare: bool) -> list[str]:
    models = [outcome]
    if compare:
        models += [m for m in ("scaling", "merge") if m != outcome]
    return models


def engine_shape(workers: int | None, threads: int | None, sph_systems: int, external: bool,
                 cores: int | None = None) -> tuple[int, int]:
    """Workers and Taichi threads per worker where the command line leaves them out.

    The collisions of one system run one after the other (each waits for the previous outcome), so at most
    ``sph_systems`` (the sph realisations) are in flight: more workers than that would idle while a lone
    collision runs on one thread.  The embedded cluster gets min(sph_systems, cores) workers (at least 1)
    and the cores shared out among them (a 2-core machine runs one realisation's collisions on both
    cores, two realisations on one core each); an external scheduler's workers get 1 thread each
    (one GPU or core per worker, as dask-jobqueue starts them).
    """
    cores = cores or resources.usable_cores()
    if workers is None:
        fit = cores // threads if threads else cores      # workers that the cores hold at the asked threads
        workers = max(1, min(sph_systems, fit))    # (an external scheduler's own workers: not started here)
    if threads is None:
        threads = 1 if external else max(1, cores // workers)
    return workers, threads


def _check_args(args) -> None:
    if args.outcome is not None and args.outcome not in OUTCOME_MODELS:
        raise ConfigError(None, "--outcome", args.outcome, f"unknown outcome model; one of {', '.join(OUTCOME_MODELS)}")
    if args.realisations is not None and args.realisations < 1:
        raise ConfigError(None, "--realisations", args.realisations, "the number of realisations must be >= 1")
    for key, v in (("--workers", args.workers), ("--threads-per-worker", args.threads_per_worker)):
        if v is not None and v < 1:
            raise ConfigError(None, key, v, "must be >= 1")
    if args.years is not None and not args.years > 0:
        raise ConfigError(None, "--years", args.years, "must be > 0 (yr)")


def _print_notes(console, runs, printed: dict[str, int]) -> None:
    """Print each system's notes (what a resume or the report found damaged) not in ``printed`` yet."""
    for r in runs:
        for note in r.notes[printed.get(r.label, 0):]:
            console.print(f"taisph: {note}", markup=False)
        printed[r.label] = len(r.notes)


def _how_to_go_on(out: Path) -> str:
    """After a stop or a failed write: ``--resume`` once the run directory holds its settings."""
    return f"continue with 'taisph evolve --resume {out}'" if (out / "evolve.json").is_file() else \
        "run the same command again"


def cmd_evolve(args) -> int:
    from rich.console import Console
    from rich.live import Live

    from taisph.evolve.loop import drive, loop_settings, make_systems
    from taisph.evolve.report import ensemble_report, plot_all, write_report
    from taisph.io.lock import exclusive

    _check_args(args)
    if args.resume:
        out = Path(args.resume)
        meta_path = out / "evolve.json"
        if not meta_path.is_file():
            raise RunDirError(f"{out}: not an evolve run directory (no evolve.json)")
        meta = read_sealed_json("evolve run settings", meta_path, META_KEYS, META_OPTIONAL)
        system_toml = out / "system.toml"
        if "system_sha256" in meta and system_toml.is_file() and file_sha256(system_toml) != meta["system_sha256"]:
            raise RunDirError(f"{system_toml} is damaged or was edited: it is not the system the run started with "
                              f"(its SHA-256 is not the one in {meta_path.name})")
        es = load_evolve_system(system_toml)
        resume = True
    else:
        if not args.system:
            raise ConfigError(None, "SYSTEM", None, "taisph evolve: give a SYSTEM.toml or --resume RUN_DIR")
        es = load_evolve_system(args.system)
        outcome = args.outcome or es.settings.outcome
        realisations = args.realisations or es.settings.realisations
        settings = loop_settings(es, args.years)
        out = Path(args.out) if args.out else Path("runs") / f"evolve_{es.system.name}"
        if (out / "evolve.json").exists():
            raise RunDirError(f"{out}: holds an evolve run already; --resume {out} continues it, or choose --out")
        meta = {"system": es.system.name, "system_file": str(args.system), "outcome": outcome,
                "models": _models(outcome, args.compare), "realisations": realisations,
                "years": settings["years"], "settings": settings, "scheduler": args.scheduler,
                "arch": args.arch or "cpu", "sph_isolation": args.sph_isolation or "worker",
                "collisions_dir": str(args.collisions_dir) if args.collisions_dir else str(out / "collisions")}
        meta["workers"], meta["threads_per_worker"] = engine_shape(
            args.workers, args.threads_per_worker, realisations if "sph" in meta["models"] else 0,
            args.scheduler is not None)
        resume = False
    try:
        with terminate_as_interrupt(), exclusive(out, what="evolve run directory"):   # one process at a time
            console = Console(stderr=True, soft_wrap=True)   # one line per note, never wrapped
            t0 = time.perf_counter()
            engine, sph_task = None, None
            if "sph" in meta["models"] or args.scheduler:  # started first: a bad scheduler leaves no run directory
                import taisph.parallel as parallel
                from taisph.evolve.sph_task import collision_task, resolve_sph_in_process, resolve_sph_in_worker

                # --resume takes the engine options of this command line where given, else the run's
                isolation = args.sph_isolation or meta.get("sph_isolation", "worker")
                task = resolve_sph_in_worker if isolation == "worker" else resolve_sph_in_process
                sph_task = functools.partial(collision_task, task, arch=args.arch or meta["arch"],
                                             threads=args.threads_per_worker or meta["threads_per_worker"])
                engine = parallel.Engine(workers=args.workers or meta["workers"],
                                         threads_per_worker=args.threads_per_worker or meta["threads_per_worker"],
                                         scheduler=args.scheduler or meta["scheduler"], arch=args.arch or meta["arch"])
                engine.start()
            try:
                if not resume:
                    out.mkdir(parents=True, exist_ok=True)
                    atomic_write_text(out / "system.toml", es.raw_text)
                    meta["system_sha256"] = file_sha256(out / "system.toml")
                    write_sealed_json(out / "evolve.json", meta, indent=1)
                runs = make_systems(es, out, meta["models"], meta["realisations"], meta["settings"], resume)
                printed: dict[str, int] = {}
                _print_notes(console, runs, printed)
                dashboard = engine.dashboard_link if engine is not None else None
                if engine is not None:
                    for note in engine.notes:
                        console.print(note, markup=False)   # the note names an extra: taisph[dashboard]
                    if dashboard:
                        console.print(f"Dask dashboard: {dashboard}")
                if args.quiet:
                    drive(runs, engine, sph_task, Path(meta["collisions_dir"]))
                else:
                    with Live(_progress_table(runs, meta["years"], dashboard, t0), console=console,
                              refresh_per_second=2) as live:
                        drive(runs, engine, sph_task, Path(meta["collisions_dir"]),
                              progress=lambda rs: live.update(_progress_table(rs, meta["years"], dashboard, t0)))
                hz = tuple(es.system.hz)
                keys = ("system", "outcome", "models", "realisations", "years")
                report = ensemble_report(runs, hz, {k: meta[k] for k in keys} | {"wall_s": time.perf_counter() - t0})
                write_report(out, report)
                files = plot_all(runs, report, out)
            except SchedulerLost as exc:   # only with an engine (the sph outcome, or --scheduler)
                raise SchedulerLost(f"{exc}: every system's snapshots and every SPH collision's checkpoint are "
                                    f"kept; with a scheduler again, continue with 'taisph evolve --resume {out}' "
                                    "(--scheduler ADDRESS for another one)") from None
            except OSError as exc:   # a full disk or a quota: each snapshot, ledger and report is written whole or not
                raise WriteError.of(exc, out, f"every file written before is whole: free space, then "
                                    f"{_how_to_go_on(out)}") from exc
            finally:
                if engine is not None:
                    engine.close()
    except KeyboardInterrupt:   # Ctrl-C or SIGTERM: the engine is closed, every snapshot and checkpoint whole
        return stopped(f"stopped: every system's snapshots and every SPH collision's checkpoint are kept; "
                       f"{_how_to_go_on(out)}", newline_first=not args.quiet)   # the display ends mid-line
    _print_notes(console, runs, printed)
    print(open(out / "report.txt").read())
    print(f"run directory: {out}")
    for f in files:
        print(f)
    failed = [r for r in runs if r.state == "failed"]
    if failed:
        for r in failed:
            print(f"taisph: {r.label} failed: {r.error} (its last snapshot is kept; taisph evolve --resume {out})")
        return 1
    return 0

