"""A stop waits only for a run with work to save: steps taken since its last checkpoint.

Before (6661910) every run was waited for until its next step boundary, and a run's first step compiles
its kernels: with Taichi's kernel cache cold, as in a fresh installation, ~8 s for the Sod tube and over
25 s for a loop collision on two loaded cores.

- ``taisph evolve`` stopped by Ctrl-C while its collision, in a worker, compiled: the command waited the whole
  25-s grace for a checkpoint equal to the one the run had (33.7 s in the project's CI; 37.6 s here with
  ``TI_OFFLINE_CACHE_FILE_PATH`` empty; 4.7 s now), :mod:`taisph.stops`;
- ``taisph run`` of the Sod tube stopped by Ctrl-C 1 s after its first checkpoint: 8.4 s, the whole compile
  (0.5 s now; :class:`taisph.run.StoppedBeforeAStep`).  The loop's ``--sph-isolation process`` child, in
  the same state, outlived its command's grace as an orphan holding its run's lock.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from distributed.worker import thread_state

from taisph import stops
from taisph.io.checkpoint import read_checkpoint

SOD = str(Path(__file__).resolve().parent.parent / "scenarios" / "sod.toml")


def _in_thread(key: str, body, saved: bool) -> tuple[threading.Thread, threading.Event, list]:
    """``body(go)`` as the registered run of Dask task ``key`` in a thread of its own; ``go`` releases each of
    its phases, ``seen`` collects the :class:`taisph.stops.Stopped` it raised."""
    go, seen = threading.Event(), []

    def target() -> None:
        thread_state.key = key
        try:
            with stops.registered_run(saved=saved):
                body(go)
        except stops.Stopped as exc:
            seen.append(exc)
        finally:
            del thread_state.key

    t = threading.Thread(target=target, daemon=True)
    t.start()
    return t, go, seen


def _until(predicate, timeout_s: float = 5.0) -> None:
    t0 = time.monotonic()
    while not predicate():
        assert time.monotonic() - t0 < timeout_s
        time.sleep(0.01)


def test_a_run_counts_as_work_to_save_from_its_first_step_to_its_next_checkpoint() -> None:
    phase = []

    def body(go: threading.Event) -> None:
        for step in ("started", "stepped", "saved"):
            if step == "stepped":
                stops.step_taken()
            elif step == "saved":
                stops.checkpoint_written()
            phase.append(step)
            go.wait(5.0)
            go.clear()

    t, go, seen = _in_thread("task-a", body, saved=True)
    counts = []
    for n in range(3):
        _until(lambda n=n: len(phase) == n + 1)
        counts.append(stops.request_stop(["task-a", "task-b"]))
        go.set()
        _until(lambda: not go.is_set())
    t.join(5.0)
    assert counts == [0, 1, 0]
    assert stops.request_stop(["task-a"]) == 0          # ended: nothing of it is left
    assert not seen                                     # it never reached a check: not stopped


def test_a_run_that_does_not_report_its_steps_is_waited_for_until_it_ends() -> None:
    def body(go: threading.Event) -> None:   # a child process's run: this process sees none of its steps
        go.wait(5.0)

    t, go, _ = _in_thread("task-c", body, saved=False)
    _until(lambda: stops.request_stop(["task-c"]) == 1)
    go.set()
    t.join(5.0)
    assert stops.request_stop(["task-c"]) == 0


def test_the_request_reaches_the_run_at_its_next_check_and_only_that_task() -> None:
    def body(go: threading.Event) -> None:
        stops.step_taken()
        go.wait(5.0)
        if stops.stop_requested():
            stops.checkpoint_written()
            raise stops.Stopped("asked")

    t, go, seen = _in_thread("task-d", body, saved=True)
    other, other_go, other_seen = _in_thread("task-e", body, saved=True)
    _until(lambda: stops.request_stop(["task-d"]) == 1)
    go.set()
    other_go.set()
    t.join(5.0)
    other.join(5.0)
    assert len(seen) == 1 and not other_seen


_DYING_WORKER = """
import os, signal, sys, threading, time
from taisph import stops

signal.signal(signal.SIGTERM, stops.die_when_saved)
unsaved = sys.argv[1] == "unsaved"

def run():
    with stops.registered_run(saved=True):
        if unsaved:
            stops.step_taken()
            while not stops.stop_requested():
                time.sleep(0.05)
            time.sleep(1.0)   # writing its checkpoint
            print("checkpoint", flush=True)
            stops.checkpoint_written()
            raise stops.Stopped("asked")
        time.sleep(60)        # its first step, compiling: no step boundary in sight

threading.Thread(target=run, daemon=True).start()
time.sleep(0.5)
os.kill(os.getpid(), signal.SIGTERM)   # as Slurm signals every process of the job
while True:
    time.sleep(0.1)
"""


@pytest.mark.parametrize("state", ["saved", "unsaved"])
def test_a_worker_signalled_dies_once_its_runs_are_saved(tmp_path, state) -> None:
    script = tmp_path / "worker.py"
    script.write_text(textwrap.dedent(_DYING_WORKER))
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, str(script), state], capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    assert done.returncode == -signal.SIGTERM, done.stderr
    assert ("checkpoint" in done.stdout) == (state == "unsaved"), done.stdout
    # a saved run is not waited for (it slept 60 s); an unsaved one is, until its checkpoint (1 s)
    assert took < 20.0, took


def test_a_run_stopped_in_its_first_step_stops_at_once(tmp_path) -> None:
    """Ctrl-C as soon as the run begins (its set-up has written the first snapshot and checkpoint; it
    prints the particle count), with an empty kernel cache: the first step is compiling.  The run stops
    without a step and its checkpoint is that of step 0 (its resume: the test below, in this process)."""
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(tmp_path / "ticache"), PYTHONUNBUFFERED="1")
    run = tmp_path / "R"
    argv = [sys.executable, "-m", "taisph", "run", SOD, "--out", str(run), "--set", "simulation.end_time=0.02"]
    proc = subprocess.Popen(argv, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = ""
    while "particles, dim" not in first:   # on stderr, with the progress display
        first = proc.stderr.readline()
        assert first or proc.poll() is None, proc.communicate()
    time.sleep(0.5)   # into its first step: that compiles for ~8 s here (before the run, the start-up's hold)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    err = first + err
    assert proc.returncode == 130, err
    assert "stopped at t = 0 s; the checkpoint is written" in out + err, (out, err)
    assert read_checkpoint(run / "checkpoint.h5")[1]["simulation"]["step"] == 0   # at its first boundary: 1


def test_a_stop_in_the_middle_of_a_step_keeps_the_checkpoint_and_no_half_step(tmp_path, monkeypatch) -> None:
    """In this process: SIGINT arrives half-way through the run's first step (between two stages, as between
    two kernel compilations), with nothing to save since the checkpoint of the set-up.  The run stops there,
    writes no checkpoint of its half-step state, refuses to go on from memory, and resumes from disk to the
    result of a run never stopped."""
    from taisph.errors import RunDirError
    from taisph.run import Runner, StoppedBeforeAStep
    from taisph.simulation import Simulation

    overrides = ["simulation.end_time=0.004"]
    straight = Runner.fresh(SOD, tmp_path / "straight", overrides)
    straight.run(progress=False)

    real_post_stage, calls = Simulation.post_stage, []

    def post_stage(self, final: bool) -> None:
        real_post_stage(self, final)
        calls.append(final)
        if len(calls) == 1:   # after the first stage of the first step: the state is half a step on
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Simulation, "post_stage", post_stage)
    runner = Runner.fresh(SOD, tmp_path / "R", overrides)
    with pytest.raises(KeyboardInterrupt) as stopped:   # (a KeyboardInterrupt left alone ends the session)
        runner.run(progress=False)
    monkeypatch.setattr(Simulation, "post_stage", real_post_stage)
    assert isinstance(stopped.value, StoppedBeforeAStep)
    assert len(calls) == 1 and runner.sim.step_count == 0 and runner.checkpoint_t == 0.0   # what the CLI says
    assert read_checkpoint(tmp_path / "R" / "checkpoint.h5")[1]["simulation"]["step"] == 0
    with pytest.raises(RunDirError, match="continue from its checkpoint"):
        runner.run(progress=False)
    resumed = Runner.resume(tmp_path / "R")
    resumed.run(progress=False)
    a, b = straight.sim.state.get("x"), resumed.sim.state.get("x")
    assert resumed.sim.step_count == straight.sim.step_count and (a == b).all()
