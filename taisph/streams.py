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

A standard stream that is not there at all is the other half of that class: ``taisph run big.toml 2>&-``,
a service or batch wrapper that starts the command with stdin, stdout or stderr closed.  The kernel hands
the lowest free descriptor to the next file opened, so the run's own lock file became its stdout or stderr
(``/tmp/run/.taisph.lock`` was descriptor 1, measured in ``/proc/PID/fd``), to be written by anything that
prints there from compiled code; Python sets ``sys.stderr`` to ``None``, so ``print(..., file=sys.stderr)``
wrote every progress line into the result on stdout, and the run died after its first step
(``AttributeError: 'NoneType' object has no attribute 'isatty'``, exit 1, and no line to say so), every point
of a sweep with it (tests/test_standard_streams.py).  :func:`install` first points every closed descriptor
of the three at ``/dev/null``, and gives Python a stream for it, as a daemon does before it opens a file.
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


#: the standard streams: descriptor, name in :mod:`sys`, mode for a stand-in on ``/dev/null``
STANDARD = ((0, "stdin", "r"), (1, "stdout", "w"), (2, "stderr", "w"))


def open_closed_standard_streams() -> None:
    """Point each closed descriptor of stdin, stdout and stderr at ``/dev/null``.

    Python starts with ``sys.stdin`` / ``sys.stdout`` / ``sys.stderr`` ``None`` for a descriptor that was
    closed when it started; each of those gets a text stream on the new descriptor (and ``sys.__stdin__``
    and the like too, where they are ``None``).  Descriptors that are open are left as they are.
    """
    for fd, name, mode in STANDARD:
        try:
            os.fstat(fd)
            continue
        except OSError as exc:
            if exc.errno != errno.EBADF:
                continue
        null = os.open(os.devnull, os.O_RDONLY if mode == "r" else os.O_WRONLY)
        if null != fd:      # the lowest free descriptor is fd, the lower ones being open by now
            os.dup2(null, fd)
            os.close(null)
        if getattr(sys, name) is None:
            stream = open(fd, mode, buffering=1 if mode == "w" else -1, encoding="utf-8",
                          errors="backslashreplace", closefd=False)
            setattr(sys, name, stream)
            if getattr(sys, f"__{name}__") is None:
                setattr(sys, f"__{name}__", stream)


def install() -> None:
    """Open closed standard streams (:func:`open_closed_standard_streams`), then wrap ``sys.stdout`` and
    ``sys.stderr`` (once; streams without a file descriptor are left alone).

    Call it before Taichi is imported: Taichi takes a ``sys.stdout`` that is not ``sys.__stdout__`` for a
    notebook's and wraps every kernel launch to copy the kernels' ``print`` output over (a Python call per
    launch, and an info line, "Graphical python shell detected").  ``TI_ENABLE_PYBUF=0`` (unless set) keeps
    kernels printing to the file descriptor, as in any terminal.
    """
    os.environ.setdefault("TI_ENABLE_PYBUF", "0")
    open_closed_standard_streams()
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is None or isinstance(stream, SurvivingStream):
            continue
        try:
            stream.fileno()
        except (OSError, ValueError, AttributeError):
            continue
        setattr(sys, name, SurvivingStream(stream))


__all__ = ["GONE", "STANDARD", "SurvivingStream", "install", "open_closed_standard_streams"]
