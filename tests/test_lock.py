"""One writer per run directory (taisph.io.lock): a second process is refused in one line or waits, a killed
holder leaves no stale lock, and the lock excludes under contention, across the unlink race of its release.

Before the lock two processes wrote one directory at once: ``taisph run --resume D`` beside the run still
writing D doubled rows of ``conserved.csv`` (19 lines instead of 12), and two ``taisph evolve`` campaigns
sharing ``--collisions-dir`` (as its help invites) each ran the same collisions into the same folders (logs of
20-23 lines instead of 12).
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

import taisph.io.lock as lock
from taisph.cli import main
from taisph.errors import DirectoryInUse
from taisph.io.lock import LOCK_NAME, entries, exclusive
from taisph.parallel.tasks import run_scenario

from .helpers import tiny_system_toml
from .test_parallel import TINY

ROOT = Path(__file__).resolve().parent.parent

HOLD = textwrap.dedent("""
    import sys
    from taisph.io.lock import exclusive
    with exclusive(sys.argv[1]):
        print("held", flush=True)
        sys.stdin.read()
""")


@contextmanager
def held_by_another_process(directory: Path):
    """A child process holding the lock on ``directory`` until the block ends."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(directory)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert proc.stdout.readline().strip() == "held"
        yield proc
    finally:
        if proc.poll() is None:
            proc.stdin.close()
            proc.wait(timeout=30)


def test_a_second_process_is_refused_with_the_holder_and_can_go_on_after(tmp_path):
    d = tmp_path / "run"
    with held_by_another_process(d) as proc:
        assert (d / LOCK_NAME).is_file()
        with pytest.raises(DirectoryInUse) as err:
            with exclusive(d):
                pass
        msg = str(err.value)
        assert "\n" not in msg and str(d) in msg and f"pid {proc.pid} " in msg and "-c" in msg
        assert "one process at a time writes a run directory" in msg
    with exclusive(d):   # released: taken at once
        assert (d / LOCK_NAME).is_file()
    assert not d.exists()   # made by the lock and nothing written into it: removed again


def test_a_holder_killed_with_sigkill_leaves_no_stale_lock(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    (d / "kept.txt").write_text("x")
    with held_by_another_process(d) as proc:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        assert (d / LOCK_NAME).is_file()   # its file stays, its lock went with it
        with exclusive(d):
            assert "pid" in (d / LOCK_NAME).read_text() and str(os.getpid()) in (d / LOCK_NAME).read_text()
    assert [p.name for p in d.iterdir()] == ["kept.txt"]   # a directory that was there stays, its files too


def test_waiting_takes_the_lock_when_the_holder_ends(tmp_path):
    d = tmp_path / "run"
    took = []
    with held_by_another_process(d) as proc:
        t = threading.Thread(target=lambda: took.append(_take_waiting(d)))
        t.start()
        time.sleep(1.0)
        assert not took   # still waiting
        proc.stdin.close()
        proc.wait(timeout=30)
        t.join(timeout=30)
    assert took == [True]


def _take_waiting(d: Path) -> bool:
    with exclusive(d, wait=True):
        return (d / LOCK_NAME).is_file()


def test_re_entrant_in_a_thread_and_exclusive_between_threads(tmp_path):
    d = tmp_path / "run"
    seen = []

    def other():
        try:
            with exclusive(d):
                seen.append("took")
        except DirectoryInUse as exc:
            seen.append(str(exc))

    with exclusive(d):
        with exclusive(d):   # a stage inside its command
            pass
        assert (d / LOCK_NAME).is_file()   # still held after the inner block
        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert len(seen) == 1 and "in use by" in seen[0]


CONTEND = textwrap.dedent("""
    import os, random, sys, time
    import taisph.io.lock as lock
    lock.POLL_S = 0.002
    d, rounds, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    rng = random.Random(seed)
    counter, inside = os.path.join(d, "counter"), os.path.join(d, "inside")
    for _ in range(rounds):
        with lock.exclusive(d, wait=True):
            assert not os.path.exists(inside), "two holders at once"
            open(inside, "w").close()
            n = int(open(counter).read())
            time.sleep(rng.random() * 0.004)
            open(counter, "w").write(str(n + 1))
            os.remove(inside)
        time.sleep(rng.random() * 0.002)
""")


def test_no_two_holders_at_once_under_contention(tmp_path):
    """Six processes take and give the lock 25 times each with random pauses, every release unlinking the
    lock file while others wait on it: an unsafe counter increment under the lock counts to 150."""
    d = tmp_path / "run"
    d.mkdir()
    (d / "counter").write_text("0")
    procs = [subprocess.Popen([sys.executable, "-c", CONTEND, str(d), "25", str(seed)], cwd=ROOT,
                              stderr=subprocess.PIPE, text=True) for seed in range(6)]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert all(p.returncode == 0 for p in procs), errs
    assert (d / "counter").read_text() == "150"
    assert not (d / LOCK_NAME).exists()


def test_a_file_system_without_locks_goes_on_after_one_warning(tmp_path, monkeypatch, capsys):
    def no_locks(fd, op):
        raise OSError(errno.ENOSYS, "Function not implemented")

    monkeypatch.setattr(lock.fcntl, "flock", no_locks)
    d = tmp_path / "run"
    for _ in range(2):
        with exclusive(d):
            (d / "f").write_text("x")
    err = capsys.readouterr().err
    assert err.count("taisph: warning: cannot lock") == 1 and "no file locks" in err


def test_where_the_directory_cannot_be_made_the_command_says_why(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with exclusive(blocker / "run"):   # unlocked: the command's own first write names the problem
        with pytest.raises(OSError):
            (blocker / "run").mkdir()
    with exclusive(blocker):   # a file where the directory should be
        pass
    assert blocker.read_text() == "x"


def test_entries_skip_the_lock_file(tmp_path):
    d = tmp_path / "run"
    assert entries(d) == []
    with exclusive(d):
        assert entries(d) == []
        (d / "a").write_text("x")
        assert entries(d) == [d / "a"]


# ---------------------------------------------------------------------------------------------- the commands
def _refused(argv: list[str], d: Path, capsys) -> str:
    before = sorted((p.relative_to(d), p.read_bytes() if p.is_file() else None) for p in d.rglob("*")) \
        if d.is_dir() else None
    with held_by_another_process(d) as proc:
        assert main(argv) == 2
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.startswith("taisph: error:")]
        assert len(lines) == 1 and "Traceback" not in err, err
        assert f"{d} is in use by pid {proc.pid} " in lines[0]
    after = sorted((p.relative_to(d), p.read_bytes() if p.is_file() else None) for p in d.rglob("*")) \
        if d.is_dir() else None
    assert after == before   # nothing written, nothing removed
    return lines[0]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("lock") / "tiny.toml"
    path.write_text(TINY.replace("ANGLE", "0.0"))
    return path


@pytest.fixture(scope="module")
def finished_run(tiny, tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("lock_run") / "run"
    assert main(["run", str(tiny), "--out", str(d), "--set", "simulation.end_time=1.0", "--quiet"]) == 0
    return d


def test_run_resume_overwrite_and_fresh_are_refused_while_another_process_writes(finished_run, tiny, capsys):
    _refused(["run", "--resume", str(finished_run), "--set", "simulation.end_time=2.0", "--quiet"],
             finished_run, capsys)
    _refused(["run", str(tiny), "--out", str(finished_run), "--overwrite", "--quiet"], finished_run, capsys)
    fresh = finished_run.parent / "fresh"
    _refused(["run", str(tiny), "--out", str(fresh), "--quiet"], fresh, capsys)


def test_sweep_evolve_and_pipeline_are_refused_while_another_process_writes(tiny, tmp_path, capsys):
    _refused(["sweep", str(tiny), "--vary", "impact.speed=1500,2000", "--out", str(tmp_path / "sweep"),
              "--workers", "1", "--quiet"], tmp_path / "sweep", capsys)
    system = tmp_path / "system.toml"
    system.write_text(tiny_system_toml("locked", density=1.0, years=1.0))
    _refused(["evolve", str(system), "--outcome", "scaling", "--out", str(tmp_path / "evolve"), "--quiet"],
             tmp_path / "evolve", capsys)
    _refused(["pipeline", str(tiny), "--out", str(tmp_path / "pipe")], tmp_path / "pipe", capsys)


RUN_TASK = textwrap.dedent("""
    import sys
    import taisph.runtime as runtime
    from taisph.parallel.tasks import run_scenario
    runtime.init(arch="cpu", precision="f64")   # as the tests' own runtime (conftest.py)
    print(run_scenario(sys.argv[1], sys.argv[2], sys.argv[3:])["state"], flush=True)
""")


def test_a_task_on_a_run_another_process_writes_waits_and_reuses_it(tiny, tmp_path):
    """The same collision of two campaigns sharing a collisions directory: the second task waits for the
    first (stopped with SIGSTOP once it writes, so that it is surely still running) and then reuses its run,
    whose log and snapshots are those of one run straight through."""
    over = ["simulation.end_time=3.0"]
    straight = tmp_path / "straight"
    assert run_scenario(tiny, straight, over)["state"] == "ran"
    d = tmp_path / "shared"
    first = subprocess.Popen([sys.executable, "-c", RUN_TASK, str(tiny), str(d), *over], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not (d / "scenario.toml").is_file() and first.poll() is None and time.time() - t0 < 120:
        time.sleep(0.002)
    first.send_signal(signal.SIGSTOP)
    assert first.poll() is None, first.communicate()
    second: list[dict] = []
    t = threading.Thread(target=lambda: second.append(run_scenario(tiny, d, over)))
    t.start()
    time.sleep(1.0)
    assert not second   # waiting for the first
    first.send_signal(signal.SIGCONT)
    out, err = first.communicate(timeout=300)
    t.join(timeout=300)
    assert first.returncode == 0 and out.split()[-1] == "ran", err
    assert second[0]["state"] == "reused"
    assert (d / "conserved.csv").read_bytes() == (straight / "conserved.csv").read_bytes()
    names = sorted(p.name for p in (straight / "snapshots").iterdir())
    assert names == sorted(p.name for p in (d / "snapshots").iterdir())
    assert all((d / "snapshots" / n).read_bytes() == (straight / "snapshots" / n).read_bytes() for n in names)
    assert not (d / LOCK_NAME).exists()
