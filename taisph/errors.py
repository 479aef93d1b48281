"""Errors a user can cause. The CLI prints them on one line, without a traceback, and exits 2."""

from __future__ import annotations


class TaisphError(Exception):
    """Base class of every error caused by input (scenario, material, system file) or a bad state."""


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (whitespace and newlines folded): an error taisph names, or a bare
    ``Exception`` (distributed re-raises a worker's error it cannot rebuild as one), as its text; any other
    with its type in front (``ValueError: ...``), as a failed point, task or command reports it."""
    text = " ".join(str(exc).split())
    return text if isinstance(exc, TaisphError) or type(exc) is Exception else f"{type(exc).__name__}: {text}"


class ConfigError(TaisphError, ValueError):
    """A scenario or system file (or an API argument) is malformed: names the file, the key and the value."""

    def __init__(self, file: str | None, key: str, value: object, reason: str) -> None:
        self.file, self.key, self.value, self.reason = file, key, value, reason
        where = f"{_printable(file)}: " if file else ""
        super().__init__(f"{where}{_printable(key)} = {value!r}: {reason}")


def _printable(text: object) -> str:
    """``text`` with its control characters escaped as repr() writes them: a key a user wrote as "\n" (TOML
    allows any quoted key) shows as \n, on the error's one line."""
    s = str(text)
    return s if s.isprintable() else "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)


class MaterialError(TaisphError):
    """Unknown material or a material parameter out of range."""


class StateError(TaisphError):
    """The particle state turned non-finite or unphysical during a run."""


class RunDirError(TaisphError):
    """A run directory is missing, incomplete or holds no snapshots."""


class WriteError(RunDirError):
    """A file could not be written (a full disk, a quota, a failing device): the message names the file and
    how to go on; every file written before it is whole (atomic writes, :mod:`taisph.io.atomic`)."""

    @classmethod
    def of(cls, exc: OSError, where: object, then: str) -> WriteError:
        """``cannot write FILE: REASON; THEN`` for ``exc`` (FILE its file name, else ``where``)."""
        return cls(f"cannot write {exc.filename or where}: {exc.strerror or exc}; {then}")


class DirectoryInUse(RunDirError):
    """Another process writes this run directory now (:func:`taisph.io.lock.exclusive`): the message names
    it and the holder (pid, host, command, since when)."""


class SchedulerLost(TaisphError):
    """The Dask scheduler went away while tasks ran (it was stopped, its node died): the tasks still
    pending are lost, what they wrote to disk is kept (each run resumes from its checkpoint)."""


class ExtraMissingError(TaisphError):
    """An optional extra (e.g. WoMa for real EOS tables and planet bodies) is needed but not installed."""
