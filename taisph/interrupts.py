"""Ctrl-C (SIGINT) of a command, from its first line to its time loop: held during start-up, never lost after.

:data:`startup` is the process's one :class:`StartupInterrupts`.  The command line calls :meth:`~StartupInterrupts.hold`
first: during the imports of compiled extensions and ``ti.init`` a SIGINT only sets a flag, because a
``KeyboardInterrupt`` raised inside the import of a C extension surfaces as an ``ImportError`` or a
traceback from deep inside Taichi.  :meth:`~StartupInterrupts.release` (start-up done) raises the held
interrupt, or arms the handler for the set-up that follows: a SIGINT then raises ``KeyboardInterrupt`` at
once, as Python's default handler does, *and* leaves the flag set.  The flag is for libraries that swallow
the exception: Taichi's kernel decorator, for one, reads the caller's source lines inside a bare
``try: ... except: pass`` (``kernel_impl._inside_class``), and a lazily imported module that defines
kernels spends most of its import there, so a Ctrl-C during set-up was lost about one time in six
(measured with 40 signals 1.0–1.45 s after Taichi's banner, 3 busy loops beside).  The run's time loop
(:class:`taisph.run._DeferredStop`) takes the flag over with :meth:`~StartupInterrupts.take`, so a
swallowed interrupt stops the run before its first step at the latest.  Only where SIGINT has Python's
default handler, in the main thread (a process started in the background ignores SIGINT and keeps
ignoring it).
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager


class StartupInterrupts:
    def __init__(self) -> None:
        self.received = False
        self._old = None

    def hold(self) -> None:
        """Hold SIGINT: it only sets the flag (start-up)."""
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self._old = signal.signal(signal.SIGINT, self._held)

    def _held(self, signum, frame) -> None:
        self.received = True

    def _armed(self, signum, frame) -> None:
        self.received = True
        raise KeyboardInterrupt

    def release(self, raise_held: bool = True) -> None:
        """Start-up is done: raise a held interrupt (``raise_held``), else arm the handler (module doc)."""
        if self._old is None:
            return
        if self.received and raise_held:
            self.restore()
            self.received = False
            raise KeyboardInterrupt
        signal.signal(signal.SIGINT, self._armed)

    def restore(self) -> None:
        """Give SIGINT its handler from before :meth:`hold` back (on the way out of the command)."""
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None

    def take(self) -> bool:
        """Whether a SIGINT came since :meth:`hold` that nobody has acted on; clears it."""
        got, self.received = self.received, False
        return got


startup = StartupInterrupts()


#: the stop signals besides SIGINT, where the platform has them (:func:`stop_signals`)
STOP_SIGNALS = ("SIGTERM", "SIGHUP", "SIGUSR1", "SIGUSR2", "SIGXCPU")


def stop_signals() -> tuple[int, ...]:
    """The signals that stop a command as Ctrl-C does, each unless this process was started with it ignored
    (``nohup`` ignores SIGHUP so that the command runs on: it must):

    - SIGTERM: a batch scheduler's time limit, ``kill``;
    - SIGHUP: the terminal hung up (an ssh connection dropped, the window closed);
    - SIGUSR1, SIGUSR2: the warning a batch job asks for before its time limit (Slurm's
      ``--signal=USR1@120``, PBS's ``qsig``);
    - SIGXCPU: a CPU-time limit reached (``ulimit -t``, PBS's ``cput``, LSF's ``-c``; SIGKILL follows at
      the hard limit).

    Before, SIGHUP, SIGUSR1, SIGUSR2 and SIGXCPU killed a run on the spot (exit 138 for SIGUSR1, 152 for
    SIGXCPU, measured on 495fb9e), and everything since its last checkpoint (up to ``checkpoint_wall``,
    600 s, of work) was lost; now the run writes its checkpoint and stops as on SIGTERM."""
    wanted = [getattr(signal, name) for name in STOP_SIGNALS if hasattr(signal, name)]
    return tuple(s for s in wanted if signal.getsignal(s) is not signal.SIG_IGN)


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP (:func:`stop_signals`) raise KeyboardInterrupt in the block, as Ctrl-C does, so a
    command stops with its one line on how to go on (main thread only; elsewhere nothing changes).  It
    also releases the start-up hold of SIGINT (:data:`startup`): ``sweep``, ``qstar`` and ``evolve`` never
    released it themselves, and ignored Ctrl-C for their whole run.

    A KeyboardInterrupt raised while a C library runs a Python callback (REBOUND's collision resolver) is
    dropped by ctypes as "unraisable": it is passed on as SIGINT, which REBOUND's own handler (installed
    while it integrates) turns into a clean stop of the integration.
    """
    startup.release()   # a command that sets up its stop is past its start-up: Ctrl-C acts from here on
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    def unraisable(info):
        if isinstance(info.exc_value, KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
        else:
            old_hook(info)

    old = {sig: signal.signal(sig, handler) for sig in stop_signals()}
    old_hook = sys.unraisablehook
    sys.unraisablehook = unraisable
    try:
        yield
    finally:
        for sig, previous in old.items():
            signal.signal(sig, previous)
        sys.unraisablehook = old_hook


def stopped(line: str, newline_first: bool = False) -> int:
    """A command stopped by Ctrl-C or SIGTERM: ``taisph: LINE`` on stderr (after a newline where a progress
    display was cut off mid-line), and the exit status 130."""
    print(f"{chr(10) if newline_first else ''}taisph: {line}", file=sys.stderr, flush=True)
    return 130


@contextmanager
def sigint_handler_kept() -> Iterator[None]:
    """Give SIGINT its Python handler back after the block.  REBOUND's ``integrate`` installs a C handler of
    its own (a Ctrl-C during the integration stops it: ``KeyboardInterrupt``) and leaves it installed, so
    every Ctrl-C after the first integration and outside the next one was lost: ``taisph evolve`` waiting
    for its SPH collisions could not be stopped (tests/test_interrupts_loop.py).  Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    handler = signal.getsignal(signal.SIGINT)
    try:
        yield
    finally:
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
