"""A command started without stdin, stdout or stderr (``2>&-``, a service or batch wrapper), or with its
stdout in a file and its stderr on a terminal, runs as it would with all three: its result on stdout and
nothing else there, its progress on stderr.

Measured on 495fb9e (the session's start):
- ``taisph run sod.toml 2>&- > out.txt`` died after its first step with exit 1 and no word (Python's
  ``sys.stderr`` is ``None`` there, and ``sys.stderr.isatty()`` raised); ``taisph sweep ... 2>&-`` failed every
  point the same way, and its progress lines and the failures (``print(..., file=None)``) went into the table
  on stdout;
- with stdout closed, the run's lock file ``.taisph.lock`` became descriptor 1 (``/proc/PID/fd``);
- ``taisph run sod.toml > summary.txt`` on a terminal put the progress display's last line at the top of
  ``summary.txt`` (rich's ``Live`` drew on stdout) and showed the terminal no progress at all.
"""

from __future__ import annotations

import itertools
import json
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from taisph.io.checkpoint import read_checkpoint

from .test_parallel import TINY

ROOT = Path(__file__).resolve().parent.parent
SOD = ["run", str(ROOT / "scenarios" / "sod.toml"), "--set", "setup.spacing=0.01", "--set",
       "simulation.end_time=0.02", "--set", "simulation.output_interval=0.01"]

PROBE = """
import json, os, sys
from taisph import streams
before = {n: getattr(sys, n) is None for n in ("stdin", "stdout", "stderr")}
streams.install()
print("to stdout"); print("to stderr", file=sys.stderr); sys.stdout.flush(); sys.stderr.flush()
seen = {}
for fd in (0, 1, 2):
    try:
        seen[fd] = os.readlink(f"/proc/self/fd/{fd}")
    except OSError as exc:
        seen[fd] = repr(exc)
f = open(sys.argv[1], "w")       # a file opened now must not be one of the three
json.dump({"before": before, "fds": seen, "file_fd": f.fileno(),
           "streams": [getattr(sys, n).fileno() for n in ("stdin", "stdout", "stderr")]}, f)
"""


def _closing(fds):
    return lambda: [os.close(fd) for fd in fds]


@pytest.mark.parametrize("closed", [c for k in (1, 2, 3) for c in itertools.combinations((0, 1, 2), k)])
def test_every_closed_standard_descriptor_is_opened_on_dev_null(tmp_path, closed) -> None:
    report = tmp_path / "probe.json"
    done = subprocess.run([sys.executable, "-c", PROBE, str(report)], preexec_fn=_closing(closed),
                          stdin=subprocess.PIPE, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    got = json.loads(report.read_text())
    assert got["before"] == {n: fd in closed for fd, n in enumerate(("stdin", "stdout", "stderr"))}
    for fd in (0, 1, 2):
        assert (got["fds"][str(fd)] == os.devnull) == (fd in closed), got
    assert got["file_fd"] > 2 and got["streams"] == [0, 1, 2], got
    assert done.stdout == ("" if 1 in closed else "to stdout\n")
    assert ("to stderr" in done.stderr) == (2 not in closed) and "to stdout" not in done.stderr


@pytest.mark.parametrize("closed", [(2,), (0, 1, 2)], ids=["stderr", "all"])
def test_a_run_without_its_standard_streams_runs_to_the_end(tmp_path, closed) -> None:
    out = tmp_path / "R"
    done = subprocess.run([sys.executable, "-m", "taisph", *SOD, "--out", str(out)], cwd=tmp_path,
                          preexec_fn=_closing(closed), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, (done.stdout, done.stderr)
    _, meta = read_checkpoint(out / "checkpoint.h5")
    assert meta["simulation"]["t"] == pytest.approx(0.02), meta["simulation"]
    assert len(list((out / "snapshots").glob("snap_*.h5"))) == 3
    if 1 not in closed:   # stdout is the summary, with no progress line in it
        assert done.stdout.lstrip().startswith("taisph run sod: done"), done.stdout
        assert "[output" not in done.stdout and " s left" not in done.stdout, done.stdout


@pytest.mark.slow   # the run above is the same fault in the default suite
def test_a_sweep_without_stderr_runs_its_points_and_prints_only_the_table(tmp_path) -> None:
    (tmp_path / "tiny.toml").write_text(TINY.replace("ANGLE", "0.0"))
    done = subprocess.run([sys.executable, "-m", "taisph", "sweep", "tiny.toml", "--vary", "impact.speed=1500,2000",
                           "--set", "simulation.end_time=2.0", "--out", "S", "--workers", "2"], cwd=tmp_path,
                          preexec_fn=_closing((2,)), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout
    lines = done.stdout.splitlines()
    assert lines[0].split()[0] == "impact.speed" and lines[-1].startswith("table:"), done.stdout
    assert len(lines) == 4 and all(ln.split()[-1] == "ran" for ln in lines[1:3]), done.stdout


def test_on_a_terminal_the_progress_goes_to_stderr_and_stdout_keeps_the_summary(tmp_path) -> None:
    """stderr and stdin on a pseudo-terminal, stdout in a file: ``taisph run x.toml > summary.txt``."""
    master, slave = pty.openpty()
    summary = tmp_path / "summary.txt"
    with open(summary, "w") as stdout:
        proc = subprocess.Popen([sys.executable, "-m", "taisph", *SOD, "--out", str(tmp_path / "R")],
                                cwd=tmp_path, stdin=slave, stdout=stdout, stderr=slave)
    os.close(slave)
    seen, t0 = b"", time.time()
    while time.time() - t0 < 600:
        if select.select([master], [], [], 0.2)[0]:
            try:
                seen += os.read(master, 65536)
            except OSError:   # the command has ended and closed the terminal's last descriptor
                break
        elif proc.poll() is not None:
            break
    os.close(master)
    assert proc.wait(timeout=60) == 0, seen.decode(errors="replace")
    text = summary.read_text()
    assert text.lstrip().startswith("taisph run sod: done") and " s left" not in text, text
    assert b" s left" in seen, seen.decode(errors="replace")   # the live display, on the terminal
