"""The execution engine: Dask (``dask.distributed``) for every batch of independent runs.

    from taisph.parallel import Engine
    with Engine(workers=2, threads_per_worker=1) as engine:        # embedded LocalCluster
        fut = engine.submit(run_scenario, "a.toml", "runs/a", [], key="run-a")
        done = engine.wait_any([fut])
        summary = fut.result()
    with Engine(scheduler="tcp://headnode:8786") as engine:        # a running scheduler (e.g. on Slurm)
        ...

Embedded default: a ``LocalCluster`` of ``workers`` processes (``processes=True``), each with one Dask
thread, so one task runs at a time per process and Taichi owns the process: each worker process calls
:func:`taisph.runtime.init` exactly once, at start-up, with ``arch``, ``precision`` and
``threads = threads_per_worker`` Taichi CPU threads (:class:`TaichiRuntime`, a Dask ``WorkerPlugin``;
the same plugin is registered on the workers of an external scheduler, and on workers that join later).
Scheduler and dashboard listen on 127.0.0.1 only, unless ``host``/``dashboard_address`` say otherwise.

Tasks exchange only paths and plain dicts: Taichi fields, kernels and simulations do not pickle, and
each process has its own Taichi runtime.

Faults.  ``retries`` counts two kinds of failure of a task:

* an exception raised by the task: Dask's ``submit(..., retries=n)`` runs it again, up to n times;
* the loss of the worker running it (killed, out of memory, node gone): the scheduler runs the task
  again on another worker, up to ``distributed.scheduler.allowed-failures`` times.  The embedded cluster
  sets that to ``retries``; an external scheduler keeps its own setting (Dask's default is 3).

A task given up after that is reported by :meth:`Engine.failure` in one line: how the last of its worker
processes ended (killed by SIGKILL: the out-of-memory killer, as a rule; SIGSEGV: a crash) instead of
Dask's advice to read worker logs that the embedded cluster does not show (:mod:`taisph.parallel.deaths`).

A task that writes a run directory with checkpoints (:func:`taisph.parallel.tasks.run_scenario`)
continues from its last checkpoint when it is run again, so a retry costs at most one output interval.

Ctrl-C.  A terminal sends SIGINT to the whole process group, the embedded cluster's worker processes too,
which died of it with a page of tracebacks while the command waited for their tasks forever.  Those workers
ignore SIGINT (:class:`IgnoreInterrupt`, and SIGINT ignored while the cluster starts them, which they
inherit), and SIGHUP, which a hung-up terminal sends them: only the command stops, closes the cluster and
says how to resume.  Workers of an external scheduler are the user's own processes and keep their Ctrl-C.

Closing.  A worker that closes while its heartbeat to the scheduler is in flight cuts that heartbeat's
connection itself, and distributed logs it as an error with a traceback ("Failed to communicate with
scheduler during heartbeat"): a page beside the command's last line, at the end of any sweep or loop, more
often on a loaded machine.  The embedded cluster's workers drop that record once they are closing
(:class:`QuietWorkerLog`); a heartbeat that fails while a worker runs is still logged.  They also drop the
traceback of a taisph plugin that failed to set up (``--arch cuda`` on a machine without CUDA: 30 lines, the
same error each worker): the command raises that error in one line.

Workers that cannot start.  A worker of an external scheduler without taisph installed, or one whose
Taichi runtime does not start, made :meth:`Engine.start` fail in a page of traceback; it is a
:class:`SchedulerError` in one line now, and the engine is closed again.

Errors.  A scheduler address that does not answer within ``connect_timeout`` seconds raises
:class:`SchedulerError` (a :class:`taisph.errors.ConfigError`: one line, exit 2 in the CLI).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import importlib.util
import logging
import os
import signal
import sys
import threading
import time
import weakref
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import CancelledError
from multiprocessing import resource_tracker

import dask
from distributed import Client, LocalCluster, wait
from distributed.core import Status
from distributed.diagnostics.plugin import WorkerPlugin
from distributed.system import MEMORY_LIMIT

from taisph import __version__, caches, resources, runtime, stops
from taisph.errors import ConfigError, SchedulerLost, TaisphError, one_line
from taisph.interrupts import stop_signals
from taisph.parallel.deaths import WorkerDeaths, why_failed


class SchedulerError(ConfigError):
    """No Dask scheduler answers at the given address (or the address is malformed)."""


class TaichiRuntime(WorkerPlugin):
    """Initialises Taichi once in every worker process (:func:`taisph.runtime.init`).

    ``setup`` runs when the plugin is registered on a running worker and when a new worker (or a worker
    restarted by its nanny after a crash) joins, once per process; :func:`taisph.runtime.init` is a no-op
    on a second call with the same settings.
    """

    name = "taisph-taichi-runtime"

    def __init__(self, arch: str = "cpu", precision: str = "f64", threads: int | None = 1) -> None:
        self.arch, self.precision, self.threads = arch, precision, threads

    async def setup(self, worker) -> None:
        # Taichi's LLVM backend builds fields only in the thread that called ti.init, and a worker runs its
        # tasks in the thread of its (one-thread) default executor: initialise there, not in the event loop.
        init = functools.partial(runtime.init, arch=self.arch, precision=self.precision, threads=self.threads)
        await asyncio.wrap_future(worker.executors["default"].submit(init))


class IgnoreInterrupt(WorkerPlugin):
    """The embedded cluster's workers ignore SIGINT and SIGHUP, also a worker its nanny restarts (module doc,
    Ctrl-C): a terminal that hangs up sends SIGHUP to the whole process group, as Ctrl-C sends SIGINT.  The
    other stop signals (SIGTERM, SIGUSR1, SIGUSR2, SIGXCPU: a batch system signals every process of a job)
    make the worker's runs write their checkpoints before it dies by the signal (:mod:`taisph.stops`)."""

    name = "taisph-ignore-sigint"

    async def setup(self, worker) -> None:
        if threading.current_thread() is threading.main_thread():   # the worker's event loop: its main thread
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            if hasattr(signal, "SIGHUP"):
                signal.signal(signal.SIGHUP, signal.SIG_IGN)
            for sig in stop_signals():
                if sig != getattr(signal, "SIGHUP", None):
                    signal.signal(sig, stops.die_when_saved)


class _SaidByTheCommand(logging.Filter):
    """Drops three records of distributed's worker log that only repeat, as a page of traceback, what the
    command says in one line or need not say: the heartbeat cut off by the worker's own close ("Failed to
    communicate with scheduler during heartbeat", once the worker is closing), the failed set-up of one
    of taisph's plugins ("Worker plugin taisph-... failed to setup": the command raises that error), and
    the end of a run its stopping command asked to stop ("Compute Failed" with :class:`taisph.stops.Stopped`:
    the command says that it stopped)."""

    HEARTBEAT = "Failed to communicate with scheduler during heartbeat"
    PLUGIN = "Worker plugin taisph-"
    STOPPED = "Stopped("   # a run its command asked to stop (taisph.stops): "Compute Failed" and a traceback

    def __init__(self, worker) -> None:
        super().__init__()
        self.worker = worker

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if message.startswith(self.PLUGIN) and message.endswith("failed to setup"):
            return False
        if message.startswith("Compute Failed") and f'Exception: "{self.STOPPED}' in message:
            return False
        closing = self.worker.status in (Status.closing, Status.closing_gracefully, Status.closed)
        return not (closing and message.startswith(self.HEARTBEAT))


class QuietWorkerLog(WorkerPlugin):
    """The embedded cluster's workers do not log what the command says itself (:class:`_SaidByTheCommand`;
    module doc, Closing).  The filter stays until the process ends: the close that cuts the heartbeat comes
    after the plugins' teardown."""

    name = "taisph-quiet-worker-log"

    async def setup(self, worker) -> None:
        logging.getLogger("distributed.worker").addFilter(_SaidByTheCommand(worker))


#: a stopping command waits this long for its workers' first answer (Engine.stop_tasks)
FIRST_ANSWER_S = 3.0


@contextlib.contextmanager
def _children_ignore_stops() -> Iterator[None]:
    """SIGINT, and the stop signals that multiprocessing's resource tracker does not ignore itself (SIGHUP,
    SIGUSR1, SIGUSR2, SIGXCPU), ignored in this process while the block starts child processes, which
    inherit that: the workers (their plugin then sets their own handlers) and the resource tracker, started
    here.  A batch job's SIGUSR1 to every process of the job killed the tracker, and Python printed its
    relaunch warning and a page of ``KeyError`` tracebacks beside the command's stop line.  A signal in
    those seconds is lost (the next one stops the command)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    quiet = [signal.SIGINT, *(s for s in stop_signals() if s != signal.SIGTERM)]
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in quiet}
    try:
        if os.name == "posix":
            resource_tracker.ensure_running()
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _check_positive_int(value, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(None, key, value, "must be an integer >= 1")
    return value


class Engine:
    """A Dask client on an embedded ``LocalCluster`` (default) or on a running scheduler.

    Parameters
    ----------
    workers: worker processes of the embedded cluster (ignored with ``scheduler``).
    threads_per_worker: Taichi CPU threads of each worker process (each worker runs one task at a time).
    scheduler: address of a running Dask scheduler (``tcp://host:8786``); None starts the embedded cluster.
    arch, precision: the Taichi backend and float precision of every worker (:func:`taisph.runtime.init`).
    dashboard: serve the Dask dashboard (needs ``bokeh``: ``pip install "taisph[dashboard]"``).
    retries: re-runs of a task after an exception or the loss of its worker (module docstring).
    host, dashboard_address: where the embedded scheduler and dashboard listen (default localhost only).
    connect_timeout: seconds to wait for an external scheduler.
    """

    def __init__(self, workers: int = 2, threads_per_worker: int = 1, scheduler: str | None = None,
                 arch: str = "cpu", dashboard: bool = True, retries: int = 2, *, precision: str = "f64",
                 host: str = "127.0.0.1", dashboard_address: str = "127.0.0.1:8787",
                 connect_timeout: float = 10.0) -> None:
        self.workers = _check_positive_int(workers, "workers")
        self.threads_per_worker = _check_positive_int(threads_per_worker, "threads_per_worker")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ConfigError(None, "retries", retries, "must be an integer >= 0")
        if arch not in runtime.ARCHS:
            raise ConfigError(None, "arch", arch, f"must be one of {', '.join(runtime.ARCHS)}")
        if precision not in runtime.PRECISIONS:
            raise ConfigError(None, "precision", precision, f"must be one of {', '.join(runtime.PRECISIONS)}")
        self.scheduler = scheduler
        self.arch, self.precision = arch, precision
        self.dashboard = bool(dashboard)
        self.retries = retries
        self.host, self.dashboard_address = host, dashboard_address
        self.connect_timeout = float(connect_timeout)
        self.cluster: LocalCluster | None = None
        self.client: Client | None = None
        self.notes: list[str] = []
        self.lost = False   # the scheduler went away (SchedulerLost raised)
        self.deaths: WorkerDeaths | None = None   # the embedded cluster's worker ends (taisph.parallel.deaths)
        # the tasks submitted and still held by the caller, whose runs a stop asks to stop (weak: a finished
        # task's result is not kept alive by the engine)
        self._submitted: weakref.WeakSet = weakref.WeakSet()

    # ------------------------------------------------------------------ life cycle
    def start(self) -> Engine:
        """Start the embedded cluster or connect, and start Taichi on every worker; on any failure the engine
        is closed again (no cluster left behind) and the error raised."""
        if self.client is not None:
            return self
        try:
            if self.scheduler is None:
                self._start_local()
            else:
                self._connect(self.scheduler)
            self._start_taichi()
        except BaseException:
            self.close()
            raise
        return self

    def _start_taichi(self) -> None:
        """Register :class:`TaichiRuntime`.  A worker that cannot start it made the command end in a page of
        traceback (an external cluster's worker without taisph installed: distributed re-raises the worker's
        ``ModuleNotFoundError`` as a bare ``Exception``); now a :class:`SchedulerError` in one line.  An error
        taisph names (a backend that does not start, ``--arch cuda`` without CUDA) is raised as it is."""
        try:
            self.client.register_plugin(TaichiRuntime(self.arch, self.precision, self.threads_per_worker),
                                        name=TaichiRuntime.name)
        except BaseException as exc:
            # the scheduler keeps a registered plugin and sets it up on every worker that joins later: a
            # worker that cannot unpickle it stops at once ("failure-to-start"), so one failed start left an
            # external cluster without workers, and the next command waited for them for ever
            with contextlib.suppress(Exception):
                self.client.unregister_worker_plugin(TaichiRuntime.name)
            if isinstance(exc, TaisphError) or not isinstance(exc, Exception):
                raise
            text = one_line(exc)
            if "No module named 'taisph'" in text:
                reason = (f"its workers cannot import taisph ({text}): install taisph {__version__} in the Python "
                          "environment of every worker")
            else:
                reason = f"a worker could not start taisph's Taichi runtime: {text}"
            raise SchedulerError(None, "scheduler", self.scheduler or "the embedded LocalCluster", reason) from None
        if self.scheduler is not None and self.n_workers == 0:
            self.notes.append(f"the scheduler at {self.scheduler} has no workers yet: the tasks wait until one "
                              f"connects (dask worker {self.scheduler} on each machine, or dask-jobqueue)")

    def _start_local(self) -> None:
        serve = self.dashboard and importlib.util.find_spec("bokeh") is not None
        if self.dashboard and not serve:
            self.notes.append('no Dask dashboard: it needs bokeh (pip install "taisph[dashboard]")')
        self.deaths = WorkerDeaths().attach()
        caches.taichi_kernel_cache()   # its choice reaches the workers through their environment
        with dask.config.set({"distributed.scheduler.allowed-failures": self.retries}), _children_ignore_stops():
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        host=self.host, silence_logs=logging.ERROR,
                                        memory_limit=self._worker_memory(),
                                        # without the dashboard the scheduler's HTTP server (health, metrics)
                                        # still starts: on a free port of the same host, not on *:8787
                                        dashboard_address=self.dashboard_address if serve else f"{self.host}:0")
            self.client = Client(self.cluster)
            self.client.register_plugin(IgnoreInterrupt(), name=IgnoreInterrupt.name)
            self.client.register_plugin(QuietWorkerLog(), name=QuietWorkerLog.name)

    def _worker_memory(self) -> int | str:
        """Each worker's share of the memory: Dask's own ("auto", the machine's memory or its container's)
        knows nothing of a batch job's limit (Slurm's ``--mem``: a nested control group, :mod:`taisph.resources`),
        so the nannies' memory monitor, which ends a worker before the kernel kills it, did not act in a job."""
        budget = resources.memory_limit()
        if budget is None:
            return "auto"
        return max(min(budget.bytes, MEMORY_LIMIT) // self.workers, 1)

    def _connect(self, address: str) -> None:
        if not isinstance(address, str) or not address.strip():
            raise SchedulerError(None, "scheduler", address, "must be an address such as tcp://host:8786")
        try:
            self.client = Client(address, timeout=self.connect_timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SchedulerError(None, "scheduler", address,
                                 f"cannot reach a Dask scheduler there (timeout {self.connect_timeout:g} s: "
                                 f"{reason})") from None

    def stop_tasks(self, grace_s: float = stops.GRACE_S) -> None:
        """Ask the runs of this engine's tasks to write their checkpoints and stop, on every worker, and wait
        until they have (at most ``grace_s``): what :meth:`close` does while a command stops (module doc of
        :mod:`taisph.stops`).  Never raises: a worker that is gone or does not answer is not waited for."""
        client, futures = self.client, [f for f in list(self._submitted) if not f.done()]
        if client is None or not futures or self.lost:
            return
        keys = [f.key for f in futures]

        answered = threading.Event()

        def ask() -> None:
            deadline = time.monotonic() + grace_s
            try:
                client.cancel(futures)   # a stopped run's task raises Stopped: not to be run again (retries)
                while time.monotonic() < deadline:
                    # asked again at every poll: a task still in its set-up at the first request starts its
                    # run later (the loop's Ctrl-C then waited the whole grace for it, under load)
                    busy = client.run(stops.request_stop, keys, on_error="ignore")
                    answered.set()
                    if not any(isinstance(n, int) and n > 0 for n in busy.values()):
                        return
                    time.sleep(0.2)
            except Exception:   # noqa: BLE001 - a worker or scheduler going away: nothing more to wait for
                return

        # in a thread of its own, so that a worker that never answers holds the command at most grace_s
        waiter = threading.Thread(target=ask, name="taisph-stop-tasks", daemon=True)
        waiter.start()
        # a worker busy in compiled code (Taichi compiling a task's kernels holds the GIL) does not answer
        # at all: its task has no run to save yet, so no first answer in FIRST_ANSWER_S ends the wait
        waiter.join(FIRST_ANSWER_S)
        if answered.is_set():
            waiter.join(grace_s + 5.0)

    def close(self) -> None:
        """Close the client and the embedded cluster.  While a KeyboardInterrupt unwinds (Ctrl-C, SIGTERM,
        SIGHUP: the command stops) the running tasks are first asked to write their checkpoints
        (:meth:`stop_tasks`); a second interrupt skips that wait."""
        if sys.exc_info()[0] is not KeyboardInterrupt:
            self._close()
            return
        # the embedded scheduler's "broadcast to ... failed" of a worker that died by the job's signal
        # (taisph.stops.die_when_saved), or that the close ends while the request of stop_tasks is on, is not
        # shown beside the command's one line
        scheduler_log = logging.getLogger("distributed.scheduler")
        level = scheduler_log.level
        scheduler_log.setLevel(logging.CRITICAL)
        try:
            with contextlib.suppress(KeyboardInterrupt):
                self.stop_tasks()
            self._close()
        finally:
            scheduler_log.setLevel(level)

    def _close(self) -> None:
        if self.client is not None:
            # after SchedulerLost the client's reconnection attempt is cancelled by the close, which
            # distributed logs as a page of traceback beside taisph's one line: not shown then
            client_log = logging.getLogger("distributed.client")
            level = client_log.level
            if self.lost:
                client_log.setLevel(logging.CRITICAL)
            try:
                self.client.close()
            finally:
                client_log.setLevel(level)
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
        if self.deaths is not None:
            self.deaths.detach()

    def __enter__(self) -> Engine:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ work
    def _require(self) -> Client:
        if self.client is None:
            raise RuntimeError("the Engine is not started: use 'with Engine(...) as engine' or engine.start()")
        return self.client

    @property
    def dashboard_link(self) -> str | None:
        """The URL of the Dask dashboard, or None where none is served."""
        if self.client is None:
            return None
        if self.cluster is not None and not (self.dashboard and importlib.util.find_spec("bokeh")):
            return None
        try:
            return self.client.dashboard_link
        except Exception:   # noqa: BLE001 - a scheduler without an HTTP server has no link
            return None

    @property
    def n_workers(self) -> int:
        """Workers connected now."""
        return len(self._require().scheduler_info().get("workers", {}))

    def submit(self, fn: Callable, *args, key: str | None = None, **kwargs):
        """Run ``fn(*args, **kwargs)`` as one task; returns its Dask Future.

        ``key`` names the task (one key, one result: a second submit with a key that is still held
        returns the same future).  Tasks are impure (``pure=False``): without a key every call runs.
        """
        client = self._require()
        future = client.submit(fn, *args, key=key, pure=False, retries=self.retries, **kwargs)
        self._submitted.add(future)
        return future

    def wait_any(self, futures: Iterable, timeout: float | None = None) -> set:
        """The futures of ``futures`` that are finished (done, erred or cancelled).

        Blocks until at least one is finished, or ``timeout`` seconds (``timeout=0``: does not block);
        returns an empty set if none finished in time.
        """
        futures = list(futures)
        if not futures:
            return set()
        finished = {f for f in futures if f.done()}
        if finished or timeout == 0:
            self._check_connected(finished)
            return finished
        try:
            done, _ = wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return set()
        except CancelledError:   # distributed's FuturesCancelledError: the scheduler connection is lost
            raise SchedulerLost(self._lost()) from None
        self._check_connected(done)
        return set(done)

    def failure(self, exc: BaseException) -> str:
        """One line for a task that failed after its retries: a task whose worker processes kept dying
        says how the last one ended and what usually causes that (:mod:`taisph.parallel.deaths`)."""
        return why_failed(exc, self.deaths)

    def _check_connected(self, finished: set) -> None:
        """SchedulerLost if futures came back cancelled because the client is no longer connected (a
        cancelled future would otherwise read as a failed task, and every pending one would follow)."""
        if any(f.status == "cancelled" for f in finished) and self._require().status != "running":
            raise SchedulerLost(self._lost())

    def _lost(self) -> str:
        self.lost = True
        return f"lost the connection to the Dask scheduler at {self.scheduler or 'the embedded LocalCluster'}"

    def running_count(self, futures: Iterable) -> int:
        """How many of ``futures`` the workers are running now: those the scheduler has handed to a worker,
        at most as many as the workers have threads (a worker may hold more than it runs)."""
        client = self._require()
        try:
            processing = client.processing()
            threads = sum(client.nthreads().values())
        except Exception:   # noqa: BLE001 - a progress figure only: never stop the work for it
            return 0
        keys = {k for ks in processing.values() for k in ks}
        return min(sum(f.key in keys for f in futures), threads)

    def worker_pids(self) -> dict[str, int]:
        """Process id of every worker (address -> pid): for diagnostics and fault tests."""
        return self._require().run(os.getpid)


__all__ = ["Engine", "SchedulerError", "SchedulerLost", "TaichiRuntime"]
