"""Workers that cannot start taisph: one line, and the cluster left as it was.

Before (d8c0fe9):
- ``taisph sweep --scheduler ADDR`` on a cluster whose worker had no taisph installed ended in a 63-line
  traceback (``Exception: ModuleNotFoundError("No module named 'taisph'")``), exit 1, and left taisph's
  worker plugin registered on the scheduler.  Every worker that joined later failed to unpickle it and
  stopped ("failure-to-start"), so the next command found no worker and waited for ever;
- ``taisph sweep --arch cuda`` on a machine without CUDA gave its one line after 30 lines of the workers'
  tracebacks ("Worker plugin taisph-taichi-runtime failed to setup").
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest

from taisph.errors import TaisphError
from taisph.parallel import Engine, SchedulerError
from taisph.runtime import resolve_arch

#: a worker whose Python cannot import taisph, exactly as where it is not installed (CPython's own message)
WITHOUT_TAISPH = """
import importlib.abc, sys

class NotInstalled(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "taisph" or name.startswith("taisph."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, NotInstalled())
from distributed.cli.dask_worker import main
sys.argv = ["dask worker", sys.argv[1], "--no-nanny", "--nthreads", "1", "--no-dashboard"]   # in this process
main()
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _workers(address: str) -> int:
    from distributed import Client

    with Client(address, timeout=10) as client:
        return len(client.scheduler_info()["workers"])


@pytest.fixture
def scheduler():
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                             "--port", port, "--no-dashboard"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        while time.time() - t0 < 60:
            try:
                _workers(address)
                break
            except OSError:
                time.sleep(0.5)
        yield address
    finally:
        proc.kill()
        proc.wait()


def _worker_without_taisph(address: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", WITHOUT_TAISPH, address], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.time()
    while _workers(address) < 1 and time.time() - t0 < 60:
        time.sleep(0.5)
    assert _workers(address) == 1
    return proc


def test_workers_without_taisph_are_one_line_and_leave_the_cluster_usable(scheduler) -> None:
    first = _worker_without_taisph(scheduler)
    try:
        with pytest.raises(SchedulerError, match="its workers cannot import taisph .* install taisph"):
            Engine(scheduler=scheduler).start()
    finally:
        first.kill()
        first.wait()
    # a worker that joins after the failed start is not poisoned by a plugin left on the scheduler
    second = _worker_without_taisph(scheduler)
    try:
        time.sleep(2.0)
        assert _workers(scheduler) == 1, "the joining worker stopped: the failed start left its plugin behind"
        with pytest.raises(SchedulerError, match="cannot import taisph"):
            Engine(scheduler=scheduler).start()
    finally:
        second.kill()
        second.wait()


def test_a_scheduler_without_workers_is_named_and_waited_for(scheduler) -> None:
    engine = Engine(scheduler=scheduler).start()
    try:
        assert any("has no workers yet" in note and scheduler in note for note in engine.notes), engine.notes
    finally:
        engine.close()


def _cuda_starts() -> bool:
    try:
        return resolve_arch("cuda")[0] == "cuda"
    except TaisphError:
        return False


@pytest.mark.skipif(_cuda_starts(), reason="CUDA starts here: no failing backend")
def test_a_backend_that_does_not_start_is_one_line_without_worker_tracebacks(capfd) -> None:
    engine = Engine(workers=1, arch="cuda", dashboard=False)
    with pytest.raises(TaisphError, match="cuda backend does not start"):
        engine.start()
    assert engine.client is None and engine.cluster is None   # closed again: no cluster left running
    _, err = capfd.readouterr()
    assert "failed to setup" not in err and "Traceback" not in err, err
