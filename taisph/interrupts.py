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
import threading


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
