"""A command started in a directory that was removed under its shell (another job cleaned it, a checkout
dropped it): one line that names it, exit 2.

Measured on 495fb9e: ``taisph run`` ended with ``taisph: error: No such file or directory``, naming nothing,
and ``taisph sweep`` with a page of traceback (``RuntimeError: Nanny failed to start.``) and exit 1.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
COMMAND = "import sys; from taisph.cli import main; sys.exit(main())"   # what the installed `taisph` runs


@pytest.mark.parametrize("argv", [["run", str(ROOT / "scenarios" / "sod.toml"), "--out", "R"],
                                  ["sweep", str(ROOT / "scenarios" / "sod.toml"), "--vary",
                                   "simulation.end_time=0.01,0.02"]], ids=["run", "sweep"])
def test_a_removed_working_directory_is_named_in_one_line(tmp_path, argv) -> None:
    gone = tmp_path / "gone"
    gone.mkdir()
    env = {**os.environ, "PWD": str(gone)}
    done = subprocess.run([sys.executable, "-c", COMMAND, *argv], cwd=gone, env=env,
                          preexec_fn=lambda: os.rmdir(gone), capture_output=True, text=True, timeout=300)
    assert (done.returncode, done.stdout) == (2, ""), done.stderr
    assert done.stderr == (f"taisph: error: the working directory {gone} no longer exists (removed while the "
                           "shell was in it): cd to one that exists and run the command again\n")
