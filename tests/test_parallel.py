"""The Dask execution layer (taisph.parallel): concurrent runs equal serial runs, a task whose worker dies
finishes on retry from its checkpoint, an unreachable scheduler is a one-line error.

One two-worker LocalCluster serves the module (a worker process costs an import of Taichi and a load of
the cached kernels). The runs are tiny: two self-gravitating basalt spheres (~80 particles, ~30 steps).
"""

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from taisph.errors import ConfigError, RunDirError, TaisphError
from taisph.io import list_snapshots, read_snapshot
from taisph.parallel import Engine, SchedulerError, run_scenario
from taisph.run import Runner

TINY = """
[simulation]
name = "tiny"
dim = 3
end_time = 6.0
output_interval = 0.5

[gravity]
enabled = true
method = "direct"

[materials.basalt]
has_strength = false
p_min = -1.0e7
cs_min = 1572.0

[[bodies]]
name = "target"
material = "basalt"
shape = { type = "sphere", radius = 10.0e3 }
spacing = 4.0e3
flaws = false

[[bodies]]
name = "projectile"
material = "basalt"
shape = { type = "sphere", radius = 6.0e3 }
spacing = 4.0e3
flaws = false

[impact]
projectile = "projectile"
target = "target"
speed = 2000.0
angle_deg = ANGLE
separation = 1.0e3
"""


def _tiny(tmp: Path, angle: float) -> Path:
    path = tmp / f"tiny_{int(angle)}.toml"
    path.write_text(TINY.replace("ANGLE", repr(float(angle))))
    return path


def _final(run_dir) -> dict[str, np.ndarray]:
    data, _ = read_snapshot(list_snapshots(run_dir)[-1])
    return data


def _timed_run(scenario, run_dir):
    """run_scenario with the worker's pid and the task's start and end (to show two ran at once)."""
    t0 = time.time()
    summary = run_scenario(scenario, run_dir)
    return os.getpid(), t0, time.time(), summary


def _run_or_die(scenario, run_dir, marker):
    """First call: run 10 steps (checkpoints at every output), then SIGKILL this worker process.
    Second call (the scheduler's retry on another or a restarted worker): run_scenario resumes."""
    if not Path(marker).exists():
        runner = Runner.fresh(scenario, run_dir)
        runner.scenario.simulation.max_steps = 10
        runner.run(progress=False)
        Path(marker).write_text(f"{os.getpid()} {runner.sim.t!r}")
        os.kill(os.getpid(), signal.SIGKILL)
    return os.getpid(), run_scenario(scenario, run_dir)


@pytest.fixture(scope="module")
def engine():
    with Engine(workers=2, threads_per_worker=1, dashboard=False, retries=2) as eng:
        eng.client.wait_for_workers(2, timeout=300)
        yield eng


def _assert_same_run(a, b):
    """Same particles, same final state to round-off (the threads of a worker and of the test process may
    add the pair sums in another order: the last bits differ, and ~30 steps do not amplify them past 1e-9)."""
    fa, fb = _final(a), _final(b)
    assert np.array_equal(fa["id"], fb["id"])
    assert fa["time"] == pytest.approx(fb["time"], rel=1e-12)
    scale_x = np.abs(fb["x"]).max()
    scale_v = np.abs(fb["v"]).max()
    assert np.abs(fa["x"] - fb["x"]).max() < 1e-9 * scale_x
    assert np.abs(fa["v"] - fb["v"]).max() < 1e-9 * scale_v
    np.testing.assert_allclose(fa["rho"], fb["rho"], rtol=1e-9)


def test_two_workers_run_concurrently_and_match_serial(engine, tmp_path):
    scen = [_tiny(tmp_path, 0.0), _tiny(tmp_path, 40.0)]
    futs = [engine.submit(_timed_run, str(s), str(tmp_path / f"par{i}"), key=f"tiny-par-{i}")
            for i, s in enumerate(scen)]
    pending, results = set(futs), {}
    while pending:
        for f in engine.wait_any(pending, timeout=600):
            results[f.key] = f.result()
            pending.discard(f)
    (pid0, s0, e0, sum0), (pid1, s1, e1, sum1) = results["tiny-par-0"], results["tiny-par-1"]
    assert pid0 != pid1                                 # two worker processes
    assert s0 < e1 and s1 < e0                          # and they ran at the same time
    assert sum0["state"] == sum1["state"] == "ran" and sum0["complete"] and sum1["complete"]
    for i, s in enumerate(scen):                        # serially, here
        ser = run_scenario(s, tmp_path / f"ser{i}")
        par = results[f"tiny-par-{i}"][3]
        assert ser["steps"] == par["steps"] and ser["n_particles"] == par["n_particles"]
        _assert_same_run(tmp_path / f"par{i}", tmp_path / f"ser{i}")
    # a finished run is reused, not run again
    again = engine.submit(run_scenario, str(scen[0]), str(tmp_path / "par0")).result()
    assert again["state"] == "reused" and again["steps"] == sum0["steps"]


def test_worker_killed_during_task_finishes_on_retry_from_checkpoint(engine, tmp_path):
    scen = _tiny(tmp_path, 20.0)
    marker = tmp_path / "killed"
    fut = engine.submit(_run_or_die, str(scen), str(tmp_path / "run"), str(marker), key="tiny-die")
    pid, summary = fut.result(timeout=600)
    died_pid, t_killed = marker.read_text().split()
    assert int(died_pid) != pid                          # the first worker really died
    assert 0.0 < float(t_killed) < summary["end_time"]   # ... in the middle of the run
    assert summary["state"] == "resumed" and summary["complete"]
    ref = run_scenario(scen, tmp_path / "ref")           # straight through, here
    assert ref["steps"] == summary["steps"]
    _assert_same_run(tmp_path / "run", tmp_path / "ref")


def _build_a_field_in_the_task(n: int) -> float:
    """Allocate a Taichi field and run a kernel on it inside a Dask task (the Barnes-Hut tree does this)."""
    import taichi as ti

    f = ti.field(ti.f64, shape=n)

    @ti.kernel
    def fill():
        for i in f:
            f[i] = 2.0 * i

    fill()
    return float(f.to_numpy().sum())


def test_tasks_may_build_taichi_fields(engine):
    """Taichi's LLVM backend builds fields only in the thread that called ti.init: the worker plugin must
    initialise in the task thread, else the first field fails with an assertion and later ones with
    "FieldsBuilder finalized" (seen with the tree gravity of a collision)."""
    futures = [engine.submit(_build_a_field_in_the_task, n, key=f"field-{n}") for n in (10, 20, 30, 40)]
    assert [f.result(timeout=300) for f in futures] == [float(n * (n - 1)) for n in (10, 20, 30, 40)]


def test_unreachable_scheduler_is_one_line_error():
    with pytest.raises(SchedulerError) as info:
        with Engine(scheduler="tcp://127.0.0.1:9", connect_timeout=2.0):
            pass
    msg = str(info.value)
    assert isinstance(info.value, TaisphError) and isinstance(info.value, ConfigError)
    assert "\n" not in msg and msg.startswith("scheduler = 'tcp://127.0.0.1:9'")


@pytest.mark.parametrize("kw", [{"workers": 0}, {"threads_per_worker": -1}, {"retries": -1}, {"arch": "tpu"}])
def test_bad_engine_arguments(kw):
    with pytest.raises(ConfigError):
        Engine(**kw)


def test_run_dir_of_another_scenario_is_refused_and_a_longer_end_time_resumes(tmp_path):
    first = run_scenario(_tiny(tmp_path, 0.0), tmp_path / "run", ["simulation.end_time=0.5"])
    assert first["state"] == "ran" and first["t_end"] == pytest.approx(0.5)
    with pytest.raises(RunDirError, match="another scenario"):
        run_scenario(_tiny(tmp_path, 30.0), tmp_path / "run", ["simulation.end_time=0.5"])
    longer = run_scenario(_tiny(tmp_path, 0.0), tmp_path / "run", ["simulation.end_time=1.0"])
    assert longer["state"] == "resumed" and longer["t_end"] == pytest.approx(1.0)
    assert longer["steps"] > first["steps"]


def test_a_heartbeat_cut_off_by_the_close_is_not_logged(capfd):
    """A worker closing while its heartbeat is in flight cuts that heartbeat's connection, and distributed
    logged it as an error with a traceback (a CI run's Ctrl-C'd loop ended with it).  The scheduler here
    answers every heartbeat 0.8 s late, so that each worker's close meets one in flight: before the filter
    both workers logged it at every close."""
    import asyncio

    with Engine(workers=2, dashboard=False) as engine:
        handlers = engine.cluster.scheduler.handlers
        answer = handlers["heartbeat_worker"]

        async def late(*args, **kwargs):
            await asyncio.sleep(0.8)
            return answer(*args, **kwargs)

        handlers["heartbeat_worker"] = late
        time.sleep(2.0)
    out, err = capfd.readouterr()
    assert "Failed to communicate with scheduler during heartbeat" not in out + err, err


def test_a_heartbeat_that_fails_while_the_worker_runs_is_still_logged():
    import logging

    from distributed.core import Status

    from taisph.parallel.engine import _SaidByTheCommand

    class Worker:
        status = Status.running

    worker = Worker()
    quiet = _SaidByTheCommand(worker)
    record = logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1,
                               "Failed to communicate with scheduler during heartbeat.", None, None)
    assert quiet.filter(record)
    worker.status = Status.closing
    assert not quiet.filter(record)
    other = logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, "Compute Failed", None, None)
    assert quiet.filter(other)
