"""stdout and stderr that outlive their terminal: a run never fails because nobody is left to read it.

A job started from an ssh session and left running (``taisph run big.toml &`` then ``exit``, a disowned
job, ``nohup`` with stderr still on the terminal) loses its terminal when the session ends: every write to
it then fails with EIO.  Before, a run that had done every step and written every snapshot ended with
``taisph: error: Input/output error`` (its summary table could not be printed) and exit status 2, the
status of bad input, or 1 where that line failed too (tests/test_hangup.py); a reader that went away
(``taisph sweep ... | head -3``) is the same class of fault, EPIPE.

:func:`install` wraps ``sys.stdout`` and ``sys.stderr``: the first write or flush that fails with EIO,
EPIPE or ENXIO points the stream's file descriptor at ``/dev/null`` (``dup2``), so that this write and every
later one, from Python or from compiled code writing to the descriptor, and the interpreter's last flush
at exit, succeed and go nowhere; the command carries on and ends with its own status.  Nothing else
changes: a terminal that is there is written as before.
"""

from __future__ import annotations

import errno
import os
import sys

#: the errors of a reader that is gone: a terminal hung up (EIO, ENXIO), a closed pipe (EPIPE)
GONE = (errno.EIO, errno.EPIPE, errno.ENXIO)


class SurvivingStream:
    """A text stream whose file descriptor goes to ``/dev/null`` once its reader is gone (module doc)."""

    def __init__(self, stream) -> None:
        self._stream = stream
        self.gone = False

    def _reader_gone(self, exc: OSError) -> bool:
        if exc.errno not in GONE or self.gone:
            return False
        try:
            fd = self._stream.fileno()
        except (OSError, ValueError):
            return False
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, fd)
        finally:
            os.close(null)
        self.gone = True
        return True

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            if not self._reader_gone(exc):
                raise
            return self._stream.write(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            if not self._reader_gone(exc):
                raise
            self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def install() -> None:
    """Wrap ``sys.stdout`` and ``sys.stderr`` (once; streams without a file descriptor are left alone).

    Call it before Taichi is imported: Taichi takes a ``sys.stdout`` that is not ``sys.__stdout__`` for a
    notebook's and wraps every kernel launch to copy the kernels' ``print`` output over (a Python call per
    launch, and an info line, "Graphical python shell detected").  ``TI_ENABLE_PYBUF=0`` (unless set) keeps
    kernels printing to the file descriptor, as in any terminal.
    """
    os.environ.setdefault("TI_ENABLE_PYBUF", "0")
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is None or isinstance(stream, SurvivingStream):
            continue
        try:
            stream.fileno()
        except (OSError, ValueError, AttributeError):
            continue
        setattr(sys, name, SurvivingStream(stream))


__all__ = ["GONE", "SurvivingStream", "install"]
