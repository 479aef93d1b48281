"""One writer per directory: an advisory lock on ``DIR/.taisph.lock`` while a command writes ``DIR``.

Two taisph processes writing one run directory at once mix their files: both append to ``conserved.csv``
(rows twice), a resume truncates the log under the other's feet, a fresh run with ``overwrite`` deletes the
other's snapshots.  That happens without anyone doing anything odd: ``taisph evolve --collisions-dir`` is
meant to be shared between campaigns, and two campaigns of one system meet the same first collision at the
same time; a batch job resubmitted while the first still runs resumes the same directory; Dask may run a
task twice when it takes a live worker for lost.

:func:`exclusive` takes the lock, or

* ``wait=False`` (the commands a user starts): raises :class:`taisph.errors.DirectoryInUse`, one line naming
  the directory and the holder (pid, host, command, since when), which the lock file records;
* ``wait=True`` (the tasks of a sweep or of the collision loop): waits until the holder is done, then goes
  on, and finds the run finished (reused) or resumes it from its checkpoint.

The lock is ``flock(2)`` on the lock file.  The kernel releases it when its holder dies, even by SIGKILL, so
there are no stale locks; a lock file left by a killed process is taken over.  On release the file is
removed while still locked, and a taker checks that the file it locked is still the one under the name
(the classic unlink race).  A directory the lock created is removed again on release if nothing else was
written into it, so a command that fails before writing leaves no empty directory.  The lock is re-entrant
within one thread (a stage taking the lock that its command holds); another thread of the same process is
another holder.  Where the file system has no locks (Lustre mounted without ``flock``, some FUSE file
systems: ENOSYS, ENOLCK, EOPNOTSUPP) the command goes on unlocked after one warning; where the directory
cannot be written, it goes on unlocked too, and its first write says why.

Linux's NFS client implements ``flock`` with byte-range locks on the server (since 2.6.12), so the lock
holds between nodes of a cluster that share the file system over NFS.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

from taisph.errors import DirectoryInUse

try:
    import fcntl
except ImportError:   # Windows: no flock; taisph's run directories go unlocked there
    fcntl = None

log = logging.getLogger(__name__)

#: the lock file's name inside a locked directory; listings of run directories skip it (:func:`entries`)
LOCK_NAME = ".taisph.lock"
#: seconds between two tries while waiting (``wait=True``)
POLL_S = 0.2

_NO_LOCKS = {errno.ENOSYS, errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL}
_held: dict[str, list] = {}        # realpath -> [thread id, depth, fd or None, whether the lock made the dir]
_held_guard = threading.Lock()
_warned: set[str] = set()


def entries(directory: str | Path) -> list[Path]:
    """The entries of ``directory`` but its lock file (an empty list where it does not exist)."""
    d = Path(directory)
    return [p for p in d.iterdir() if p.name != LOCK_NAME] if d.is_dir() else []


def holder(directory: str | Path) -> str:
    """Who holds the lock on ``directory``, as its lock file says (pid, host, command, since when)."""
    try:
        info = json.loads((Path(directory) / LOCK_NAME).read_text())
        return (f"pid {info['pid']} on {info['host']} since {info['since']}: "
                f"{' '.join(str(a) for a in info['command'])}")
    except (OSError, ValueError, KeyError, TypeError):   # being written, or taken over just now
        return "another taisph process"


def _record(fd: int) -> None:
    info = {"pid": os.getpid(), "host": socket.gethostname(), "command": [Path(sys.argv[0]).name, *sys.argv[1:]]
            if sys.argv and sys.argv[0] else [], "since": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")}
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)


def _warn_once(directory: Path, exc: OSError) -> None:
    key = str(directory)
    if key not in _warned:
        _warned.add(key)
        print(f"taisph: warning: cannot lock {directory} ({exc.strerror or exc}: the file system has no file "
              "locks): taisph cannot see other processes writing it; run one command at a time in it",
              file=sys.stderr, flush=True)


def _take(directory: Path, wait: bool, what: str) -> tuple[int | None, bool]:
    """flock ``directory/LOCK_NAME``: (its fd, or None when going on unlocked; whether the directory was made)."""
    path = directory / LOCK_NAME
    made = False
    waiting_said = False
    vanished = 0
    while True:
        try:
            if not directory.is_dir():
                directory.mkdir(parents=True)
                made = True
        except FileExistsError:   # made by another process just now, or a file: the command says so
            pass
        except OSError:   # not writable (read-only, permissions): the command's first write will say why
            return None, made
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except FileNotFoundError:   # removed by its last holder just now: make it again
            vanished += 1
            if vanished > 100 or directory.is_symlink() and not directory.exists():   # a dangling link
                return None, made
            continue
        except OSError:   # a file where the directory should be, read-only, permissions: as above
            return None, made
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            if not wait:
                raise DirectoryInUse(f"{directory} is in use by {holder(directory)}; one process at a time "
                                     f"writes a {what}: wait for that one to end (or stop it), then run the "
                                     "command again") from None
            if not waiting_said:
                waiting_said = True
                log.warning("taisph: waiting for %s, in use by %s", directory, holder(directory))
            time.sleep(POLL_S)
            continue
        except OSError as exc:
            os.close(fd)
            if exc.errno in _NO_LOCKS:
                _warn_once(directory, exc)
                return None, made
            raise
        try:   # the file locked must still be the one under the name: a releaser unlinks it, locked
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            _record(fd)
            return fd, made
        os.close(fd)


def _give(directory: Path, fd: int | None, made: bool) -> None:
    if fd is not None:
        try:
            os.unlink(directory / LOCK_NAME)   # still locked: a waiter that opened it sees it go and tries again
        except OSError:
            pass
        os.close(fd)
    if made:
        try:
            directory.rmdir()   # only if nothing was written into it
        except OSError:
            pass


@contextmanager
def exclusive(directory: str | Path, *, wait: bool = False, what: str = "run directory") -> Iterator[Path]:
    """Hold the lock on ``directory`` (created if missing) for the ``with`` block (module doc).

    ``wait=False``: :class:`taisph.errors.DirectoryInUse` where another process (or thread) holds it;
    ``wait=True``: wait for it.  ``what`` names the directory's kind in that message.
    """
    directory = Path(directory)
    key = os.path.realpath(directory)
    me = threading.get_ident()
    with _held_guard:
        mine = _held.get(key)
        if mine is not None and mine[0] == me:
            mine[1] += 1
    if mine is not None and mine[0] == me:
        try:
            yield directory
        finally:
            with _held_guard:
                mine[1] -= 1
        return
    if fcntl is None:
        yield directory
        return
    while True:
        fd, made = _take(directory, wait, what)
        with _held_guard:
            if key not in _held:   # another thread of this process holds no flock of its own: check here too
                _held[key] = entry = [me, 1, fd, made]
                break
        _give(directory, fd, False)
        if not wait:
            raise DirectoryInUse(f"{directory} is in use by another thread of this process; one at a time "
                                 f"writes a {what}")
        time.sleep(POLL_S)
    try:
        yield directory
    finally:
        with _held_guard:
            del _held[key]
        _give(directory, entry[2], entry[3])


__all__ = ["LOCK_NAME", "entries", "exclusive", "holder"]
