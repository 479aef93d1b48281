"""Parameter sweeps: every point of a campaign is an ordinary run directory, run as one task on the Engine.

    taisph sweep SCENARIO.toml --vary impact.speed=3000,5000 --vary bodies.0.shape.radius=0.1,0.2 --out DIR
    taisph sweep SCENARIO.toml --grid points.csv --out DIR
    taisph sweep --resume DIR

Layout of ``DIR``::

    sweep.json          the command's inputs (scenario path, base overrides, the points), for --resume
    scenario.toml       the scenario file as it was when the sweep started, its tables' paths made absolute
                        (config.loader.portable_scenario_text; its SHA-256 in sweep.json): the points run on
                        this copy, so --resume goes on after the original is edited or moved
    points/<name>/      one run directory per point (taisph.parallel.tasks.run_scenario), plus outcome.json
    outcomes.csv/.h5    the outcome table (taisph.campaign.table)
    plots/              taisph plot DIR

A point's task (:func:`run_point`) runs or resumes its run directory with
:func:`taisph.parallel.tasks.run_scenario` (a finished point is reused, a half-run point resumes from its
checkpoint) and measures its outcome on the worker: the fragments of the target body as ``taisph fragments
RUN_DIR --target`` reports them (:func:`taisph.analysis.outcome.target_outcome`: damaged particles
unlinked, masses over the target's mass, speeds in the target's initial rest frame), the specific impact
energy Q = ½ m_p v² / M_t (m_p, M_t the projectile's and target's masses of the first snapshot, v the
``[impact]`` speed at contact), the energy error of the run and its wall time.

Failures.  A point whose input the set-up refuses (an error a user causes: a :class:`TaisphError` such as an
unknown material, or a run stopping at ``max_steps``) comes back as ``status = "failed"`` with that one-line
error and is not retried; any other exception (a crash, a lost worker) is retried by the Engine
(``retries``) and, if it still fails, is reported the same way.  The other points go on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from taisph.analysis.outcome import target_outcome
from taisph.campaign.points import Point
from taisph.config import load_scenario
from taisph.errors import RunDirError, TaisphError, one_line
from taisph.io.atomic import atomic_path
from taisph.io.digest import file_sha256
from taisph.io.json_seal import read_sealed_cache, read_sealed_json, write_sealed_json
from taisph.io.snapshots import list_snapshots, read_snapshot
from taisph.parallel import Engine, run_scenario

SWEEP_FILE = "sweep.json"
SCENARIO_COPY = "scenario.toml"
OUTCOME_FILE = "outcome.json"
POINTS_DIR = "points"
#: the keys of sweep.json a resume reads, and the engine's, which older sweeps may lack
SWEEP_KEYS = ("scenario", "overrides", "varied", "target", "points")
SWEEP_OPTIONAL = ("out", "workers", "threads_per_worker", "scheduler", "arch", "scenario_sha256")
#: the keys of a point's cached outcome (outcome.json)
OUTCOME_KEYS = ("target", "t_end", "Q", "largest_mass_fraction", "largest_speed", "second_mass_fraction",
                "second_speed", "damaged_mass_fraction", "n_fragments", "n_resolved", "target_particles")

#: the outcome columns of every point (besides the varied keys), in table order
OUTCOME_COLUMNS = ("point", "status", "error", "Q", "largest_mass_fraction", "largest_speed",
                   "second_mass_fraction", "second_speed", "damaged_mass_fraction", "n_fragments", "n_resolved",
                   "energy_error", "wall_s", "sph_wall_s", "n_particles", "target_particles", "t_end", "steps",
                   "state")


def impact_energy(run_dir: Path, scenario) -> float:
    """Q = ½ m_p v² / M_t from the first snapshot's body masses and the ``[impact]`` speed (NaN without
    ``[impact]``)."""
    imp = scenario.impact
    if imp is None:
        return math.nan
    data, attrs = read_snapshot(list_snapshots(run_dir)[0])
    names = [str(s) for s in attrs.get("body_names", [])]
    m_p = float(data["m"][data["body"] == names.index(imp.projectile)].sum())
    m_t = float(data["m"][data["body"] == names.index(imp.target)].sum())
    return 0.5 * m_p * imp.speed ** 2 / m_t


def point_outcome(run_dir: str | Path, target: str, summary: dict, scenario) -> dict:
    """The outcome row of one finished run directory (module doc); cached in ``RUN_DIR/outcome.json``."""
    run_dir = Path(run_dir)
    cache = run_dir / OUTCOME_FILE
    old = read_sealed_cache("point outcome", cache, OUTCOME_KEYS)   # a damaged one is measured again
    if old is not None and old.get("target") == target and old.get("t_end") == summary["t_end"]:
        return old
    o = target_outcome(run_dir, target)
    row = {"target": target, "t_end": summary["t_end"], "Q": impact_energy(run_dir, scenario),
           "largest_mass_fraction": o.largest_mass_fraction, "largest_speed": o.largest_speed,
           "second_mass_fraction": o.second_mass_fraction,
           "second_speed": float(o.fragment_speeds[1]) if len(o.fragment_speeds) > 1 else 0.0,
           "damaged_mass_fraction": o.damaged_mass_fraction, "n_fragments": o.n_fragments,
           "n_resolved": o.n_resolved, "target_particles": o.n_particles}
    write_sealed_json(cache, row, indent=1)
    return row


def run_point(scenario_path: str, run_dir: str, overrides: list[str], target: str | None = None) -> dict:
    """One point, as a task: run/resume/reuse ``run_dir`` and measure its outcome (module doc)."""
    wall0 = time.perf_counter()
    try:
        scenario = load_scenario(scenario_path, overrides)
        body = target or (scenario.impact.target if scenario.impact is not None else scenario.bodies[0].name)
        summary = run_scenario(scenario_path, run_dir, overrides)
        row = point_outcome(run_dir, body, summary, scenario)
    except TaisphError as exc:
        return {"status": "failed", "error": one_line(exc), "wall_s": time.perf_counter() - wall0}
    row = dict(row)
    row.update(status="done", error="", state=summary["state"], n_particles=summary["n_particles"],
               steps=summary["steps"], sph_wall_s=summary["sph_wall_s"],
               energy_error=summary["conservation"].get("energy", math.nan), wall_s=time.perf_counter() - wall0)
    return row


@dataclass
class Progress:
    """Where a batch of points stands (for the progress display)."""

    total: int
    done: int = 0
    failed: int = 0
    running: int = 0
    wall_done: list[float] = field(default_factory=list)
    started: float = field(default_factory=time.perf_counter)
    workers: int = 1

    @property
    def pending(self) -> int:
        return self.total - self.done - self.failed - self.running

    def time_left(self) -> float | None:
        """Seconds to the end: mean wall time of the points run so far × points left / workers."""
        ran = [w for w in self.wall_done if w > 0]
        if not ran:
            return None
        left = self.pending + self.running
        return sum(ran) / len(ran) * math.ceil(left / max(self.workers, 1))

    def line(self) -> str:
        eta = self.time_left()
        left = "?" if eta is None else f"{eta:.0f} s"
        return (f"points {self.total}: done {self.done}, running {self.running}, failed {self.failed}, "
                f"pending {self.pending}; {time.perf_counter() - self.started:.0f} s, time left ~{left}")


def run_points(engine: Engine, scenario_path: str | Path, points: list[Point], points_dir: str | Path,
               base_overrides: list[str] | None = None, target: str | None = None,
               progress: Callable[[Progress], None] | None = None, poll_s: float = 1.0,
               task: Callable[..., dict] = run_point) -> list[dict]:
    """Run every point as a task on ``engine``; returns one row per point, in the order of ``points``: the
    varied keys, ``point`` (its run directory's name) and the outcome (module doc).  A failed point's row
    has ``status = "failed"`` and its ``error``; the others are not stopped.  ``task`` is the function run
    for each point, with :func:`run_point`'s arguments (the fault tests wrap it)."""
    points_dir = Path(points_dir)
    points_dir.mkdir(parents=True, exist_ok=True)
    base_overrides = list(base_overrides or [])
    scenario_path = str(Path(scenario_path).resolve())
    futures = {}
    for p in points:
        # the key names the run directory (a re-submitted point whose task is still held is not run twice)
        key = f"taisph-point-{points_dir.resolve()}/{p.name}"
        futures[engine.submit(task, scenario_path, str(points_dir / p.name), base_overrides + p.overrides,
                              target, key=key)] = p
    state = Progress(total=len(points), workers=max(engine.workers if engine.scheduler is None
                                                    else engine.n_workers, 1))
    results: dict[str, dict] = {}
    pending = set(futures)
    while pending:
        finished = engine.wait_any(pending, timeout=poll_s)
        for fut in finished:
            p = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:   # noqa: BLE001 - retries exhausted: report the point, go on
                row = {"status": "failed", "error": engine.failure(exc)}
            results[p.name] = row
            pending.discard(fut)
            if row.get("status") == "done":
                state.done += 1
                if row.get("state") != "reused":
                    state.wall_done.append(float(row.get("wall_s", 0.0)))
            else:
                state.failed += 1
        state.running = min(len(pending), engine.running_count(pending))
        if progress is not None:
            progress(state)
    rows = []
    for p in points:
        row = {k: v for k, v in p.values.items()}
        row["point"] = p.name
        row.update(results[p.name])
        rows.append(row)
    return rows


def write_sweep_file(out: Path, meta: dict) -> None:
    """``OUT/sweep.json``, sealed (:mod:`taisph.io.json_seal`)."""
    out.mkdir(parents=True, exist_ok=True)
    write_sealed_json(out / SWEEP_FILE, meta, indent=1)


def read_sweep_file(out: str | Path) -> dict:
    """The sweep's inputs; RunDirError (one line) if the file is missing or damaged."""
    path = Path(out) / SWEEP_FILE
    if not path.is_file():
        raise RunDirError(f"{out}: not a sweep directory (no {SWEEP_FILE})")
    meta = read_sealed_json("sweep file", path, SWEEP_KEYS, SWEEP_OPTIONAL)
    points = meta["points"]
    if not (isinstance(points, list) and all(
            isinstance(p, dict) and isinstance(p.get("name"), str) and isinstance(p.get("values"), dict)
            and all(isinstance(v, str) for v in p["values"].values()) for p in points)):
        raise RunDirError(f"sweep file {path} is damaged: each point must be a name and a table of values")
    return meta


def keep_scenario(out: Path, text: bytes) -> None:
    """Write the sweep's copy of its scenario file (:data:`SCENARIO_COPY`): ``text``, the bytes whose SHA-256
    sweep.json holds."""
    with atomic_path(out / SCENARIO_COPY) as tmp:
        Path(tmp).write_bytes(text)


def sweep_scenario(out: str | Path, meta: dict) -> Path:
    """The scenario file the points of the sweep in ``out`` run on: its copy (checked against the SHA-256 in
    sweep.json), or for a sweep started before the copies (no hash in sweep.json) the original file."""
    if "scenario_sha256" not in meta:
        return Path(meta["scenario"])
    copy = Path(out) / SCENARIO_COPY
    if not copy.is_file():
        raise RunDirError(f"{out}: its copy of the scenario ({SCENARIO_COPY}) is missing: the sweep cannot go on "
                          f"without the scenario it started with")
    if file_sha256(copy) != meta["scenario_sha256"]:
        raise RunDirError(f"{copy} is damaged or was edited: it is not the scenario the sweep started with (its "
                          f"SHA-256 is not the one in {SWEEP_FILE})")
    return copy.resolve()   # as the original's path: a worker started elsewhere finds it


def points_from_meta(meta: dict) -> list[Point]:
    """The points of a sweep file (as :func:`read_sweep_file` returns it)."""
    return [Point(dict(p["values"]), name=p["name"], origin=f"{SWEEP_FILE} point {p['name']}")
            for p in meta["points"]]


__all__ = ["OUTCOME_COLUMNS", "SCENARIO_COPY", "Progress", "SWEEP_FILE", "impact_energy", "keep_scenario",
           "point_outcome", "points_from_meta", "read_sweep_file", "run_point", "run_points", "sweep_scenario",
           "write_sweep_file"]
