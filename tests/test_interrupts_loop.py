"""Ctrl-C and SIGTERM stop ``taisph sweep`` and ``taisph evolve`` in one line, and ``--resume`` goes on.

Before: the two commands held SIGINT for their whole run (the start-up hold of taisph.interrupts was never
released), a terminal's Ctrl-C reached the embedded cluster's worker processes, which died with pages of
tracebacks, and the command then waited for their tasks forever.  In ``taisph evolve`` REBOUND's integrate
also left its own SIGINT handler behind, which lost every later Ctrl-C.  SIGTERM (a batch scheduler's
time limit) killed both without a word.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rebound

from taisph.interrupts import sigint_handler_kept

from .test_parallel import TINY

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"


def test_sigint_reaches_python_after_a_rebound_integration() -> None:
    # Python's own handler, as in a command typed at a terminal: a test session started in the background
    # (`pytest &`, a CI script) inherits SIGINT ignored, and this test then failed whatever taisph did
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        sim = rebound.Simulation()
        sim.add(m=1.0)
        sim.add(m=1e-3, a=1.0)
        with sigint_handler_kept():
            sim.integrate(10.0)
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(2.0)
    finally:
        signal.signal(signal.SIGINT, previous)


def _start(argv: list[str], cwd: Path) -> subprocess.Popen:
    """``taisph ARGV`` in a session of its own (a terminal's process group), SIGINT at its default."""
    return subprocess.Popen([sys.executable, "-m", "taisph", *argv], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _stop(proc: subprocess.Popen, sig: int, ready, what: str) -> tuple[str, float]:
    t0 = time.time()
    while not ready() and proc.poll() is None and time.time() - t0 < 240:
        time.sleep(0.1)
    assert proc.poll() is None, f"{what} ended before it was stopped: {proc.communicate()}"
    time.sleep(1.0)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, signal.SIGINT)   # as a terminal's Ctrl-C: the whole process group
    else:
        proc.send_signal(sig)                 # as a batch scheduler: the command's process
    t1 = time.time()
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError(f"{what} did not stop within 60 s of the signal") from None
    return err, time.time() - t1


def _one_stop_line(proc: subprocess.Popen, err: str, resume: str) -> None:
    assert proc.returncode == 130, err
    lines = [line for line in err.splitlines() if line.startswith("taisph:") and "dashboard" not in line]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert len(lines) == 1 and lines[0].startswith("taisph: stopped:") and resume in lines[0], err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_sweep_stops_in_one_line_and_resumes(tmp_path, sig) -> None:
    (tmp_path / "tiny.toml").write_text(TINY.replace("ANGLE", "0.0"))
    argv = ["sweep", "tiny.toml", "--vary", "impact.speed=1500,2000", "--set", "simulation.end_time=8.0",
            "--out", "S", "--workers", "1", "--quiet"]
    proc = _start(argv, tmp_path)
    err, _ = _stop(proc, sig, lambda: any((tmp_path / "S" / "points").glob("*/checkpoint.h5")), "the sweep")
    _one_stop_line(proc, err, "taisph sweep --resume S")
    if sig != signal.SIGINT:
        return
    done = subprocess.run([sys.executable, "-m", "taisph", "sweep", "--resume", "S", "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "resumed" in done.stdout


def test_the_loop_stops_in_one_line_while_it_waits_for_a_collision(tmp_path) -> None:
    """Ctrl-C after the N-body integration handed its first collision to the SPH workers, with the progress
    display on: the stop line starts a line of its own (the interrupted display ends without a newline)."""
    out = tmp_path / "E"
    proc = _start(["evolve", str(SCENARIOS / "evolve_embryos.toml"), "--out", str(out), "--no-compare",
                   "--years", "400"], tmp_path)
    err, took = _stop(proc, signal.SIGINT, lambda: any((out / "collisions").glob("*/run/checkpoint.h5")),
                      "the loop")
    _one_stop_line(proc, err, f"taisph evolve --resume {out}")
    assert took < 30
