"""A full disk, a quota or a failing device while taisph writes: one line, and nothing is lost.

Found by running on small tmpfs file systems (2026-12-24): when the disk filled up during a checkpoint,
HDF5 itself met the failed write, and ``taisph run`` ended in a page of h5py's "Can't decrement id ref
count" and a segmentation fault; REBOUND's ``save_to_file`` wrote truncated ``.bin`` files without a word.
Now every HDF5 file is built in memory and written with Python's file I/O (:func:`taisph.io.hdf5.write_file`),
and the loop's REBOUND snapshots likewise (:func:`taisph.evolve.loop.binary_image`).

The failing write is injected with ``RLIMIT_FSIZE`` (every write past a file size fails with EFBIG, as a
full disk fails with ENOSPC): no privileges needed, and the limit picks the point of failure.  A test on
a real full file system (a tmpfs of a few hundred kB) needs ``mount`` and is ``slow``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.io import hdf5
from taisph.io.atomic import is_temp_file
from taisph.io.checkpoint import read_checkpoint, write_checkpoint
from taisph.io.snapshots import read_snapshot, write_snapshot

from .helpers import scenario

resource = pytest.importorskip("resource")   # POSIX only
pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGXFSZ"), reason="needs RLIMIT_FSIZE and SIGXFSZ")

SETTINGS = dict(deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
_rng = np.random.default_rng(11)
ARRAYS = {"x": _rng.normal(size=(300, 3)), "rho": _rng.uniform(size=300), "id": np.arange(300, dtype=np.int64),
          "flag": _rng.uniform(size=300) < 0.5, "scalar": np.array(2.5)}
META = {"time": 0.3, "step": 12, "scenario": 'name = "Ärger"\n'}
RINGS = scenario("rubber_rings")
SMALL = ["setup.spacing=0.4", "simulation.output_interval=0.25", "simulation.end_time=1.0"]


@contextmanager
def file_size_limit(limit: int):
    """Writes past ``limit`` bytes of any file fail with EFBIG in this process while the block runs."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    old = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, old)


def _fill(f: h5py.File) -> None:
    f.attrs["meta"] = "a text"
    g = f.create_group("group")
    g.attrs["t"] = 1.5
    for name, value in ARRAYS.items():
        g.create_dataset(name, data=value)
    f.create_dataset("packed", data=np.ones(5000), compression="gzip", shuffle=True)


@pytest.mark.parametrize("sealed", [False, True])
def test_the_memory_image_is_the_file_hdf5_writes(tmp_path, sealed) -> None:
    on_disk = tmp_path / "disk.h5"
    with h5py.File(on_disk, "w", userblock_size=hdf5.USERBLOCK if sealed else 0) as f:
        _fill(f)
    with hdf5.write_file(tmp_path / "memory.h5", sealed=sealed) as f:
        _fill(f)
    want, got = on_disk.read_bytes(), (tmp_path / "memory.h5").read_bytes()
    if sealed:   # HDF5 leaves the user block zero; the seal fills its start
        assert got[:len(hdf5.MAGIC)] == hdf5.MAGIC and got[hdf5.USERBLOCK:] == want[hdf5.USERBLOCK:]
        hdf5.check_seal("test file", tmp_path / "memory.h5")
    else:
        assert got == want
    assert sorted(p.name for p in tmp_path.iterdir()) == ["disk.h5", "memory.h5"]


def test_a_writer_that_raises_writes_nothing(tmp_path) -> None:
    with pytest.raises(KeyError):
        with hdf5.write_file(tmp_path / "x.h5") as f:
            f["a"] = np.arange(3)
            f["missing"].attrs["t"] = 1.0
    assert list(tmp_path.iterdir()) == []


@settings(max_examples=60, **SETTINGS)
@given(limit=st.integers(0, 40_000), which=st.sampled_from(["checkpoint", "snapshot"]))
def test_a_write_failing_at_any_byte_keeps_the_old_file_and_names_the_new(tmp_path_factory, limit, which) -> None:
    """Every point of failure: the write either lands whole or raises one OSError naming the final file,
    the file written before stays as it was, and no temporary file is left."""
    d = tmp_path_factory.mktemp("limit")
    old = {**ARRAYS, "x": ARRAYS["x"] * 2}
    if which == "checkpoint":
        path = d / "checkpoint.h5"
        write_checkpoint(path, old, META)
        before = path.read_bytes()
        write = lambda: write_checkpoint(path, ARRAYS, META)  # noqa: E731
    else:
        path = write_snapshot(d, 0, old, {"time": 0.5})
        before = path.read_bytes()
        write = lambda: write_snapshot(d, 0, ARRAYS, {"time": 0.5})  # noqa: E731
    try:
        with file_size_limit(limit):
            write()
    except OSError as exc:
        assert exc.filename == str(path), exc
        assert path.read_bytes() == before
    else:
        assert path.stat().st_size <= limit
        got = read_checkpoint(path)[0] if which == "checkpoint" else read_snapshot(path)[0]
        assert got["x"].tobytes() == ARRAYS["x"].tobytes()
    assert not [p for p in path.parent.iterdir() if is_temp_file(p)]


def test_a_figure_is_written_whole_or_not_at_all(tmp_path) -> None:
    from matplotlib.figure import Figure

    from taisph.io.figure import save_figure

    fig = Figure(figsize=(4, 3))
    fig.subplots().plot(np.arange(50), _rng.normal(size=50))
    path = save_figure(fig, tmp_path / "plots" / "a.png")
    before = path.read_bytes()
    assert before.startswith(b"\x89PNG")
    fig.subplots().plot([0, 1], [1, 0])
    with pytest.raises(OSError) as info, file_size_limit(len(before) // 2):
        save_figure(fig, path)
    assert info.value.filename == str(path) and path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == ["a.png"]


def test_the_rebound_image_is_what_save_to_file_writes(tmp_path) -> None:
    """binary_image relies on REBOUND's stream being the one-snapshot archive: checked on a loop system."""
    import rebound

    from taisph.evolve.loop import binary_image, default_dt_code, initial_simulation
    from taisph.evolve.system import load_evolve_system

    from .helpers import tiny_system_toml

    (tmp_path / "sys.toml").write_text(tiny_system_toml("full", density=5.0, years=1.0, seed=3))
    es = load_evolve_system(tmp_path / "sys.toml")
    sim, _ = initial_simulation(es, 0, "trace", default_dt_code(es))
    sim.integrate(sim.t + 0.05)
    sim.save_to_file(str(tmp_path / "a.bin"))
    image = binary_image(sim)
    assert image == (tmp_path / "a.bin").read_bytes()
    back = rebound.Simulationarchive(str(tmp_path / "a.bin"))[-1]
    assert back.N == sim.N and back.t == sim.t


def test_a_truncated_nbody_archive_is_an_error_when_written(tmp_path) -> None:
    """save_to_file ignores a failed write; _check_archive reads the archive back and counts."""
    import rebound

    from taisph.nbody.simulate import _check_archive

    sim = rebound.Simulation()
    sim.add(m=1.0)
    for i in range(10):
        sim.add(m=1e-6, a=1.0 + 0.05 * i)
    path = tmp_path / "a.bin"
    for k in range(3):
        sim.integrate(float(k))
        sim.save_to_file(str(path), delete_file=k == 0)
    _check_archive(path, 3)
    whole = path.read_bytes()
    path.write_bytes(whole[: len(whole) - 100])
    with pytest.raises(OSError, match="reads back 2 of its 3 snapshots") as info:
        _check_archive(path, 3)
    assert info.value.filename == str(path)


def _cli_limited(limit: int, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    def limit_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

    return subprocess.run([sys.executable, "-m", "taisph", *args], capture_output=True, text=True,
                          preexec_fn=limit_files, timeout=600, env=env)


def _index(cache: Path) -> bytes | None:
    """Taichi's index of the cached kernels (None: there is none)."""
    path = cache / "ticache.tcb"
    return path.read_bytes() if path.is_file() else None


def _snapshots(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run_dir / "snapshots").glob("snap_*.h5"))}


@pytest.fixture(scope="module")
def straight_run(tmp_path_factory) -> Path:
    from taisph.run import Runner

    out = tmp_path_factory.mktemp("straight") / "run"
    Runner.fresh(RINGS, out, SMALL).run(progress=False)
    return out


def test_taisph_run_failing_its_first_write_keeps_nothing_and_says_so(tmp_path) -> None:
    """The first snapshot (52 kB) cannot be written: one line, and no run directory is left behind.  And
    Taichi's kernel cache is left as it was: the process used to write the cache's index at exit, cut short
    at the file-size limit (64,460 bytes to 6,000), and the next process to end then deleted every cached
    kernel (:mod:`taisph.caches`).  The process is given a kernel cache of its own, empty, so that it has
    kernels to write there, and the session's cache takes no harm if it did."""
    out = tmp_path / "run"
    cache = tmp_path / "ticache"
    cache.mkdir()
    res = _cli_limited(6_000, "run", str(RINGS), "--out", str(out), "--quiet", "--threads", "1",
                       *sum((["--set", o] for o in SMALL), []),
                       env={**os.environ, "TI_OFFLINE_CACHE_FILE_PATH": str(cache)})
    lines = [ln for ln in res.stderr.splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
    assert res.returncode == 2, res.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("taisph: error: cannot write the run directory"), lines
    assert "File too large" in lines[0] and "snap_00000.h5" in lines[0], lines
    assert "nothing was kept: run the same command again" in lines[0]
    assert not out.exists()
    assert _index(cache) is None, "the kernel cache's index was written on the full file system at the end"


@pytest.mark.parametrize("writer", ["write_snapshot", "write_checkpoint", "write_xdmf", "ConservedLog.append"])
@pytest.mark.parametrize("k", [2, 4])
def test_taisph_run_on_a_full_disk_stops_in_one_line_and_resumes_to_the_same_run(
        tmp_path, straight_run, monkeypatch, capsys, writer, k) -> None:
    """The k-th call of one of the run's writers meets a file system that takes no more bytes (the real
    writer, under RLIMIT_FSIZE; the conservation log's row is cut after 20 bytes, as a full disk cuts an
    append): one line naming the file and the checkpoint kept; --resume then finishes the run to the same
    snapshots and conservation log, bit for bit."""
    import taisph.run as run_module
    from taisph import cli
    from taisph.io.conserved import ConservedLog
    from taisph.run import Runner

    owner, name = (ConservedLog, "append") if writer == "ConservedLog.append" else (run_module, writer)
    real, calls = getattr(owner, name), []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) != k:
            return real(*args, **kwargs)
        limit = args[0].path.stat().st_size + 20 if owner is ConservedLog else 1_000
        with file_size_limit(limit):
            return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, failing)
    out = tmp_path / "run"
    rc = cli.main(["run", str(RINGS), "--out", str(out), "--quiet", *sum((["--set", o] for o in SMALL), [])])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("taisph:")]   # beside the run's own "N particles"
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("taisph: error: cannot write ") and "File too large" in lines[0], lines
    assert (".csv" if owner is ConservedLog else {"write_snapshot": "snap_", "write_checkpoint": "checkpoint.h5",
                                                   "write_xdmf": "run.xdmf"}[writer]) in lines[0], lines
    assert f"taisph run --resume {out}" in lines[0] and "last checkpoint at t = " in lines[0], lines
    assert not [p for p in out.rglob("*") if is_temp_file(p)]
    monkeypatch.setattr(owner, name, real)
    Runner.resume(out).run(progress=False)
    assert _snapshots(out) == _snapshots(straight_run)
    assert (out / "conserved.csv").read_text() == (straight_run / "conserved.csv").read_text()


@pytest.mark.parametrize("k", [1, 6])
def test_taisph_evolve_on_a_full_disk_stops_in_one_line_and_resumes_to_the_same_run(
        tmp_path, monkeypatch, capsys, k) -> None:
    """The loop's k-th REBOUND snapshot meets a full file system (k = 1: the one at t = 0): one line,
    no ``.json`` for the snapshot that failed, and --resume ends as the uninterrupted run did."""
    import json

    from taisph import cli
    from taisph.evolve.loop import SystemRun

    from .helpers import tiny_system_toml

    (tmp_path / "tiny.toml").write_text(tiny_system_toml("tiny", density=1.0e-4, years=60))
    args = ["--outcome", "merge", "--realisations", "1", "--no-compare", "--quiet"]
    assert cli.main(["evolve", str(tmp_path / "tiny.toml"), *args, "--out", str(tmp_path / "straight")]) == 0
    real, calls = SystemRun.save_snapshot, []

    def failing(self):
        calls.append(1)
        if len(calls) != k:
            return real(self)
        with file_size_limit(2_500):   # the .json (2.1 kB) would fit, the .bin (3.5-12 kB) does not
            return real(self)

    monkeypatch.setattr(SystemRun, "save_snapshot", failing)
    out = tmp_path / "run"
    capsys.readouterr()
    rc = cli.main(["evolve", str(tmp_path / "tiny.toml"), *args, "--out", str(out)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("taisph:")]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert f"{k - 1:05d}.bin: File too large" in lines[0] and f"taisph evolve --resume {out}" in lines[0], lines
    snaps = out / "merge" / "r0" / "snapshots"
    assert not (snaps / f"{k - 1:05d}.json").exists() and not [p for p in snaps.iterdir() if is_temp_file(p)]
    monkeypatch.setattr(SystemRun, "save_snapshot", real)
    assert cli.main(["evolve", "--resume", str(out), "--quiet"]) == 0

    def result(run: Path) -> dict:
        s = json.loads((run / "report.json").read_text())["systems"][0]
        return {key: s[key] for key in ("collisions", "planets", "t_yr", "water_in_debris_kg")}

    assert result(out) == result(tmp_path / "straight")
    assert (out / "merge/r0/collisions.json").read_bytes() == \
        (tmp_path / "straight/merge/r0/collisions.json").read_bytes()


@pytest.mark.slow
def test_a_real_full_file_system(tmp_path, straight_run) -> None:
    """The same on a tmpfs that fills up (ENOSPC), at several sizes; needs mount (root)."""
    from taisph.run import Runner

    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        for size in (64, 160, 320):
            subprocess.run(["mount", "-o", f"remount,size={size}k", str(mnt)], check=True)
            out = mnt / f"run{size}"
            res = subprocess.run([sys.executable, "-m", "taisph", "run", str(RINGS), "--out", str(out), "--quiet",
                                  "--threads", "1", *sum((["--set", o] for o in SMALL), [])],
                                 capture_output=True, text=True, timeout=600)
            lines = [ln for ln in res.stderr.splitlines() if ln.startswith("taisph:")]
            assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr[-3000:]
            assert "No space left on device" in lines[0] and "cannot write" in lines[0], lines
            subprocess.run(["mount", "-o", "remount,size=8m", str(mnt)], check=True)
            if out.exists():
                Runner.resume(out).run(progress=False)
                assert _snapshots(out) == _snapshots(straight_run)
            shutil.rmtree(out, ignore_errors=True)
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
    assert os.path.ismount(mnt) is False
