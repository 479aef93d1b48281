"""Why a task's worker processes died: the line a sweep point or a collision that Dask gave up on reports.

A worker process that dies while it runs a task (the kernel's out-of-memory killer, a crash in compiled
code, a batch system's limit) is restarted by its nanny, and the scheduler runs the task again; after
``allowed-failures + 1`` deaths it gives up with ``distributed.scheduler.KilledWorker``, whose text says
"Inspecting worker logs is often a good next step".  The embedded cluster's logs are silenced below
ERROR, so the user had no log to inspect, and the one fact that tells an out-of-memory kill from a crash,
how the process ended, was lost.

The nannies of the embedded ``LocalCluster`` live in the command's own process, and each logs a worker's
end at INFO ("Worker process 4242 was killed by signal 9"; ``distributed.nanny``).  :class:`WorkerDeaths`
keeps those records by process id, and :func:`why_failed` turns a ``KilledWorker`` into one line with the
last worker's end (the scheduler's ``WorkerState`` carries its pid) and what usually causes it.  The nanny
and the scheduler see a death by two different events (the process's exit, its connection's close), so
the failed task may reach the client before the nanny's record: :func:`why_failed` waits for it up to
``wait_s``.  The scheduler's own ERROR line for the task ("marked as failed because 3 workers died") says
what taisph's line says, beside it, and is dropped while the handler is attached.  A worker of an external
scheduler dies on another machine: the line then says that its log has the cause.
"""

from __future__ import annotations

import logging
import re
import signal
import threading

from distributed.scheduler import KilledWorker

from taisph.errors import one_line

NANNY_LOGGER = "distributed.nanny"
SCHEDULER_LOGGER = "distributed.scheduler"

_DEATH = re.compile(r"Worker process (\d+) (?:was killed by signal (\d+)|exited with status (\d+)"
                    r"|was killed by unknown signal)")
_MEMORY = re.compile(r"Worker \S+ \(pid=(\d+)\) exceeded (\d+)% memory budget")

#: what usually sends a worker process each signal
CAUSES = {
    signal.SIGKILL: "the kernel's out-of-memory killer sends it (dmesg says so), as does a batch system at "
                    "a job's memory limit: fewer workers, or fewer particles per run",
    signal.SIGSEGV: "a crash in compiled code (Taichi, REBOUND, a library they load)",
    signal.SIGBUS: "a crash in compiled code, or a file it had mapped was cut short (a full disk)",
    signal.SIGABRT: "compiled code aborted (Taichi, REBOUND or the C library): the worker's output above "
                    "says why",
    signal.SIGTERM: "something outside taisph ended the process (a batch system, an administrator)",
}


class WorkerDeaths(logging.Handler):
    """The ends of the embedded cluster's worker processes, by pid, from their nannies' log records."""

    def __init__(self) -> None:
        super().__init__(level=logging.INFO)
        self.ends: dict[int, str] = {}
        self.over_memory: dict[int, str] = {}   # pid -> the budget its nanny ended it at ("95%")
        self._changed = threading.Condition()
        self._scheduler_line = _GaveUpLine()
        self._level: int | None = None   # the nanny logger's own level before attach

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        over = _MEMORY.match(message)
        if over is not None:   # the nanny's memory monitor is about to send it SIGTERM
            self.over_memory[int(over.group(1))] = f"{over.group(2)}%"
            return
        m = _DEATH.match(message)
        if m is None:
            return
        pid, sig, status = m.groups()
        if int(pid) in self.over_memory:
            end = (f"used more than {self.over_memory[int(pid)]} of its memory limit and was ended by its "
                   "nanny (the embedded cluster divides the machine's memory, or its batch job's, among its "
                   "workers): fewer workers, or fewer particles per run")
        elif sig is not None:
            end = _signal_text(int(sig))
        elif status is not None:
            end = f"exited with status {status}"
        else:
            end = "was killed by an unknown signal"
        with self._changed:
            self.ends[int(pid)] = end
            self._changed.notify_all()

    def end_of(self, pid: int, wait_s: float = 0.0) -> str | None:
        """How process ``pid`` ended, waiting up to ``wait_s`` for its nanny's record; None if none came."""
        with self._changed:
            self._changed.wait_for(lambda: pid in self.ends, timeout=wait_s)
            return self.ends.get(pid)

    def attach(self) -> WorkerDeaths:
        logger = logging.getLogger(NANNY_LOGGER)
        logger.addHandler(self)
        self._level = logger.level
        if logger.getEffectiveLevel() > logging.INFO:   # a user's logging setup may have raised it
            logger.setLevel(logging.INFO)
        logging.getLogger(SCHEDULER_LOGGER).addFilter(self._scheduler_line)
        return self

    def detach(self) -> None:
        logger = logging.getLogger(NANNY_LOGGER)
        logger.removeHandler(self)
        if self._level is not None:
            logger.setLevel(self._level)
            self._level = None
        logging.getLogger(SCHEDULER_LOGGER).removeFilter(self._scheduler_line)


class _GaveUpLine(logging.Filter):
    """Drops the scheduler's "Task … marked as failed because N workers died while trying to run it"."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "workers died while trying to run it" not in record.getMessage()


def _signal_text(number: int) -> str:
    try:
        sig = signal.Signals(number)
    except ValueError:
        return f"was killed by signal {number}"
    cause = CAUSES.get(sig)
    return f"was killed by signal {number} ({sig.name}){'; ' + cause if cause else ''}"


def why_failed(exc: BaseException, deaths: WorkerDeaths | None, wait_s: float = 2.0) -> str:
    """One line for a task that failed: a ``KilledWorker`` in taisph's words (module doc), an error taisph
    names as its text, any other exception as its type and text, on one line."""
    if not isinstance(exc, KilledWorker):
        return one_line(exc)
    deaths_n = exc.allowed_failures + 1
    times = "once" if deaths_n == 1 else f"{deaths_n} times"
    pid = getattr(exc.last_worker, "pid", None)
    end = deaths.end_of(pid, wait_s) if deaths is not None and pid is not None else None
    if end is not None:
        how = f"the last one (pid {pid}) {end}"
    elif deaths is not None:
        how = f"the last one (pid {pid}) ended without a word"
    else:
        how = "the workers' logs on their machines say why"
    return f"its worker process died {times} while running it, and Dask gave it up: {how}"


__all__ = ["CAUSES", "WorkerDeaths", "why_failed"]
