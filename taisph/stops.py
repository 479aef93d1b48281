"""A run in a worker thread (a Dask task) asked to stop: it writes its checkpoint at the next step and ends.

Python delivers signals to the main thread only, so the stop of a run in the main thread
(:class:`taisph.run._DeferredStop`) never reached the runs of a sweep, a Q* search or the collision loop,
which are Dask tasks in the worker processes' threads.  Measured on 495fb9e with ``taisph sweep`` of two
points (1,125 particles each, 14 s into a 65-s run):

- SIGTERM to the command alone (``kill PID``), or Ctrl-C: the command stopped, its engine closed the
  workers, and each running point kept the checkpoint of its last output, **step 0**: all its work lost
  (up to ``checkpoint_wall``, 600 s, or the time since the last output, in a real campaign);
- SIGTERM to every process of the job, as Slurm sends it at the time limit (and ``kill -TERM -PGID``): the
  same, the workers killed by the signal at once.

Two ways in, one way out:

* the command, stopping, asks its engine's tasks to stop (:func:`request_stop` with their keys, on every
  worker: :meth:`taisph.parallel.Engine.close`), again every 0.2 s until none of their runs is left, so that
  their checkpoints are written;
* a worker process of the embedded cluster that receives a stop signal itself (SIGTERM, SIGUSR1, ...)
  asks all its runs to stop, and once they have written their checkpoints dies by that signal
  (:func:`die_when_saved`), as it would have at once before.

A run asked to stop raises :class:`Stopped` at its next step boundary, after its checkpoint
(:meth:`taisph.run.Runner.run`, :func:`registered_run`).  Only a run with steps taken since its last
checkpoint is waited for (:func:`step_taken`, :func:`checkpoint_written`): one that has none loses nothing
when its worker is closed or dies at once.  Its next step boundary can be far: the first step of a run
compiles its kernels, over 25 s for a loop collision on two loaded cores with Taichi's kernel cache cold,
and the loop's Ctrl-C waited the whole grace for it (33.7 s, in the project's CI of 6661910), to save a
checkpoint identical to the one it had.  A run stopped by its own process's signal then
holds its thread so that the task does not end, as an error, before the process dies: to Dask
that is a lost worker, and the task is run again elsewhere, resuming from the checkpoint.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

#: at most this long a dying worker waits for its runs' checkpoints (Slurm's KillWait: 30 s by default)
GRACE_S = 25.0


class Stopped(Exception):
    """A run outside the main thread was asked to stop; its checkpoint is written (module doc)."""


_lock = threading.Condition()
_all: int | None = None            # the signal that asked every run of this process to stop
_keys: set[str] = set()            # the Dask tasks asked to stop by their command
_runs: dict[int, str | None] = {}  # thread ident -> the Dask task key of the run in that thread
_unsaved: set[int] = set()         # the runs (thread idents) with steps taken since their last checkpoint


def _task_key() -> str | None:
    """The key of the Dask task this thread runs, None outside one (distributed's ``thread_state``)."""
    worker = sys.modules.get("distributed.worker")
    return getattr(getattr(worker, "thread_state", None), "key", None) if worker is not None else None


def request_stop(keys: Iterable[str]) -> int:
    """Ask the runs of the Dask tasks ``keys`` to stop (a signal asks every run: :func:`die_when_saved`);
    returns how many of those runs have work to save: in progress, with steps taken since their last
    checkpoint (a run with none is asked all the same, and stops at its next step boundary if it gets there)."""
    with _lock:
        running = set(keys) & set(_runs.values())   # only runs that are on: a key kept would stop a later task
        _keys.update(running)
        return sum(1 for ident in _unsaved if _runs.get(ident) in running)


def step_taken() -> None:
    """The run in this thread has taken a step: it has work that its checkpoint does not hold."""
    ident = threading.get_ident()
    # a run in the main thread is not registered (module doc); the lock only at the first step since a checkpoint
    if ident in _runs and ident not in _unsaved:
        with _lock:
            _unsaved.add(ident)


def checkpoint_written() -> None:
    """The run in this thread has written its checkpoint: stopping it now loses nothing."""
    ident = threading.get_ident()
    if ident in _unsaved:
        with _lock:
            _unsaved.discard(ident)
            _lock.notify_all()


def stop_requested() -> bool:
    """Whether the run in this thread is asked to stop (a request for its task is taken once)."""
    with _lock:
        if _all is not None:
            return True
        key = _runs.get(threading.get_ident())
        if key is not None and key in _keys:
            _keys.discard(key)
            return True
    return False


def _run_begins(saved: bool) -> int | None:
    """A run starts in this thread (outside the main thread; None in it, where signals reach the run)."""
    if threading.current_thread() is threading.main_thread():
        return None
    ident = threading.get_ident()
    with _lock:
        _runs[ident] = _task_key()
        if not saved:
            _unsaved.add(ident)
    return ident


def _run_ends(token: int | None) -> None:
    if token is None:
        return
    with _lock:
        _keys.discard(_runs.pop(token, None))   # a request for it, asked again while it saved, ends with it
        _unsaved.discard(token)
        _lock.notify_all()


@contextmanager
def registered_run(saved: bool = False) -> Iterator[None]:
    """The block is a run that its command's or its process's stop reaches (outside the main thread): it
    raises :class:`Stopped` once its checkpoint is written.  A :class:`Stopped` leaving the block ends the run
    first, then, in a process a signal asked to stop, holds the thread until the process dies (module doc).

    ``saved``: the run starts with nothing to lose (from its checkpoint or its set-up) and reports its steps
    and checkpoints (:func:`step_taken`, :func:`checkpoint_written`); otherwise it is waited for until it
    ends (a child process's run, whose steps this process does not see)."""
    token = _run_begins(saved)
    try:
        yield
    except Stopped:
        _run_ends(token)
        token = None
        if _all is not None:
            while True:
                time.sleep(3600)
        raise
    finally:
        _run_ends(token)


def _die(signum: int) -> None:
    deadline = time.monotonic() + GRACE_S
    with _lock:
        while _unsaved and time.monotonic() < deadline:
            _lock.wait(0.2)
    os.kill(os.getpid(), signum)   # its default action again (die_when_saved): the process dies by it


def die_when_saved(signum: int, frame=None) -> None:
    """A signal handler: every run of this process stops at its next step and writes its checkpoint; then
    (once no run has unsaved steps, at most :data:`GRACE_S` later) the process dies by ``signum``, as it would
    have without the handler."""
    global _all
    signal.signal(signum, signal.SIG_DFL)   # here, in the main thread (a second one acts at once)
    with _lock:
        first = _all is None
        _all = signum
    if first:
        threading.Thread(target=_die, args=(signum,), name="taisph-stop", daemon=True).start()


__all__ = ["GRACE_S", "Stopped", "checkpoint_written", "die_when_saved", "registered_run", "request_stop",
           "step_taken", "stop_requested"]
