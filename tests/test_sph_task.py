"""The loop's SPH task (taisph.evolve.sph_task): a collision run in the worker's own process, after another
collision there, gives the outcome of a fresh child process to the last bit; a failure in the worker falls
back to a child process; a configuration error is not retried.

Why bit-identical: both ways run the same kernels on the same inputs with the same thread count, and
nothing of a collision (arrays, launch plans, the cached argument sets of taisph.launch) may carry over into
the next one; a stale pointer or pooled buffer that did would change the second collision's numbers.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import taisph.evolve.sph_task as sph_task
from taisph import runtime
from taisph.errors import ConfigError, TaisphError

from .test_sph_collision import _collision

SETTINGS_A = {"n_particles": 150, "end_time_factor": 0.15}
SETTINGS_B = {"n_particles": 260, "end_time_factor": 0.15}   # another particle count: other array sizes


def _physical(out: dict) -> dict:
    """The outcome without wall times and paths (they differ between the runs by construction)."""
    return {k: v for k, v in out.items() if k not in ("wall_s", "sph_wall_s", "run_dir", "scenario")}


def test_in_worker_equals_child_process_and_falls_back(tmp_path, monkeypatch):
    threads = runtime.current().threads
    a = sph_task.resolve_sph_in_worker(_collision(0.0), str(tmp_path / "w"), SETTINGS_A, "cpu", threads)
    b = sph_task.resolve_sph_in_worker(_collision(60.0), str(tmp_path / "w"), SETTINGS_B, "cpu", threads)
    assert a["state"] == b["state"] == "ran" and b["remnants"]

    def broken(*args, **kwargs):
        raise RuntimeError("injected failure of the worker's Taichi runtime")

    # the same collision B in a fresh collisions folder, with the in-worker run failing: the child runs it
    monkeypatch.setattr(sph_task, "resolve_sph", broken)
    child = sph_task.resolve_sph_in_worker(_collision(60.0), str(tmp_path / "c"), SETTINGS_B, "cpu", threads)
    assert child["state"] == "ran" and child["run_dir"].startswith(str(tmp_path / "c"))
    assert _physical(child) == _physical(b)


def test_config_errors_are_not_retried_in_a_child(tmp_path, monkeypatch):
    def no_child(*args, **kwargs):
        raise AssertionError("a configuration error must not start a child process")

    monkeypatch.setattr(sph_task, "resolve_sph_in_process", no_child)
    with pytest.raises(ConfigError, match="settings.bogus"):
        sph_task.resolve_sph_in_worker(_collision(0.0), str(tmp_path), {"bogus": 1}, "cpu",
                                       runtime.current().threads)


def test_a_full_disk_is_not_retried_and_fails_the_task_in_one_line(tmp_path, monkeypatch):
    """A write error (a full disk) is the file system's, not the runtime's: no child process; the Dask task
    (collision_task) returns it as the collision's one-line failure instead of raising it, so that neither
    the engine's retries nor Dask's page of traceback follow (found on a 2 MB tmpfs: the loop's failure was
    'RuntimeError: SPH collision r0-c0 failed (exit 1)' with a child's traceback, and 25 lines on stderr)."""
    from taisph.errors import WriteError

    def full(*args, **kwargs):
        raise WriteError("cannot write /x/checkpoint.h5: No space left on device; free space, then go on")

    def no_child(*args, **kwargs):
        raise AssertionError("a write error must not start a child process")

    monkeypatch.setattr(sph_task, "resolve_sph", full)
    monkeypatch.setattr(sph_task, "resolve_sph_in_process", no_child)
    out = sph_task.collision_task(sph_task.resolve_sph_in_worker, _collision(0.0), str(tmp_path), SETTINGS_A,
                                  "cpu", runtime.current().threads)
    assert out == {sph_task.TASK_FAILED: "cannot write /x/checkpoint.h5: No space left on device; free space, then go on"}


def test_a_named_error_in_the_child_process_comes_back_as_its_one_line(tmp_path):
    with pytest.raises(TaisphError) as info:
        sph_task.resolve_sph_in_process(_collision(0.0), str(tmp_path), {"bogus": 1}, "cpu", 1)
    text = str(info.value)
    assert "settings.bogus" in text and "Traceback" not in text and "\n" not in text
    out = sph_task.collision_task(sph_task.resolve_sph_in_process, _collision(0.0), str(tmp_path), {"bogus": 1})
    assert list(out) == [sph_task.TASK_FAILED] and "settings.bogus" in out[sph_task.TASK_FAILED]


_PARENT = """
import subprocess, sys
child = subprocess.Popen([sys.executable, "-c", sys.argv[1]])
print(child.pid, flush=True)
child.wait()
"""

_CHILD = """
import os, time
from taisph.evolve.sph_task import end_with_parent
end_with_parent(os.getppid())
print("watching", flush=True)
BUSY
"""


@pytest.mark.parametrize("busy", [
    "time.sleep(60)",
    # one C call that holds the GIL all along, as Taichi compiling a kernel did (> 25 s): no Python thread runs
    pytest.param("sum(range(10 ** 11))", marks=pytest.mark.skipif(
        not sys.platform.startswith("linux"), reason="only Linux has prctl(PR_SET_PDEATHSIG)")),
], ids=["sleeping", "holding-the-gil"])
def test_a_collision_child_ends_with_the_worker_that_started_it(busy) -> None:
    """The worker killed (the out-of-memory killer, its nanny, a stopping command's close): its collision's
    child process goes with it.  Before, it ran on, an orphan holding the run's lock (module doc)."""
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, _CHILD.replace("BUSY", busy)],
                              stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    assert parent.stdout.readline() == "watching\n"   # its import and end_with_parent are done
    time.sleep(0.2)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    t0 = time.monotonic()
    try:
        while _alive(child):
            assert time.monotonic() - t0 < 5.0, "the child outlived its parent by 5 s"
            time.sleep(0.05)
    finally:
        if _alive(child):
            os.kill(child, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # an exited child not yet reaped by its new parent is a zombie: it is gone
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] == "Z")
