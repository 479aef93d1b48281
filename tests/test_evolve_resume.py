"""``taisph evolve`` killed with SIGKILL mid-run and resumed ends with the same collision list and final water
as an uninterrupted run (tiny system, ``merge`` outcome, two realisations), bit for bit."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.cli import main

from .helpers import tiny_system_toml

ROOT = Path(__file__).resolve().parent.parent

# Six embryos on crossing orbits near 1 au. The bodies are given a density of 1e-4 kg/m^3 — radii
# ~0.004 au, inflated ~100x — ONLY so that this test sees collisions within a few tens of years.
TINY = tiny_system_toml("tiny", density=1.0e-4, years=250)

ARGS = ["--outcome", "merge", "--realisations", "2", "--no-compare", "--quiet"]


def _result(out: Path) -> dict:
    report = json.loads((out / "report.json").read_text())
    res = {}
    for s in report["systems"]:
        key = f"{s['model']}/r{s['realisation']}"
        res[key] = {"collisions": [(c["id"], c["time_yr"], c["target"], c["projectile"], c["v_imp_ms"],
                                    c["angle_deg"]) for c in s["collisions"]],
                    "water": {n: p["water_kg"] for n, p in s["planets"].items()},
                    "a": {n: p["a_au"] for n, p in s["planets"].items()},
                    "t": s["t_yr"], "debris": s["water_in_debris_kg"]}
    return res


def test_sigkill_and_resume_equals_uninterrupted_run(tmp_path):
    system = tmp_path / "tiny.toml"
    system.write_text(TINY)
    straight = tmp_path / "straight"
    assert main(["evolve", str(system), *ARGS, "--out", str(straight)]) == 0
    expected = _result(straight)
    assert sum(len(v["collisions"]) for v in expected.values()) >= 2

    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "taisph", "evolve", str(system), *ARGS, "--out", str(killed)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ledger = killed / "merge" / "r0" / "collisions.json"
    deadline = time.monotonic() + 300
    while not ledger.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (killed / "report.json").exists(), "the run ended before it was killed: make it longer"
    last = max(int(p.stem) for p in (killed / "merge" / "r1" / "snapshots").glob("*.json"))
    assert json.loads((killed / "merge" / "r1" / "snapshots" / f"{last:05d}.json").read_text())["t_yr"] < 250

    assert main(["evolve", "--resume", str(killed), "--quiet"]) == 0
    assert _result(killed) == expected



def test_a_system_stopped_before_its_first_snapshot_starts_again(tmp_path, capsys):
    """Killed after r0 wrote snapshot 0 but before r1 did: --resume starts r1 from t = 0 (it had refused,
    "no snapshot to resume from", and the run directory could then be neither resumed nor run again)."""
    system = tmp_path / "tiny.toml"
    system.write_text(TINY)
    run = tmp_path / "run"
    assert main(["evolve", str(system), *ARGS, "--out", str(run)]) == 0
    expected = _result(run)
    (run / "report.json").unlink()
    for p in (run / "merge" / "r1" / "snapshots").iterdir():
        p.unlink()
    (run / "merge" / "r1" / "collisions.json").unlink(missing_ok=True)
    capsys.readouterr()
    assert main(["evolve", "--resume", str(run), "--quiet"]) == 0
    assert "merge/r1: no snapshot to resume from; it starts again from t = 0" in capsys.readouterr().err
    assert _result(run) == expected


@pytest.mark.slow
@settings(max_examples=12, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(delay=st.floats(0.5, 6.0))
def test_sigkill_at_any_moment_and_resume_equals_uninterrupted_run(tmp_path_factory, delay):
    """The same, killed after a random delay (start-up, the first snapshots, a collision, the last
    snapshots or the report), also before a system wrote its first snapshot."""
    tmp = tmp_path_factory.mktemp("kill_any")
    system = tmp / "tiny.toml"
    system.write_text(TINY)
    straight = tmp / "straight"
    assert main(["evolve", str(system), *ARGS, "--out", str(straight)]) == 0
    killed = tmp / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "taisph", "evolve", str(system), *ARGS, "--out", str(killed)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    if (killed / "evolve.json").exists():
        assert main(["evolve", "--resume", str(killed), "--quiet"]) == 0
    else:   # killed before the run directory was set up: the same command again
        assert main(["evolve", str(system), *ARGS, "--out", str(killed)]) == 0
    assert _result(killed) == _result(straight)
