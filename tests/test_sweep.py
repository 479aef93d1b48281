"""``taisph sweep`` (taisph.campaign): a 2 x 2 sweep on a two-worker LocalCluster gives the 4-row table and a
rerun skips all four; a point the set-up refuses is reported and the others finish; a point whose worker is
killed is retried and resumes from its checkpoint; bad input is one line, exit 2, before any run starts; a
finished sweep with one of its JSON files damaged resumes to the same table or is refused in one line.

One two-worker cluster serves the module; the CLI tests connect to it with ``--scheduler``.  The runs are
those of tests/test_parallel.py: two self-gravitating basalt spheres, 82 particles, ~30 steps.
"""

import csv
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.analysis.outcome import target_outcome
from taisph.campaign.points import Point, name_points, parse_vary, product_points, split_values, validate_points
from taisph.campaign.sweep import run_point, run_points
from taisph.cli import main
from taisph.errors import ConfigError
from taisph.parallel import Engine
from taisph.run import Runner
from tests.test_parallel import TINY


@pytest.fixture(scope="module")
def engine():
    with Engine(workers=2, threads_per_worker=1, dashboard=False, retries=2) as eng:
        eng.client.wait_for_workers(2, timeout=300)
        yield eng


@pytest.fixture
def scenario(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.replace("ANGLE", "0.0"))
    return path


def test_two_by_two_sweep_table_and_rerun_skips_all(engine, scenario, tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", str(scenario), "--vary", "impact.speed=1500,2000", "--vary", "impact.angle_deg=0,30",
            "--set", "simulation.end_time=3.0", "--out", str(out), "--scheduler", engine.cluster.scheduler_address,
            "--quiet"]
    assert main(argv) == 0
    with open(out / "outcomes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    assert [(r["impact.speed"], r["impact.angle_deg"]) for r in rows] == \
        [("1500", "0"), ("1500", "30"), ("2000", "0"), ("2000", "30")]
    assert all(r["status"] == "done" and r["state"] == "ran" for r in rows)
    for r in rows:   # each point is an ordinary run directory, and its row is what taisph fragments --target says
        run_dir = out / "points" / r["point"]
        assert (run_dir / "scenario.toml").is_file() and (run_dir / "checkpoint.h5").is_file()
        o = target_outcome(run_dir, "target")
        assert float(r["largest_mass_fraction"]) == o.largest_mass_fraction
        assert int(r["n_fragments"]) == o.n_fragments and int(r["target_particles"]) == o.n_particles
        # Q = m_p v^2 / (2 M_t) with the bodies' masses; uniform spheres of one lattice: m_p/M_t ~ (6/10)^3
        q = float(r["Q"])
        v = float(r["impact.speed"])
        assert q / (0.5 * v ** 2) == pytest.approx(0.216, rel=0.35)
    with h5py.File(out / "outcomes.h5", "r") as f:
        assert list(f.attrs["varied"]) == ["impact.speed", "impact.angle_deg"]
        np.testing.assert_array_equal(f["largest_mass_fraction"][:], [float(r["largest_mass_fraction"]) for r in rows])
        assert [s.decode() for s in f["point"][:]] == [r["point"] for r in rows]
    capsys.readouterr()
    assert main(argv) == 0                    # the same command again: every point reused, nothing run
    with open(out / "outcomes.csv", newline="") as fh:
        again = list(csv.DictReader(fh))
    assert [r["state"] for r in again] == ["reused"] * 4
    assert [r["steps"] for r in again] == [r["steps"] for r in rows]
    assert main(["sweep", "--resume", str(out), "--scheduler", engine.cluster.scheduler_address, "--quiet"]) == 0
    assert main(["plot", str(out)]) == 0
    printed = capsys.readouterr().out
    for name in ("outcome_vs_impact.speed.png", "outcome_vs_impact.angle_deg.png", "largest_vs_Q.png"):
        assert (out / "plots" / name).stat().st_size > 1000 and name in printed


def test_a_refused_point_is_reported_and_the_others_finish(engine, scenario, tmp_path, capsys):
    grid = tmp_path / "grid.csv"
    grid.write_text("bodies.1.material,impact.speed\nbasalt,1800\nunobtainium,1800\nbasalt,2200\n")
    out = tmp_path / "sweep"
    code = main(["sweep", str(scenario), "--grid", str(grid), "--set", "simulation.end_time=1.0", "--out", str(out),
                 "--scheduler", engine.cluster.scheduler_address, "--quiet"])
    assert code == 1
    printed = capsys.readouterr().out
    failed = [line for line in printed.splitlines() if "failed" in line]
    assert len(failed) == 1 and "unobtainium" in failed[0] and "unknown material" in failed[0]
    with open(out / "outcomes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["done", "failed", "done"]
    assert "unknown material 'unobtainium'" in rows[1]["error"] and rows[1]["largest_mass_fraction"] == ""
    assert all(float(rows[i]["largest_mass_fraction"]) > 0 for i in (0, 2))


def _run_point_or_die(scenario_path, run_dir, overrides, target=None):
    """First call: 10 steps of the point (a checkpoint at every output), then SIGKILL of this worker.
    The scheduler's retry runs the point again, on a live worker: run_point resumes it."""
    marker = Path(run_dir).parent / "killed"
    if not marker.exists():
        runner = Runner.fresh(scenario_path, run_dir, overrides)
        runner.scenario.simulation.max_steps = 10
        runner.run(progress=False)
        marker.write_text(f"{os.getpid()} {runner.sim.t!r}")
        os.kill(os.getpid(), signal.SIGKILL)
    return run_point(scenario_path, run_dir, overrides, target) | {"pid": os.getpid()}


def test_a_killed_worker_point_is_retried_and_resumes(engine, scenario, tmp_path):
    points = name_points(product_points(parse_vary(["impact.speed=1900"])))
    validate_points(scenario, points)
    rows = run_points(engine, scenario, points, tmp_path / "points", task=_run_point_or_die, poll_s=0.2)
    (row,) = rows
    died_pid, t_killed = (tmp_path / "points" / "killed").read_text().split()
    assert row["status"] == "done" and row["state"] == "resumed"     # resumed from the checkpoint
    assert int(died_pid) != row["pid"] and 0.0 < float(t_killed) < 6.0
    assert row["largest_mass_fraction"] > 0 and row["n_particles"] == 82


def _bad(argv, capsys, tmp_path) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("taisph: error")]
    assert code == 2 and len(lines) == 1, err
    assert not (tmp_path / "sweep").exists()       # nothing was started or written
    return lines[0]


@pytest.mark.parametrize("vary, words", [
    (["impact.sped=1,2"], ["--vary", "impact.sped", "unknown key", "speed"]),
    (["impact.speed="], ["--vary", "impact.speed", "empty list"]),
    (["impact.speed=1000,"], []),     # a trailing comma is no value: this one is valid (1 point)
    (["impact.angle_deg=0,95"], ["--vary", "impact.angle_deg", "'95'", "[0, 90)"]),
    (["impact.speed=1,1"], ["repeated"]),
])
def test_bad_vary_is_one_line_before_any_run(scenario, tmp_path, capsys, vary, words):
    if not words:
        pts = product_points(parse_vary(vary))
        assert [p.values for p in pts] == [{"impact.speed": "1000"}]
        return
    argv = ["sweep", str(scenario), "--out", str(tmp_path / "sweep"), "--scheduler", "tcp://127.0.0.1:9"]
    for v in vary:
        argv += ["--vary", v]
    line = _bad(argv, capsys, tmp_path)
    for w in words:
        assert w in line


def test_bad_grid_is_one_line_before_any_run(scenario, tmp_path, capsys):
    grid = tmp_path / "grid.csv"
    grid.write_text("impact.speed,impact.angel_deg\n1000,10\n")
    line = _bad(["sweep", str(scenario), "--grid", str(grid), "--out", str(tmp_path / "sweep")], capsys, tmp_path)
    assert str(grid) in line and "impact.angel_deg" in line and "'10'" in line and "unknown key" in line
    grid.write_text("impact.speed\n")
    assert "no rows" in _bad(["sweep", str(scenario), "--grid", str(grid)], capsys, tmp_path)
    grid.write_text("impact.speed,impact.angle_deg\n1000\n")
    assert "line 2" in _bad(["sweep", str(scenario), "--grid", str(grid)], capsys, tmp_path)
    assert "--vary/--grid" in _bad(["sweep", str(scenario)], capsys, tmp_path)


def test_an_unknown_target_is_refused_before_any_run(scenario, tmp_path, capsys):
    """--target names the body whose fragments are measured: a name the scenario lacks was found only
    after every point had run (each failed on it)."""
    line = _bad(["sweep", str(scenario), "--vary", "impact.speed=1000,1200", "--target", "nobody",
                 "--out", str(tmp_path / "sweep"), "--scheduler", "tcp://127.0.0.1:9"], capsys, tmp_path)
    assert "--target = 'nobody'" in line and "no body of that name" in line


def test_a_set_on_a_varied_key_is_refused_before_any_run(scenario, tmp_path, capsys):
    """--set on a key the points also set would be silently replaced by each point's value: refused."""
    grid = tmp_path / "grid.csv"
    grid.write_text("impact.speed\n1000\n1200\n")
    line = _bad(["sweep", str(scenario), "--grid", str(grid), "--set", "impact.speed=900",
                 "--out", str(tmp_path / "sweep")], capsys, tmp_path)
    assert "--set" in line and "impact.speed" in line and "'900'" in line and "also varied" in line
    line = _bad(["sweep", str(scenario), "--vary", "impact.speed=1000,1200", "--set", "impact.speed=900",
                 "--out", str(tmp_path / "sweep")], capsys, tmp_path)
    assert "also varied (by --vary)" in line


def test_point_names_are_safe_and_unique():
    pts = name_points([Point({"bodies.0.material": "a/b"}), Point({"bodies.0.material": "a:b"}),
                       Point({"impact.speed": "3000"})])
    names = [p.name for p in pts]
    assert len(set(names)) == 3 and all("/" not in n and ":" not in n for n in names)
    assert names[2] == "impact.speed=3000"
    assert split_values("1,[2,3],'a,b'") == ["1", "[2,3]", "'a,b'"]
    with pytest.raises(ConfigError, match="table.key"):
        parse_vary(["impact..speed=1"])


# ---------------------------------------------------------------------------------------------------
# A finished sweep with one of its files damaged (taisph.io.json_seal): resumed to the same table, or
# refused in one line.  Before the seals a damaged task.json or outcome.json failed its point with a
# JSONDecodeError (or, still parsing, was reused with other numbers) and a damaged sweep.json raised.

DAMAGE_MODES = ("flip", "truncate", "empty", "append", "delete")
#: the columns that do not depend on the run's numbers (which call ran it, and how long it took)
RUN_COLUMNS = ("state", "wall_s", "sph_wall_s")


@pytest.fixture(scope="module")
def finished_sweep(engine, tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("sweep_damage")
    (d / "tiny.toml").write_text(TINY.replace("ANGLE", "0.0"))
    assert main(["sweep", str(d / "tiny.toml"), "--vary", "impact.speed=1500,2000", "--set",
                 "simulation.end_time=2.0", "--out", str(d / "sweep"), "--scheduler",
                 engine.cluster.scheduler_address, "--quiet"]) == 0
    return d / "sweep"


def _table(out: Path) -> list[dict]:
    with open(out / "outcomes.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in RUN_COLUMNS} for r in csv.DictReader(fh)]


def _resume_damaged(finished_sweep, engine, capsys, tmp_path, which: int, mode: str, pos: int, mask: int) -> str:
    out = tmp_path / "sweep"
    shutil.copytree(finished_sweep, out)
    (out / "outcomes.csv").unlink()
    files = [out / "sweep.json", out / "scenario.toml"] + sorted(p for p in (out / "points").glob("*/*.json"))
    target = files[which % len(files)]
    good = target.read_bytes()
    b = bytearray(good)
    if mode == "delete":
        target.unlink()
    else:
        b = {"flip": lambda: b[:pos % len(b)] + bytes([b[pos % len(b)] ^ mask]) + b[pos % len(b) + 1:],
             "truncate": lambda: b[:pos % len(b)], "empty": bytearray, "append": lambda: b + b"\n\x00"}[mode]()
        target.write_bytes(bytes(b))
    capsys.readouterr()
    rc = main(["sweep", "--resume", str(out), "--scheduler", engine.cluster.scheduler_address, "--quiet"])
    err = capsys.readouterr().err
    if target.name == "sweep.json" and rc == 2 or target.name == "scenario.toml":   # the copy: always refused
        lines = [ln for ln in err.splitlines() if ln.startswith("taisph: error")]
        assert rc == 2 and len(lines) == 1 and target.name in lines[0] and "Traceback" not in err, err
        return "refused"
    assert rc == 0, (target, mode, err)
    assert _table(out) == _table(finished_sweep), (target, mode)
    return "recovered"


@settings(max_examples=8, derandomize=True, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(which=st.integers(0, 20), mode=st.sampled_from(DAMAGE_MODES), pos=st.integers(0, 1 << 16),
       mask=st.integers(1, 255))
def test_a_damaged_sweep_file_is_recomputed_or_refused(finished_sweep, engine, capsys, which, mode, pos, mask):
    with tempfile.TemporaryDirectory() as tmp:
        _resume_damaged(finished_sweep, engine, capsys, Path(tmp), which, mode, pos, mask)


def test_a_sweep_goes_on_after_its_scenario_file_is_edited_or_moved(finished_sweep, engine, capsys, tmp_path):
    """The points run on the sweep's copy of the scenario: an edited or moved original changes nothing of a
    resume (before: every point failed, 'holds a run of another scenario', or the resume could not start)."""
    original = finished_sweep.parent / "tiny.toml"
    text = original.read_bytes()
    sched = ["--scheduler", engine.cluster.scheduler_address, "--quiet"]
    out = tmp_path / "sweep"
    shutil.copytree(finished_sweep, out)
    try:
        original.write_bytes(text.replace(b"cs_min = 1572.0", b"cs_min = 1500.0"))
        capsys.readouterr()
        # the same command again, not --resume: one line, the sweep as it was
        assert main(["sweep", str(original), "--vary", "impact.speed=1500,2000", "--set", "simulation.end_time=2.0",
                     "--out", str(out), *sched]) == 2
        err = capsys.readouterr().err
        assert "changed since" in err and f"--resume {out}" in err
        assert main(["sweep", "--resume", str(out), *sched]) == 0
        with open(out / "outcomes.csv", newline="") as fh:
            assert [r["state"] for r in csv.DictReader(fh)] == ["reused", "reused"]
        assert _table(out) == _table(finished_sweep)
        original.unlink()
        assert main(["sweep", "--resume", str(out), *sched]) == 0
        assert _table(out) == _table(finished_sweep)
    finally:
        original.write_bytes(text)


@pytest.mark.parametrize("name", ["task.json", "outcome.json"])
def test_a_digit_changed_in_a_cache_is_not_reused(finished_sweep, engine, capsys, tmp_path, name):
    """A cache that still parses but holds another number: measured again, the table unchanged."""
    path = sorted((finished_sweep / "points").glob(f"*/{name}"))[0]
    text = path.read_text()
    key = '"steps": ' if name == "task.json" else '"n_fragments": '
    which = 2 + sorted(p for p in (finished_sweep / "points").glob("*/*.json")).index(path)   # after the sweep files
    assert _resume_damaged(finished_sweep, engine, capsys, tmp_path, which, "flip",
                           text.index(key) + len(key), 0x01) == "recovered"


def test_a_damaged_sweep_json_is_refused_in_one_line(finished_sweep, engine, capsys, tmp_path):
    text = (finished_sweep / "sweep.json").read_text()
    assert _resume_damaged(finished_sweep, engine, capsys, tmp_path, 0, "flip", text.index("1500"), 0x01) \
        == "refused"


@pytest.mark.slow
@settings(max_examples=60, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(which=st.integers(0, 20), mode=st.sampled_from(DAMAGE_MODES), pos=st.integers(0, 1 << 16),
       mask=st.integers(1, 255))
def test_damaged_sweep_files_bigger_run(finished_sweep, engine, capsys, which, mode, pos, mask):
    with tempfile.TemporaryDirectory() as tmp:
        _resume_damaged(finished_sweep, engine, capsys, Path(tmp), which, mode, pos, mask)


def test_a_full_disk_at_the_table_keeps_the_points_and_resumes(finished_sweep, engine, capsys, tmp_path,
                                                               monkeypatch):
    """The outcome table meets a full file system (RLIMIT_FSIZE): one line saying that the points are kept
    and how to continue, and --resume writes the same table from them."""
    import taisph.campaign.table as table_module
    from tests.test_io_disk_full import file_size_limit

    out = tmp_path / "sweep"
    shutil.copytree(finished_sweep, out)
    for name in ("outcomes.csv", "outcomes.h5"):
        (out / name).unlink()
    real = table_module.write_table

    def full(*args, **kwargs):
        with file_size_limit(300):
            return real(*args, **kwargs)

    monkeypatch.setattr(table_module, "write_table", full)
    capsys.readouterr()
    rc = main(["sweep", "--resume", str(out), "--scheduler", engine.cluster.scheduler_address, "--quiet"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("taisph: error")]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "outcomes.csv: File too large" in lines[0] and f"taisph sweep --resume {out}" in lines[0], lines
    monkeypatch.setattr(table_module, "write_table", real)
    assert main(["sweep", "--resume", str(out), "--scheduler", engine.cluster.scheduler_address, "--quiet"]) == 0
    assert _table(out) == _table(finished_sweep)


def _dask(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_lost_scheduler_stops_the_sweep_in_one_line_and_it_resumes(tmp_path, capsys):
    """The sweep's external Dask scheduler is killed while points run: one line naming the scheduler and how to
    go on (exit 2) -- before, distributed's FuturesCancelledError traceback and exit 1 -- and --resume on a new
    scheduler finishes the sweep with the same table as one run straight through."""
    import threading
    import time

    path = tmp_path / "tiny.toml"
    path.write_text(TINY.replace("ANGLE", "0.0"))
    args = ["--vary", "impact.speed=1500,2000,2500", "--set", "simulation.end_time=3.0", "--quiet"]
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"

    def cluster() -> tuple[subprocess.Popen, subprocess.Popen]:
        sched = _dask("scheduler", "--port", str(port), "--no-dashboard")
        time.sleep(3)
        return sched, _dask("worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard")

    sched, worker = cluster()
    out = tmp_path / "sweep"
    try:
        def kill_when_running() -> None:
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline and not list(out.glob("points/*/checkpoint.h5")):
                time.sleep(0.05)
            sched.kill()

        killer = threading.Thread(target=kill_when_running, daemon=True)
        killer.start()
        rc = main(["sweep", str(path), *args, "--out", str(out), "--scheduler", address])
        killer.join()
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if ln.startswith("taisph: error")]
        assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
        assert f"lost the connection to the Dask scheduler at {address}" in lines[0]
        assert f"taisph sweep --resume {out}" in lines[0]
    finally:
        for p in (worker, sched):
            p.kill()
            p.wait()
    sched, worker = cluster()
    try:
        assert main(["sweep", "--resume", str(out), "--scheduler", address, "--quiet"]) == 0
    finally:
        for p in (worker, sched):
            p.kill()
            p.wait()
    straight = tmp_path / "straight"
    with Engine(workers=1, threads_per_worker=1, dashboard=False) as eng:
        assert main(["sweep", str(path), *args, "--out", str(straight), "--scheduler",
                     eng.cluster.scheduler_address]) == 0
    assert _table(out) == _table(straight)
