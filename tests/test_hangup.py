"""A terminal that hangs up (an ssh connection drops, the window closes) loses nothing and fails nothing.

Measured on d8c0fe9 with a run on a pseudo-terminal whose master is then closed (what a dropped connection
does: SIGHUP to the terminal's foreground process group, EIO on every later write to it):
- SIGHUP killed the run on the spot: its checkpoint was the one of step 0, and 12 s of work were lost;
- with SIGHUP ignored (``nohup`` with stderr on the terminal, a disowned job), the run did every step and
  wrote every snapshot, then ended with ``taisph: error: Input/output error`` and exit status 2.
"""

from __future__ import annotations

import errno
import os
import pty
import select
import signal
import sys
import time
from pathlib import Path

import psutil
import pytest

from taisph.interrupts import stop_signals
from taisph.io.checkpoint import read_checkpoint
from taisph.streams import SurvivingStream

from .test_parallel import TINY

ROOT = Path(__file__).resolve().parent.parent
SOD = ROOT / "scenarios" / "sod.toml"


def _on_a_terminal(argv: list[str], hang_up_after: str, wait_s: float, ignore_hup: bool = False,
                   ready=lambda: True) -> int:
    """Run ``taisph ARGV`` on a pseudo-terminal; ``wait_s`` after it printed ``hang_up_after``, close the
    terminal; the exit status (negative: killed by that signal)."""
    pid, fd = pty.fork()
    if pid == 0:   # the child: a session of its own with the terminal as its controlling one
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, signal.SIG_IGN if ignore_hup else signal.SIG_DFL)
        os.execv(sys.executable, [sys.executable, "-m", "taisph", *argv])
    seen, t0 = b"", time.time()
    while hang_up_after.encode() not in seen and time.time() - t0 < 300:
        if select.select([fd], [], [], 0.2)[0]:
            try:
                seen += os.read(fd, 65536)
            except OSError:
                break
    assert hang_up_after.encode() in seen, seen.decode(errors="replace")
    while not ready() and time.time() - t0 < 300:   # e.g. a first checkpoint (the set-up is slow under load)
        if select.select([fd], [], [], 0.2)[0]:
            try:
                seen += os.read(fd, 65536)
            except OSError:
                break
    time.sleep(wait_s)
    os.close(fd)   # the hang-up
    t1 = time.time()
    while time.time() - t1 < 300:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
        time.sleep(0.2)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    raise AssertionError("the command did not end within 300 s of the hang-up")


def test_a_hang_up_stops_the_run_with_its_checkpoint(tmp_path) -> None:
    """Hung up once the run has taken steps (its first output after the set-up's): a run that has taken none
    stops at once, at the set-up's checkpoint (tests/test_stops.py)."""
    out = tmp_path / "A"
    status = _on_a_terminal(["run", str(SOD), "--out", str(out), "--set", "setup.spacing=0.001",
                             "--set", "simulation.end_time=50", "--set", "simulation.output_interval=0.05"],
                            "particles, dim", wait_s=0.5,
                            ready=lambda: (out / "snapshots" / "snap_00001.h5").exists())
    assert status == 130, status
    _, meta = read_checkpoint(out / "checkpoint.h5")
    assert meta["simulation"]["step"] > 0, meta["simulation"]   # the work is kept (it was step 0: killed)


def test_under_nohup_a_hang_up_neither_stops_nor_fails_the_run(tmp_path) -> None:
    out = tmp_path / "B"
    status = _on_a_terminal(["run", str(SOD), "--out", str(out), "--set", "setup.spacing=0.002",
                             "--set", "simulation.end_time=0.1", "--set", "simulation.output_interval=0.05"],
                            "particles, dim", wait_s=0.5, ignore_hup=True)
    assert status == 0, status
    assert len(list((out / "snapshots").glob("snap_*.h5"))) == 3


def test_a_hang_up_stops_a_sweep_and_its_workers(tmp_path) -> None:
    """The hang-up reaches the command and its embedded cluster's workers (one process group); the workers
    ignore it and the command closes them: exit 130, no process left, every point's files whole."""
    (tmp_path / "tiny.toml").write_text(TINY.replace("ANGLE", "0.0"))
    out = tmp_path / "S"
    started = time.time()
    status = _on_a_terminal(["sweep", str(tmp_path / "tiny.toml"), "--vary", "impact.speed=1500,2000", "--set",
                             "simulation.end_time=200.0", "--out", str(out), "--workers", "1"],
                            "points in", wait_s=1.0,
                            ready=lambda: any((out / "points").glob("*/checkpoint.h5")))
    assert status == 130, status

    def left() -> list:
        return [p for p in psutil.process_iter(["cmdline", "create_time", "status"])
                if p.info["create_time"] >= started - 1 and p.info["status"] != psutil.STATUS_ZOMBIE
                and (str(out) in " ".join(p.info["cmdline"] or []) or "spawn_main" in " ".join(p.info["cmdline"] or []))]

    # a worker still ending (its interpreter's tear-down) a moment after the command is not left behind; one
    # that runs on is (once, in a loaded suite, a worker was still there 1 s after the command's exit)
    deadline = time.time() + 10.0
    procs = left()
    while procs and time.time() < deadline:
        time.sleep(0.2)
        procs = left()
    assert not procs, [p.info for p in procs]   # neither the command nor a worker process of its cluster
    assert any((out / "points").glob("*/checkpoint.h5"))


def test_a_stream_whose_reader_is_gone_goes_to_dev_null_and_others_errors_stay() -> None:
    read, write = os.pipe()
    os.close(read)   # the reader is gone: EPIPE (Python ignores SIGPIPE)
    stream = SurvivingStream(os.fdopen(write, "w", buffering=1))
    stream.write("a line nobody reads\n")
    stream.flush()
    assert stream.gone
    assert os.path.samefile(f"/proc/self/fd/{write}", os.devnull)
    stream.close()

    class Full:
        def write(self, text):
            raise OSError(errno.ENOSPC, "No space left on device")

        def fileno(self):
            return 1

    with pytest.raises(OSError, match="No space"):
        SurvivingStream(Full()).write("x")


def test_nohup_keeps_sighup_ignored() -> None:
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        assert signal.SIGHUP not in stop_signals() and signal.SIGTERM in stop_signals()
    finally:
        signal.signal(signal.SIGHUP, previous)
    previous = signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        assert signal.SIGHUP in stop_signals()
    finally:
        signal.signal(signal.SIGHUP, previous)
