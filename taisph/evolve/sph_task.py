"""The ``sph`` outcome as a Dask task: :func:`taisph.parallel.resolve_sph` in the worker or in a child process.

Two ways to run a collision (``taisph evolve --sph-isolation``):

* ``worker`` (default, :func:`resolve_sph_in_worker`): in the worker process itself, on the Taichi runtime
  the worker plugin of :class:`taisph.parallel.Engine` started in the task thread.  Taichi compiles a
  kernel once per process, so only a worker's first collision pays the start-up and the compilation of its
  ~45 kernels; the next 1000-particle collisions cost ~1.8x less CPU time (benchmarks/README.md).  Nothing of a
  collision outlives it but compiled kernels and a few pooled sort fields of power-of-two sizes; the
  outcome is the same to the last bit as in a fresh process (tests/test_sph_task.py).  A collision that
  fails there (an exception other than a configuration error) is run once more in a child process, so a
  Taichi runtime left in a bad state cannot fail it; a crash that takes down the worker (an LLVM assertion,
  running out of memory) is Dask's to handle: the nanny restarts the worker and the scheduler re-runs the
  task (``retries``, :mod:`taisph.parallel.engine`).
* ``process`` (:func:`resolve_sph_in_process`): a fresh child process per collision.  Each collision's
  Taichi fields, kernels and memory are released when it ends, and a crash takes down only the child; the
  cost is one Python start, Taichi initialisation and compilation of every kernel per collision (the
  offline cache keeps LLVM IR, not machine code).  The child writes the outcome as JSON (atomically); a
  failed child raises, so Dask retries the task.

Either way ``resolve_sph`` resumes a half-run collision from its checkpoint.

The child ends with the worker that started it (:func:`end_with_parent`): a worker killed (out of memory,
its nanny, the close of a stopping command after its grace) left the child running its collision as an
orphan that held the run's lock, so the task run again elsewhere found the run directory in use.  Measured
on 6661910: ``taisph evolve --sph-isolation process`` stopped by SIGTERM with Taichi's kernel cache cold; the
child was compiling a kernel of its first step (one Taichi call of over 25 s on two loaded cores, through
which no Python signal handler runs) and was still there after the command had ended.

    python -m taisph.evolve.sph_task COLLISION.json COLLISIONS_DIR SETTINGS.json OUT.json ARCH THREADS PARENT_PID
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import taisph.runtime as runtime
from taisph import caches, stops
from taisph.errors import ConfigError, TaisphError, WriteError, one_line
from taisph.evolve.loop import TASK_FAILED
from taisph.io.atomic import atomic_write_text
from taisph.parallel import resolve_sph

log = logging.getLogger(__name__)
ERROR_PREFIX = "taisph: error: "


def _child_run(proc: subprocess.Popen, what: str) -> tuple[str, str]:
    """Wait for the child's collision, reading its output meanwhile, and return its stdout and stderr.  When
    this task is asked to stop (:mod:`taisph.stops`), SIGTERM makes the child write its checkpoint and stop,
    as any run does, and :class:`taisph.stops.Stopped` is raised.  Before, the child ran its collision on
    after its command had stopped, an orphan."""
    with stops.registered_run():
        asked = False
        try:
            while True:
                try:
                    out, err = proc.communicate(timeout=0.2)
                    break
                except subprocess.TimeoutExpired:
                    if not asked and stops.stop_requested():
                        asked = True
                        proc.send_signal(signal.SIGTERM)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        if asked and proc.returncode != 0:   # it wrote its checkpoint and stopped (0: it had finished)
            raise stops.Stopped(f"{what} was asked to stop; its checkpoint is written")
        return out, err


def resolve_sph_in_process(collision: dict, collisions_dir: str, settings: dict, arch: str = "cpu",
                           threads: int = 1) -> dict:
    """``resolve_sph(collision, collisions_dir, settings)`` in a child process (module doc)."""
    Path(collisions_dir).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=collisions_dir, prefix=".task-") as tmp:
        c_path, s_path, o_path = Path(tmp) / "collision.json", Path(tmp) / "settings.json", Path(tmp) / "out.json"
        c_path.write_text(json.dumps(collision))
        s_path.write_text(json.dumps(settings))
        proc = subprocess.Popen([sys.executable, "-m", "taisph.evolve.sph_task", str(c_path), str(collisions_dir),
                                 str(s_path), str(o_path), arch, str(threads), str(os.getpid())],
                                stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        out, err = _child_run(proc, f"SPH collision {collision.get('id')}")
        if proc.returncode != 0 or not o_path.exists():
            lines = (err or out).strip().splitlines()
            if proc.returncode == 2 and lines and lines[-1].startswith(ERROR_PREFIX):   # main's one line
                raise TaisphError(lines[-1][len(ERROR_PREFIX):])
            tail = "\n".join(lines[-5:])
            raise RuntimeError(f"SPH collision {collision.get('id')} failed (exit {proc.returncode}): {tail}")
        return json.loads(o_path.read_text())


def resolve_sph_in_worker(collision: dict, collisions_dir: str, settings: dict, arch: str = "cpu",
                          threads: int = 1) -> dict:
    """``resolve_sph(collision, collisions_dir, settings)`` in this process, on its Taichi runtime (module doc).

    Where this process's Taichi was started with other settings than ``arch``/``threads``, or the run
    raises anything but a :class:`taisph.errors.ConfigError`, the collision runs in a child process
    (:func:`resolve_sph_in_process`; it resumes from the checkpoint the failed attempt left).
    """
    try:
        runtime.init(arch=arch, precision="f64", threads=threads)   # a no-op where the worker plugin did it
    except TaisphError as exc:
        log.warning("SPH collision %s in a child process: %s", collision.get("id"), exc)
        return resolve_sph_in_process(collision, collisions_dir, settings, arch, threads)
    try:
        return resolve_sph(collision, collisions_dir, settings)
    except (ConfigError, WriteError):   # the input or the file system: a child process would fail the same way
        raise
    except stops.Stopped:   # its command or its worker stops: the checkpoint is written, nothing to run again
        raise
    except Exception as exc:  # noqa: BLE001 - any failure in the shared runtime: once more in a fresh process
        log.warning("SPH collision %s failed in the worker (%s: %s); running it in a child process",
                    collision.get("id"), type(exc).__name__, exc)
        return resolve_sph_in_process(collision, collisions_dir, settings, arch, threads)


def collision_task(task: Callable[..., dict], collision: dict, collisions_dir: str, settings: dict,
                   arch: str = "cpu", threads: int = 1) -> dict:
    """The Dask task of one SPH collision: ``task``'s outcome, or ``{TASK_FAILED: one line}`` for an error taisph
    names (a :class:`taisph.errors.TaisphError`: the collision's input, a full disk).  Returned, not raised:
    such a failure is the same on every try, so the engine's retries would only repeat it, and Dask would
    print a page of traceback beside taisph's one line; anything else is raised, for the retries."""
    try:
        return task(collision, collisions_dir, settings, arch, threads)
    except TaisphError as exc:
        return {TASK_FAILED: one_line(exc)}


#: how often a child looks whether its parent is still there (:func:`end_with_parent`)
PARENT_POLL_S = 0.5


def end_with_parent(parent: int) -> None:
    """Kill this process (SIGKILL) once its parent process ``parent`` is gone.  On Linux the kernel does it
    (``prctl(PR_SET_PDEATHSIG)``: the GIL is not needed, and a kernel call that compiles holds it for tens of
    seconds); elsewhere, and for a parent gone before this call, a thread of its own looks every
    :data:`PARENT_POLL_S`.  Its checkpoint keeps what it did: the task run again resumes."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="taisph-parent-watch", daemon=True).start()


def main(argv: list[str]) -> int:
    c_path, collisions_dir, s_path, o_path, arch, threads, parent = argv
    end_with_parent(int(parent))
    runtime.init(arch=arch, precision="f64", threads=int(threads))
    try:
        outcome = resolve_sph(json.loads(Path(c_path).read_text()), collisions_dir,
                              json.loads(Path(s_path).read_text()))
    except TaisphError as exc:   # one line for the parent (resolve_sph_in_process), as the CLI writes it
        print(ERROR_PREFIX + one_line(exc), file=sys.stderr)
        if caches.file_system_full(exc):   # as the CLI: the kernel cache is not written onto a full disk
            caches.end_keeping_the_kernel_cache(2)
        return 2
    except KeyboardInterrupt:    # SIGTERM from the parent (_child_run): the checkpoint is written
        return 130
    atomic_write_text(o_path, json.dumps(outcome))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
