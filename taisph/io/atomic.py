"""Atomic file replacement: a reader never sees a half-written snapshot, checkpoint or report.

The writer fills a temporary file in the same directory (so the final rename does not cross file
systems), the data are flushed to disk with ``fsync`` and the temporary file is renamed onto the final
name with ``os.replace``, which is atomic on POSIX and Windows. If the writer raises, the temporary file
is removed and whatever was at the final path before stays untouched.

:func:`atomic_directory` does the same for a directory of files committed together (a pipeline stage's
outputs with their stamp). A non-empty directory cannot be renamed onto another, so the commit sets the
old directory aside, renames the new one into place and then deletes the old one; a process killed
between the two renames leaves no directory under the final name and the old one aside, which
:func:`recover_directory` (called by the next :func:`atomic_directory` on that name) puts back.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: marker in the names of temporary files; listings of run directories skip names that contain it
TEMP_MARKER = ".tmp-"
#: marker in the name of a committed directory set aside while its replacement is renamed into place
ASIDE_MARKER = ".old-"
#: environment variable naming a :func:`fault_point` at which the process kills itself (tests)
FAULT_ENV = "TAISPH_FAULT_POINT"


def temp_name(final: Path) -> Path:
    """A fresh temporary path beside ``final`` (hidden, with :data:`TEMP_MARKER` in its name)."""
    return final.with_name(f".{final.name}{TEMP_MARKER}{os.getpid()}-{secrets.token_hex(4)}")


def is_temp_file(path: Path) -> bool:
    """True for a temporary file left by :func:`atomic_path` (e.g. after a crash)."""
    return path.name.startswith(".") and TEMP_MARKER in path.name


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(directory: Path) -> None:
    """Make the rename itself durable. Not possible on every platform (Windows): best effort."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(final: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``final``; on normal exit move it onto ``final`` atomically.

    The caller writes the complete file to the yielded path (and closes it) inside the ``with`` block.
    On an exception inside the block the temporary file is deleted and the exception propagates; an
    existing file at ``final`` is left as it was. An ``OSError`` of the temporary file (a full disk) is
    raised again naming ``final``. The parent directory is created if needed.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(final)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"atomic write of {final}: the writer did not create {tmp}")
        _fsync_file(tmp)
        os.replace(tmp, final)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename in (None, str(tmp), tmp) and exc.errno is not None:   # name the file, not its temporary
            raise OSError(exc.errno, exc.strerror, str(final)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(final.parent)


def atomic_write_text(path: Path | str, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(Path(path)) as tmp:
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            fh.write(text)


def fault_point(name: str) -> None:
    """Fault-injection hook of the commit steps: if the environment variable :data:`FAULT_ENV` equals
    ``name``, the process kills itself here with SIGKILL (no clean-up runs, as for a power cut or the
    kernel's OOM killer). The tests use it to prove that a commit interrupted at any step is recovered."""
    if os.environ.get(FAULT_ENV) == name:
        os.kill(os.getpid(), getattr(signal, "SIGKILL", signal.SIGTERM))


def _leftovers(final: Path) -> tuple[list[Path], list[Path]]:
    """Temporary directories and set-aside old directories of ``final`` left by interrupted commits."""
    temps, asides = [], []
    if final.parent.is_dir():
        for p in final.parent.iterdir():
            if p.name.startswith(f".{final.name}{TEMP_MARKER}"):
                temps.append(p)
            elif p.name.startswith(f".{final.name}{ASIDE_MARKER}"):
                asides.append(p)
    return temps, asides


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def recover_directory(final: Path | str) -> None:
    """Undo what an interrupted :func:`atomic_directory` commit left beside ``final``: if ``final`` is
    missing and an old directory was set aside, it is put back (the newest, if several); temporary
    directories and any other set-aside copies are deleted. Nothing is done if nothing was left."""
    final = Path(final)
    temps, asides = _leftovers(final)
    if asides and not final.exists():
        newest = max(asides, key=lambda p: p.stat().st_mtime_ns)
        os.rename(newest, final)
        _fsync_dir(final.parent)
        asides.remove(newest)
    for p in temps + asides:
        _remove(p)


def commit_directory(tmp: Path | str, final: Path | str, keep_others: bool = False) -> None:
    """Move the complete directory ``tmp`` onto ``final`` (crash-safe; see the module doc).

    Steps, each a :func:`fault_point` named ``<final name>:<step>``: every file of ``tmp`` and the
    directory are fsynced (``written``); an existing ``final`` is renamed aside (``aside``); ``tmp`` is
    renamed to ``final`` (``renamed``); the old directory is deleted. With ``keep_others`` the files of
    the old directory that ``tmp`` does not have are hard-linked (or copied) into ``tmp`` first, so that
    files written there by others survive the commit.
    """
    tmp, final = Path(tmp), Path(final)
    if keep_others and final.is_dir():
        for p in final.iterdir():
            dest = tmp / p.name
            if not p.is_file() or p.is_symlink() or dest.exists() or is_temp_file(p):
                continue
            try:
                os.link(p, dest)
            except OSError:
                shutil.copy2(p, dest)
    for p in sorted(tmp.rglob("*")):
        if p.is_file() and not p.is_symlink():
            _fsync_file(p)
    _fsync_dir(tmp)
    fault_point(f"{final.name}:written")
    aside = None
    if final.exists():
        aside = final.with_name(f".{final.name}{ASIDE_MARKER}{os.getpid()}-{secrets.token_hex(4)}")
        os.rename(final, aside)
        _fsync_dir(final.parent)
        fault_point(f"{final.name}:aside")
    os.rename(tmp, final)
    _fsync_dir(final.parent)
    fault_point(f"{final.name}:renamed")
    if aside is not None:
        _remove(aside)


@contextmanager
def atomic_directory(final: Path | str, keep_others: bool = False) -> Iterator[Path]:
    """Yield a fresh, empty temporary directory beside ``final``; on normal exit it replaces ``final``
    (:func:`commit_directory`), so that readers see either all the old files or all the new ones.

    Leftovers of an interrupted earlier commit are recovered first (:func:`recover_directory`). On an
    exception inside the block the temporary directory is deleted and ``final`` stays as it was. The
    commit itself has no clean-up handlers: a process killed anywhere in it leaves a state that
    :func:`recover_directory` repairs, which is what an exception raised there (a test) leaves too.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    recover_directory(final)
    tmp = temp_name(final)
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        _remove(tmp)
        raise
    commit_directory(tmp, final, keep_others=keep_others)
