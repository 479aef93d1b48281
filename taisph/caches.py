"""Cache directories that can be written: Taichi's compiled kernels and taisph's converted EOS tables.

Both live under the user's home by default: Taichi's offline cache in ``$XDG_CACHE_HOME/taichi/ticache``
(``~/.cache`` without it; ``TI_OFFLINE_CACHE_FILE_PATH`` overrides), the tables in ``~/.cache/taisph/eos``
(``TAISPH_CACHE`` overrides).  A compute node whose home is mounted read-only, a container with the home
bound read-only, or a batch job whose ``HOME`` does not exist cannot write there.  Measured on 495fb9e with
``HOME`` on a read-only file system:

- ``taisph run`` did every step, printed its summary, and then died in the interpreter's exit with SIGSEGV
  (exit status 139, a failed job to a batch system): Taichi writes its kernel cache at exit and crashed;
- a tabulated EOS failed the run before its first step: ``OSError: [Errno 30] Read-only file system:
  '/mnt/ro/.cache'`` from the table's conversion.

:func:`taichi_kernel_cache` and :func:`writable_dir` find such a directory before it is used and take a
directory of this user's own under the system's temporary directory instead (``/tmp/taisph-<user>/``), with
one line saying so; Taichi's choice is handed to the processes started later (the workers of an embedded
Dask cluster) through ``TI_OFFLINE_CACHE_FILE_PATH``.  A directory that can be written is used as before.

A command that ends because a file system takes no more data (a full disk, a quota, a file-size limit) ends
without Taichi's write of its kernel cache (:func:`end_keeping_the_kernel_cache`).  Taichi 1.7.4 writes the
cache's index, ``ticache.tcb``, in place when its program is destroyed at the interpreter's end; on such a
file system the index is cut short, and the next process to end finds it corrupted and deletes every cached
kernel (Taichi's ``CacheCleaner`` treats a corrupted index as one of an older version).  Measured in the
test suite (``tests/test_io_disk_full.py``, ``taisph run`` under ``RLIMIT_FSIZE`` = 6 kB): the index cut
from 64,460 to 6,000 bytes, then 379 cached kernels deleted at the next process's exit, and every later
process compiled again what it had loaded before.
"""

from __future__ import annotations

import atexit
import errno
import getpass
import os
import sys
import tempfile
from pathlib import Path

#: the environment variable Taichi reads for its offline cache (``ti.init``'s ``offline_cache_file_path``)
TAICHI_CACHE_ENV = "TI_OFFLINE_CACHE_FILE_PATH"

_said: set[str] = set()

#: the errors of a file system that takes no more data
FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})


def _say(note: str) -> None:
    """One line on stderr, once per process."""
    if note not in _said:
        _said.add(note)
        print(f"taisph: {note}", file=sys.stderr, flush=True)


def why_not_writable(path: str | Path) -> str | None:
    """``None`` if ``path`` is (made) a directory a file can be created in, else the reason (errno text).

    It creates the directory and its parents as needed, and a probe file that it removes again."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".taisph-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None


def user_temp_dir(*parts: str) -> Path:
    """``<temporary directory>/taisph-<user>/<parts>``: this user's own, on a file system that can be written."""
    try:
        user = getpass.getuser()
    except (KeyError, OSError):   # no passwd entry (a container's numeric uid)
        user = str(os.getuid()) if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir(), f"taisph-{user}", *parts)


def writable_dir(preferred: Path, what: str, *fallback: str) -> Path:
    """``preferred`` if it can be written, else :func:`user_temp_dir` ``(*fallback)`` with one line saying why.

    Raises ``OSError`` only when neither can be written."""
    why = why_not_writable(preferred)
    if why is None:
        return preferred
    other = user_temp_dir(*fallback)
    why_other = why_not_writable(other)
    if why_other is not None:
        raise OSError(f"{what} {preferred} cannot be written ({why}), nor {other} ({why_other})")
    _say(f"{what} {preferred} cannot be written ({why}): {other} is used instead")
    return other


def taichi_default_cache() -> Path:
    """Taichi's offline cache directory: ``TI_OFFLINE_CACHE_FILE_PATH``, else ``$XDG_CACHE_HOME/taichi/ticache``
    (``~/.cache`` without it), the rule of Taichi 1.7's ``CompileConfig`` (checked in tests/test_caches.py)."""
    given = os.environ.get(TAICHI_CACHE_ENV)
    if given:
        return Path(given).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path("~/.cache").expanduser())
    return Path(base) / "taichi" / "ticache"


def taichi_kernel_cache() -> bool:
    """Make sure Taichi's offline cache can be written; ``False``: none can, compile without a cache.

    When the default cannot be written, the fallback is set in ``TI_OFFLINE_CACHE_FILE_PATH``, where
    ``ti.init`` and every process started afterwards (the workers of an embedded cluster) find it."""
    try:
        path = writable_dir(taichi_default_cache(), "Taichi's kernel cache", "ticache")
    except OSError as exc:
        _say(f"{exc}: kernels are compiled afresh in every process")
        return False
    if path != taichi_default_cache():
        os.environ[TAICHI_CACHE_ENV] = str(path)
    return True


def file_system_full(exc: BaseException | None) -> bool:
    """Whether ``exc``, or an exception it was raised from or while handling, is a file system that takes
    no more data (``ENOSPC``, ``EFBIG``, ``EDQUOT``)."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in FULL_ERRNOS:
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def end_keeping_the_kernel_cache(code: int) -> None:
    """End the process now with exit status ``code``: Python's exit handlers run, the interpreter's tear-down
    does not, and with it Taichi's write of its kernel cache (module docstring).  The kernels this process
    compiled are not cached; the cache stays as it was.  For a command that ends on a full file system."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a stream closed, or itself on the full file system
            pass
    atexit._run_exitfuncs()
    os._exit(code)


__all__ = ["FULL_ERRNOS", "TAICHI_CACHE_ENV", "end_keeping_the_kernel_cache", "file_system_full",
           "taichi_default_cache", "taichi_kernel_cache", "user_temp_dir", "why_not_writable", "writable_dir"]
