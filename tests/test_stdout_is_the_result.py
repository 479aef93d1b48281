"""A command's stdout is its result: no library banner in it, from the command or from its workers.

Before (d8c0fe9): ``taisph sweep ... > table.txt`` began with Taichi's "[Taichi] version ..." and
"[Taichi] Starting on arch=x64" lines, two more for each worker process of the embedded cluster, and more in
the middle of the table for a worker restarted; ``taisph run`` began with two of them.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from .test_parallel import TINY

ROOT = Path(__file__).resolve().parent.parent


def _taisph(argv: list[str], cwd: Path, **env) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "ENABLE_TAICHI_HEADER_PRINT"}
    return subprocess.run([sys.executable, "-m", "taisph", *argv], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env={**environ, **env})


def test_a_sweep_prints_its_table_and_nothing_else(tmp_path) -> None:
    (tmp_path / "tiny.toml").write_text(TINY.replace("ANGLE", "0.0"))
    done = _taisph(["sweep", "tiny.toml", "--vary", "impact.speed=1500,2000", "--set", "simulation.end_time=2.0",
                    "--out", "S", "--workers", "2", "--quiet"], tmp_path)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].split()[0] == "impact.speed", done.stdout
    assert not [ln for ln in lines if "Taichi" in ln], done.stdout
    assert len(lines) == 4 and lines[-1].startswith("table:"), done.stdout   # header, two points, the files


def test_a_run_prints_no_banner_and_the_environment_can_turn_it_on(tmp_path) -> None:
    argv = ["run", str(ROOT / "scenarios" / "sod.toml"), "--set", "setup.spacing=0.01", "--set",
            "simulation.end_time=0.01", "--quiet"]
    quiet = _taisph([*argv, "--out", "a"], tmp_path)
    assert quiet.returncode == 0, quiet.stderr
    assert "Taichi" not in quiet.stdout, quiet.stdout
    assert "Taichi" not in quiet.stderr, quiet.stderr
    loud = _taisph([*argv, "--out", "b"], tmp_path, ENABLE_TAICHI_HEADER_PRINT="1")
    assert loud.stdout.startswith("[Taichi] version"), loud.stdout


def test_version_names_the_libraries() -> None:
    out = _taisph(["--version"], ROOT).stdout
    assert out.startswith("taisph ") and "taichi 1." in out and "rebound " in out and "python 3." in out, out
