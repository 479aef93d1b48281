"""A task whose worker processes died: one line that says how the last one ended.

Before: a sweep point or collision that Dask gave up on reported distributed's KilledWorker text ("Attempted
to run task ... Inspecting worker logs is often a good next step"), while the embedded cluster shows no
worker log, and the scheduler's own ERROR line stood beside it.  Measured on d8c0fe9: a sweep point whose
worker was SIGKILLed three times (``--workers 1``, the default two retries).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from types import SimpleNamespace

import psutil
import pytest
from distributed.scheduler import KilledWorker

from taisph.errors import ConfigError
from taisph.parallel import Engine
from taisph.parallel.deaths import WorkerDeaths, why_failed


def _pid_running(engine: Engine, fut, timeout: float = 120.0) -> int:
    """The pid of the worker once it runs ``fut``."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        if engine.running_count([fut]):
            (pid,) = engine.worker_pids().values()
            return pid
        time.sleep(0.1)
    raise AssertionError("the task did not start")


def _given_up(fut, timeout: float = 120.0) -> BaseException:
    t0 = time.time()
    while not fut.done() and time.time() - t0 < timeout:
        time.sleep(0.1)
    exc = fut.exception()
    assert isinstance(exc, KilledWorker), exc
    return exc


def test_a_worker_killed_by_sigkill_is_named_with_its_usual_cause(capfd):
    with Engine(workers=1, retries=0, dashboard=False) as engine:
        fut = engine.submit(time.sleep, 120.0, key="sleeper")
        pid = _pid_running(engine, fut)
        os.kill(pid, signal.SIGKILL)
        line = engine.failure(_given_up(fut))
    assert line.startswith("its worker process died once while running it")
    assert f"(pid {pid}) was killed by signal 9 (SIGKILL); " in line and "out-of-memory" in line, line
    assert "\n" not in line
    _, err = capfd.readouterr()
    assert "workers died while trying to run it" not in err, err   # the scheduler's line, said by taisph's


def test_a_worker_over_its_memory_limit_is_named_as_such():
    """The nanny's memory monitor ends a worker above ``distributed.worker.memory.terminate`` of its limit
    with SIGTERM; the line must say memory, not "something outside taisph".  The fraction is set on the live
    nanny to just above the idle worker's size, and the task then touches 400 MB."""
    with Engine(workers=1, retries=0, dashboard=False) as engine:
        (nanny,) = engine.cluster.workers.values()
        idle = psutil.Process(next(iter(engine.worker_pids().values()))).memory_info().rss
        limit = nanny.memory_manager.memory_limit
        nanny.memory_manager.memory_terminate_fraction = (idle + 150e6) / limit
        fut = engine.submit(_touch, 400_000_000, key="grower")
        line = engine.failure(_given_up(fut))
    assert "of its memory limit and was ended by its nanny" in line and "fewer workers" in line, line


def _touch(nbytes: int) -> int:
    block = bytearray(nbytes)
    for i in range(0, nbytes, 4096):
        block[i] = 1
    time.sleep(60.0)
    return len(block)


def _killed(pid: int | None, deaths: int = 3) -> KilledWorker:
    """As the scheduler raises it: the task, the last worker's state (a copy with its pid), the retries."""
    return KilledWorker("point-a", SimpleNamespace(address="tcp://127.0.0.1:1", pid=pid), deaths - 1)


@pytest.mark.parametrize("message, says", [
    ("Worker process 4242 was killed by signal 11", "was killed by signal 11 (SIGSEGV); a crash in compiled code"),
    ("Worker process 4242 exited with status 3", "exited with status 3"),
    ("Worker process 4242 was killed by unknown signal", "was killed by an unknown signal"),
    ("Worker process 4242 was killed by signal 64", "was killed by signal 64"),
])
def test_each_end_a_nanny_logs_is_named(message, says):
    deaths = WorkerDeaths()
    deaths.emit(logging.LogRecord("distributed.nanny", logging.INFO, __file__, 1, message, None, None))
    line = why_failed(_killed(4242), deaths, wait_s=0)
    assert line.startswith("its worker process died 3 times while running it") and says in line, line


def test_a_record_that_comes_after_the_failure_is_waited_for():
    deaths = WorkerDeaths()
    record = logging.LogRecord("distributed.nanny", logging.INFO, __file__, 1,
                               "Worker process 7 was killed by signal 9", None, None)
    threading.Timer(0.3, deaths.emit, (record,)).start()
    assert "SIGKILL" in why_failed(_killed(7), deaths, wait_s=5.0)
    assert "ended without a word" in why_failed(_killed(8), deaths, wait_s=0.1)


def test_an_external_cluster_points_to_its_logs_and_other_errors_stay_one_line():
    assert "the workers' logs on their machines say why" in why_failed(_killed(9), None)
    assert why_failed(ValueError("a\nb  c"), None) == "ValueError: a b c"
    assert why_failed(ConfigError("s.toml", "impact.speed", -1, "must be > 0"), None) == str(
        ConfigError("s.toml", "impact.speed", -1, "must be > 0"))


def test_an_unrelated_scheduler_error_is_still_logged():
    deaths = WorkerDeaths().attach()
    try:
        log = logging.getLogger("distributed.scheduler")
        assert all(f.filter(logging.LogRecord("distributed.scheduler", logging.ERROR, __file__, 1,
                                              "Couldn't gather keys", None, None)) for f in log.filters)
        gave_up = logging.LogRecord("distributed.scheduler", logging.ERROR, __file__, 1,
                                    "Task x marked as failed because 3 workers died while trying to run it",
                                    None, None)
        assert not all(f.filter(gave_up) for f in log.filters)
    finally:
        deaths.detach()
    assert not logging.getLogger("distributed.scheduler").filters
