"""A run killed with SIGKILL in the middle leaves only complete files, and ``taisph run --resume`` continues it
to the same final state, bit for bit, as a run straight through (checkpoints are written at every output)."""

import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from taisph.cli import main
from taisph.io import list_snapshots, read_snapshot
from taisph.io.atomic import is_temp_file
from taisph.io.conserved import ConservedLog
from taisph.io.lock import LOCK_NAME
from taisph.run import Runner

from .helpers import scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
# 276 particles; 16 outputs, so the kill after the second one lands well before the end
OVERRIDES = ["setup.spacing=0.4", "simulation.end_time=8.0", "simulation.output_interval=0.5",
             "integrator.reorder_interval=7"]


def _read_everything(run_dir: Path) -> list[Path]:
    """Open and fully read every file of the run directory; returns the temporary files left behind."""
    temps = []
    for p in sorted(run_dir.rglob("*")):
        if p.is_dir():
            continue
        if is_temp_file(p):
            temps.append(p)
            continue
        if p.suffix == ".h5":
            with h5py.File(p, "r") as f:
                f.visititems(lambda _, obj: obj[()] if isinstance(obj, h5py.Dataset) else None)
                dict(f.attrs)
        elif p.suffix == ".csv":
            log = ConservedLog.read(p)
            assert len(log["time"]) >= 1
        elif p.suffix == ".toml":
            tomllib.loads(p.read_text())
        elif p.suffix == ".xdmf":
            ET.parse(p)
        elif p.name == LOCK_NAME:   # the killed run's lock file: its lock went with it (taisph.io.lock)
            assert json.loads(p.read_text())["pid"] > 0
        else:
            raise AssertionError(f"unexpected file in the run directory: {p}")
    return temps


@pytest.fixture(scope="module")
def straight(tmp_path_factory) -> Path:
    """The run straight through, to compare the stopped-and-resumed ones with."""
    out = tmp_path_factory.mktemp("straight") / "run"
    Runner.fresh(scenario("rubber_rings"), out, OVERRIDES).run(progress=False)
    return out


def _start(run_dir: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "taisph", "run", str(scenario("rubber_rings")), "--out", str(run_dir), "--quiet"]
    for o in OVERRIDES:
        cmd += ["--set", o]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_two_outputs(proc: subprocess.Popen, run_dir: Path) -> None:
    deadline = time.time() + 180.0
    while time.time() < deadline and proc.poll() is None:
        if (run_dir / "snapshots").is_dir() and len(list_snapshots(run_dir)) >= 2:
            break
        time.sleep(0.01)
    assert proc.poll() is None, f"the run ended before it could be stopped: {proc.stderr.read().decode()}"


def _same_as_straight(run_dir: Path, straight: Path) -> None:
    sa, sb = list_snapshots(straight), list_snapshots(run_dir)
    assert [p.name for p in sa] == [p.name for p in sb] and len(sa) == 17
    da, aa = read_snapshot(sa[-1])
    db, ab = read_snapshot(sb[-1])
    assert aa["time"] == ab["time"] == 8.0 and aa["step"] == ab["step"]
    for key in ("x", "v", "rho", "e", "deviatoric_stress", "id"):
        assert np.array_equal(da[key], db[key]), key      # bit-exact, not merely close
    la = ConservedLog.read(straight / "conserved.csv")
    lb = ConservedLog.read(run_dir / "conserved.csv")
    assert np.array_equal(la["time"], lb["time"]) and np.array_equal(la["e_total"], lb["e_total"])


def test_kill_9_then_resume_is_bit_exact(tmp_path, straight) -> None:
    killed = tmp_path / "killed"
    proc = _start(killed)
    try:
        _wait_for_two_outputs(proc, killed)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    n_at_kill = len(list_snapshots(killed))
    assert 2 <= n_at_kill < 17                            # killed mid-run: 17 outputs (t = 0 ... 8) at the end
    temps = _read_everything(killed)                      # every complete file is readable, none truncated
    assert all(p.name.startswith(".") for p in temps)     # leftovers are hidden temporaries, ignored by listings
    assert (killed / LOCK_NAME).is_file()                 # its lock file stays, not its lock: resume takes it

    assert main(["run", "--resume", str(killed), "--quiet"]) == 0
    assert not (killed / LOCK_NAME).exists()
    _read_everything(killed)
    _same_as_straight(killed, straight)


def test_sigterm_stops_at_a_step_boundary_and_resumes_bit_exact(tmp_path, straight) -> None:
    """SIGTERM (a batch scheduler's time limit) or Ctrl-C between outputs: the run finishes the step it is
    in, writes its checkpoint there (not at an output) and exits with 130; the resumed run ends bit for bit
    where the straight one does, so the checkpoint held a complete step."""
    stopped = tmp_path / "stopped"
    proc = _start(stopped)
    try:
        _wait_for_two_outputs(proc, stopped)
        time.sleep(0.05)   # between two outputs
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert b"checkpoint is written" in out + err
    from taisph.io.checkpoint import read_checkpoint

    _, meta = read_checkpoint(stopped / "checkpoint.h5")
    assert meta["simulation"]["step"] > 0
    assert main(["run", "--resume", str(stopped), "--quiet"]) == 0
    _same_as_straight(stopped, straight)
