"""A batch job's signals stop a command with its work kept: the warning before the time limit (SIGUSR1,
SIGUSR2), a CPU-time limit (SIGXCPU), and the time limit itself, SIGTERM to every process of the job.

Measured on 495fb9e:
- ``taisph run`` killed on the spot by SIGUSR1 (exit 138) or SIGXCPU (152), its checkpoint that of step 0;
- ``taisph sweep`` stopped by SIGTERM to the command or to every process of its job: exit 130, but each
  running point kept the checkpoint of step 0 (Python delivers signals to the main thread only; the points
  run in the workers' threads, and the workers were closed or killed).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from taisph.interrupts import stop_signals
from taisph.io.checkpoint import read_checkpoint

ROOT = Path(__file__).resolve().parent.parent
SOD = str(ROOT / "scenarios" / "sod.toml")
SLOW = ["--set", "setup.spacing=0.001", "--set", "simulation.output_interval=10"]   # ~60 s to t = 50 s


def test_the_batch_signals_are_stop_signals() -> None:
    for name in ("SIGTERM", "SIGHUP", "SIGUSR1", "SIGUSR2", "SIGXCPU"):
        assert getattr(signal, name) in stop_signals(), name


def _step(run_dir: Path) -> int:
    return int(read_checkpoint(run_dir / "checkpoint.h5")[1]["simulation"]["step"])


def _wait_for(proc: subprocess.Popen, paths: list[Path], timeout_s: float = 300.0) -> None:
    t0 = time.time()
    while not all(p.is_file() for p in paths):
        if proc.poll() is not None:
            raise AssertionError(f"the command ended first: {proc.communicate()}")
        assert time.time() - t0 < timeout_s, f"not written within {timeout_s} s: {paths}"
        time.sleep(0.2)


def test_sigusr1_stops_a_run_with_its_checkpoint(tmp_path) -> None:
    """Once the run has taken steps (its first output after the set-up's; a run with none stops at once,
    tests/test_stops.py)."""
    out = tmp_path / "R"
    proc = subprocess.Popen([sys.executable, "-m", "taisph", "run", SOD, "--out", str(out), "--quiet", *SLOW,
                             "--set", "simulation.end_time=50", "--set", "simulation.output_interval=0.05"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(proc, [out / "snapshots" / "snap_00001.h5"])
    time.sleep(0.5)
    proc.send_signal(signal.SIGUSR1)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.splitlines()[-1].startswith("stopped at t = "), err
    assert _step(out) > 0   # it was step 0: killed


@pytest.mark.parametrize("sig, whom", [(signal.SIGUSR1, "job"),
                                      pytest.param(signal.SIGTERM, "command", marks=pytest.mark.slow)],
                         ids=["SIGUSR1-to-the-job", "SIGTERM-to-the-command"])   # the command's path: also below
def test_a_stopped_sweep_keeps_the_work_of_its_running_points(tmp_path, sig, whom) -> None:
    """The job: every process of the command's process group (Slurm signals every process of the job);
    the command: its own process only (``kill PID``, Ctrl-C's path).  Once both points have taken steps
    (their first outputs after the set-up's; a run with none stops at once)."""
    out = tmp_path / "S"
    proc = subprocess.Popen([sys.executable, "-m", "taisph", "sweep", SOD, "--out", str(out), *SLOW,
                             "--set", "simulation.output_interval=0.05", "--vary", "simulation.end_time=40,50",
                             "--workers", "2"], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    points = [out / "points" / f"simulation.end_time={e}" for e in (40, 50)]
    _wait_for(proc, [p / "snapshots" / "snap_00001.h5" for p in points])
    time.sleep(0.5)
    (os.killpg if whom == "job" else os.kill)(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.splitlines()[-1].startswith("taisph: stopped: "), err
    assert "Traceback" not in err and "ERROR" not in err and "Error" not in err, err   # the stop line alone
    for p in points:
        assert _step(p) > 0, p   # it was step 0: the running points' work lost


def test_the_loops_child_process_collision_stops_with_its_command(tmp_path) -> None:
    """``--sph-isolation process``: the collision runs in a child process of the worker.  Before, after a
    SIGTERM to the command (``kill PID``) the command stopped and its workers were closed, but the child ran
    its collision to the end, an orphan."""
    import psutil

    out = tmp_path / "E"
    proc = subprocess.Popen([sys.executable, "-m", "taisph", "evolve", str(ROOT / "scenarios" / "evolve_embryos.toml"),
                             "--out", str(out), "--no-compare", "--years", "400", "--sph-isolation", "process",
                             "--quiet"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.time()
    # once the child has taken steps (its first output after the set-up's): one with none stops at once, at
    # the set-up's checkpoint (tests/test_stops.py)
    while not list(out.glob("collisions/*/run/snapshots/snap_00001.h5")):
        if proc.poll() is not None:
            raise AssertionError(f"the loop ended first: {proc.communicate()}")
        assert time.time() - t0 < 300, "no collision started within 300 s"
        time.sleep(0.2)
    started = [c.parent for c in out.glob("collisions/*/run/checkpoint.h5")]
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)   # the command alone: the child hears nothing of it
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.splitlines()[-1].startswith("taisph: stopped: "), err
    children = [p for p in psutil.process_iter(["cmdline"])
                if "taisph.evolve.sph_task" in " ".join(p.info["cmdline"] or []) and str(out) in
                " ".join(p.info["cmdline"] or [])]
    assert not children, [p.info["cmdline"] for p in children]
    for run in started:
        assert _step(run) > 0, run   # the child wrote its checkpoint where it stopped
