"""``taisph sweep`` and ``taisph qstar``: campaigns from the command line.

    taisph sweep SCENARIO.toml (--vary key.path=v1,v2,... [--vary ...] | --grid FILE.csv) [--out DIR]
                 [--set key=value ...] [--target BODY] [--workers N] [--threads-per-worker T]
                 [--scheduler ADDRESS] [--arch ARCH] [--quiet]
    taisph sweep --resume DIR
    taisph qstar SCENARIO.toml --vary-projectile radius|speed --range LO,HI [--rel-width 0.05]
                 [--per-round K] [--max-rounds R] [--out DIR] [engine options as for sweep]
    taisph qstar --from-sweep DIR

Every point's scenario is validated before any run starts (bad input: one line, exit 2); a sweep whose
points all finished exits 0, one with a failed point 1 (the failed points are listed with their errors,
the others are in the table).  Rerunning the same command, or ``--resume DIR``, skips the finished points
and resumes the half-run ones from their checkpoints.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

from taisph.errors import ConfigError, RunDirError, SchedulerLost, WriteError
from taisph.interrupts import stopped, terminate_as_interrupt

# numpy, h5py, pydantic, dask and taichi come in with taisph.campaign.sweep: imported inside the commands,
# as taisph/cli.py does, so that ``taisph --help`` and the other commands do not pay for them.


def _engine_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, help="Dask workers of the embedded cluster (default 2)")
    p.add_argument("--threads-per-worker", "--threads", dest="threads_per_worker", type=int,
                   help="Taichi threads per worker (default 1)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="connect to this Dask scheduler (tcp://host:8786)")
    p.add_argument("--arch", help="Taichi backend of the workers (cpu, cuda, ...; default cpu)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of the base scenario for every point (repeatable)")
    p.add_argument("--target", metavar="BODY", help="the body whose fragments are measured (default: "
                                                    "impact.target, else the first body)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def add_parsers(sub) -> None:
    s = sub.add_parser("sweep", help="run a scenario over a grid of parameters (Dask), with the outcome table")
    s.add_argument("scenario", nargs="?", metavar="SCENARIO.toml")
    s.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="values of one scenario key (repeatable: the Cartesian product)")
    s.add_argument("--grid", metavar="FILE.csv", help="one point per row; the header names scenario keys")
    s.add_argument("--out", help="sweep directory (default runs/sweep_<simulation.name>)")
    s.add_argument("--resume", metavar="DIR", help="continue the sweep in DIR (its sweep.json)")
    _engine_options(s)

    q = sub.add_parser("qstar", help="the catastrophic-disruption threshold Q*_D by bracketing and bisection")
    q.add_argument("scenario", nargs="?", metavar="SCENARIO.toml")
    q.add_argument("--vary-projectile", choices=["radius", "speed"], help="what changes the impact energy")
    q.add_argument("--range", metavar="LO,HI", help="starting bracket of the projectile's radius (m) or speed (m/s)")
    q.add_argument("--rel-width", type=float, default=0.05, help="stop when hi/lo - 1 <= this (default 0.05)")
    q.add_argument("--per-round", type=int, help="runs per bisection round (default: the number of workers)")
    q.add_argument("--max-rounds", type=int, default=8, help="batches of runs at most (default 8)")
    q.add_argument("--out", help="directory (default runs/qstar_<simulation.name>)")
    q.add_argument("--from-sweep", metavar="DIR", help="no runs: interpolate Q*_D through a sweep's table")
    _engine_options(q)


def _check_engine_args(args) -> None:
    for key, v in (("--workers", args.workers), ("--threads-per-worker", args.threads_per_worker)):
        if v is not None and v < 1:
            raise ConfigError(None, key, v, "must be >= 1")


def _engine(args, meta: dict | None = None):
    import taisph.parallel as parallel

    meta = meta or {}
    engine = parallel.Engine(workers=args.workers or meta.get("workers", 2),
                             threads_per_worker=args.threads_per_worker or meta.get("threads_per_worker", 1),
                             scheduler=args.scheduler or meta.get("scheduler"),
                             arch=args.arch or meta.get("arch", "cpu"))
    engine.start()
    for note in engine.notes:
        print(f"taisph: {note}", file=sys.stderr)
    if engine.dashboard_link:
        print(f"Dask dashboard: {engine.dashboard_link}", file=sys.stderr)
    return engine


def _progress(quiet: bool):
    if quiet:
        return None
    last = [""]

    def show(state) -> None:
        counts = (state.done, state.running, state.failed)
        if counts != last[0]:
            last[0] = counts
            print(f"taisph sweep: {state.line()}", file=sys.stderr, flush=True)
    return show


def _sweep_inputs(args) -> tuple[dict, list]:
    """The sweep's meta (scenario, overrides, target, engine) and its points, validated."""
    from taisph.campaign.points import name_points, parse_vary, product_points, read_grid, validate_points
    from taisph.campaign.sweep import points_from_meta, read_sweep_file, sweep_scenario
    from taisph.config import load_scenario

    if args.resume:
        for given, what in ((args.scenario, "a scenario file"), (args.vary, "--vary"), (args.grid, "--grid"),
                            (args.overrides, "--set"), (args.out, "--out")):
            if given:
                raise ConfigError(None, "--resume", args.resume, f"{what} cannot be given with --resume (the sweep "
                                  "keeps its sweep.json)")
        meta = read_sweep_file(args.resume)
        points = points_from_meta(meta)
        validate_points(sweep_scenario(args.resume, meta), points, meta["overrides"])
        return meta, points
    if not args.scenario:
        raise ConfigError(None, "SCENARIO", None, "taisph sweep: give a SCENARIO.toml or --resume DIR")
    if bool(args.vary) == bool(args.grid):
        raise ConfigError(None, "--vary/--grid", None, "give --vary key=v1,v2,... (repeatable) or --grid FILE.csv")
    if args.vary:
        varied = parse_vary(args.vary)
        points, keys = product_points(varied), list(varied)
    else:
        points = read_grid(args.grid)
        keys = list(points[0].values)
    name_points(points)
    base = load_scenario(args.scenario, args.overrides)
    validate_points(args.scenario, points, args.overrides)
    _check_target(args.target, [p.scenario for p in points])
    out = Path(args.out) if args.out else Path("runs") / f"sweep_{base.simulation.name}"
    meta = {"scenario": str(Path(args.scenario).resolve()), "overrides": list(args.overrides), "varied": keys,
            "target": args.target, "out": str(out),
            "points": [{"name": p.name, "values": p.values} for p in points],
            "workers": args.workers or 2, "threads_per_worker": args.threads_per_worker or 1,
            "scheduler": args.scheduler, "arch": args.arch or "cpu"}
    return meta, points


def _check_target(target: str | None, scenarios) -> None:
    """``--target`` must name a body of every scenario it will be measured on (refused before any run)."""
    if target is None:
        return
    for scen in scenarios:
        names = [b.name for b in scen.bodies]
        if target not in names:
            raise ConfigError(None, "--target", target, f"no body of that name in the scenario; bodies: {names}")


def cmd_sweep(args) -> int:
    from taisph.campaign.sweep import (
        OUTCOME_COLUMNS,
        POINTS_DIR,
        SWEEP_FILE,
        keep_scenario,
        read_sweep_file,
        run_points,
        sweep_scenario,
        write_sweep_file,
    )
    from taisph.campaign.table import write_table
    from taisph.config.loader import portable_scenario_text
    from taisph.io.lock import exclusive

    _check_engine_args(args)
    meta, points = _sweep_inputs(args)
    out = Path(args.resume) if args.resume else Path(meta["out"])
    if not args.resume:   # the points run on the sweep's own copy of the scenario (campaign.sweep)
        text = portable_scenario_text(meta["scenario"]).encode()
        meta["scenario_sha256"] = hashlib.sha256(text).hexdigest()
    if not args.resume and (out / SWEEP_FILE).is_file():
        old = read_sweep_file(out)
        if (old["scenario"], old["overrides"]) != (meta["scenario"], meta["overrides"]):
            raise RunDirError(f"{out}: holds a sweep of {old['scenario']} (overrides {old['overrides']}): "
                              f"taisph sweep --resume {out} continues it, or choose another --out")
        if old.get("scenario_sha256", meta["scenario_sha256"]) != meta["scenario_sha256"]:
            raise RunDirError(f"{out}: holds a sweep of {old['scenario']} as the file was when it started (it "
                              f"changed since): taisph sweep --resume {out} continues that sweep, or choose "
                              "another --out")
    try:
        with terminate_as_interrupt(), exclusive(out, what="sweep directory"):   # one process at a time
            engine = _engine(args, meta)          # started before anything is written: a bad scheduler leaves nothing
            try:
                if not args.resume:
                    out.mkdir(parents=True, exist_ok=True)
                    keep_scenario(out, text)
                scenario = sweep_scenario(out, meta)
                write_sweep_file(out, meta | {"out": str(out)})
                print(f"taisph sweep: {len(points)} points in {out}/{POINTS_DIR}/", file=sys.stderr, flush=True)
                rows = run_points(engine, scenario, points, out / POINTS_DIR, meta["overrides"], meta["target"],
                                  progress=_progress(args.quiet))
            except SchedulerLost as exc:
                raise SchedulerLost(f"{exc}: the points finished so far and the others' checkpoints are kept; with a "
                                    f"scheduler again, continue with 'taisph sweep --resume {out}' (--scheduler "
                                    "ADDRESS for another one)") from None
            finally:
                engine.close()
            try:
                csv_path, h5_path = write_table(out, rows, meta["varied"], OUTCOME_COLUMNS)
            except OSError as exc:   # a full disk: the points' run directories and outcomes are kept, each whole
                raise WriteError.of(exc, out, "every finished point is kept: free space, then continue with "
                                    f"'taisph sweep --resume {out}'") from exc
    except KeyboardInterrupt:   # Ctrl-C or SIGTERM: the engine is closed, every point's files are whole
        then = f"continue with 'taisph sweep --resume {out}'" if (out / SWEEP_FILE).is_file() else \
            "run the same command again"
        return stopped(f"stopped: the points finished so far and the others' checkpoints are kept; {then}")
    keys = meta["varied"]
    print("  ".join(keys + ["Q [J/kg]", "M_lr/M_t", "M_2/M_t", "D=1", "frags", "dE/E", "wall [s]", "N", "state"]))
    for r in rows:
        if r["status"] != "done":
            continue
        print("  ".join([str(r[k]) for k in keys] + [f"{r['Q']:.4g}", f"{r['largest_mass_fraction']:.4f}",
                                                    f"{r['second_mass_fraction']:.4f}",
                                                    f"{r['damaged_mass_fraction']:.3f}", str(r["n_fragments"]),
                                                    f"{r['energy_error']:.2e}", f"{r['wall_s']:.1f}",
                                                    str(r["n_particles"]), r["state"]]))
    failed = [r for r in rows if r["status"] != "done"]
    for r in failed:
        print(f"taisph: point {r['point']} failed: {r['error']}")
    if failed:
        print(f"taisph: 'taisph sweep --resume {out}' runs these points again and keeps the others")
    print(f"table: {csv_path} {h5_path}")
    return 1 if failed else 0


def _parse_range(text: str | None) -> tuple[float, float]:
    parts = (text or "").split(",")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise ConfigError(None, "--range", text, "give LO,HI (two numbers, 0 < LO < HI)") from None
    if not 0 < lo < hi:
        raise ConfigError(None, "--range", text, "need 0 < LO < HI")
    return lo, hi


def cmd_qstar(args) -> int:
    import json

    from taisph.campaign.qstar import measure_qstar, qstar_from_points, qstar_text
    from taisph.campaign.table import read_table
    from taisph.config import load_scenario
    from taisph.io.lock import exclusive

    _check_engine_args(args)
    if args.from_sweep:
        table = Path(args.from_sweep) / "outcomes.csv"
        if not table.is_file():
            raise RunDirError(f"{args.from_sweep}: no outcomes.csv (run taisph sweep there first)")
        rows = [r for r in read_table(table) if r.get("status") == "done"]
        q = qstar_from_points([r["Q"] for r in rows], [r["largest_mass_fraction"] for r in rows])
        print(qstar_text(q.as_dict()))
        print(json.dumps(q.as_dict()))
        return 0
    if not args.scenario:
        raise ConfigError(None, "SCENARIO", None, "taisph qstar: give a SCENARIO.toml or --from-sweep DIR")
    if args.vary_projectile is None:
        raise ConfigError(None, "--vary-projectile", None, "give radius or speed")
    lo, hi = _parse_range(args.range)
    if not args.rel_width > 0:
        raise ConfigError(None, "--rel-width", args.rel_width, "must be > 0")
    if args.max_rounds < 1 or (args.per_round is not None and args.per_round < 1):
        raise ConfigError(None, "--max-rounds/--per-round", (args.max_rounds, args.per_round), "must be >= 1")
    base = load_scenario(args.scenario, args.overrides)
    _check_target(args.target, [base])
    out = Path(args.out) if args.out else Path("runs") / f"qstar_{base.simulation.name}"
    try:
        with terminate_as_interrupt(), exclusive(out, what="Q* directory"):   # one process at a time
            engine = _engine(args)
            try:
                per_round = args.per_round or max(engine.n_workers, 1)
                result = measure_qstar(engine, args.scenario, out, args.vary_projectile, lo, hi, args.overrides,
                                       args.target, progress=_progress(args.quiet), per_round=per_round,
                                       rel_width=args.rel_width, max_rounds=args.max_rounds)
            finally:
                engine.close()
    except KeyboardInterrupt:   # Ctrl-C or SIGTERM: the engine is closed, every point's files are whole
        return stopped("stopped: the points finished so far and the others' checkpoints are kept; the same "
                        "command again reuses them and goes on")
    print(qstar_text(result))
    print(f"result: {out / 'qstar.json'}; table: {out / 'outcomes.csv'}")
    return 0


__all__ = ["add_parsers", "cmd_qstar", "cmd_sweep"]
