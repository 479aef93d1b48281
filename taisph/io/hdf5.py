"""HDF5 files that detect their own damage: a SHA-256 of the file in its user block, checked before HDF5
reads a byte.

A snapshot or checkpoint that a disk, a copy or a transfer damaged must fail its read in one line, not
hand wrong numbers to a resumed run or a fragment search, and not crash: the HDF5 library itself reads
some damaged files silently wrong (a flipped byte in a name drops a dataset, one in a datatype message
changes values) and crashes on others (a segmentation fault, measured in tests/test_io_damage.py).  So
the writers reserve HDF5's *user block*, the first :data:`USERBLOCK` bytes, which the HDF5 format leaves
to the application (every HDF5 reader skips it: h5py, ParaView through the XDMF file, swiftsimio), and
:func:`seal` writes there, once the file is complete, :data:`MAGIC` and the SHA-256 of everything after
the user block.  :func:`check_seal` recomputes it before the file is opened.  A file that starts with
HDF5's own signature instead (written before 2026-12-24, or by another program) is read unchecked, as
before.  Cost: one hashing pass over the file (~1.3 GB/s here) at each write and read.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py

from taisph.errors import RunDirError
from taisph.io.atomic import atomic_path
from taisph.io.digest import file_sha256

USERBLOCK = 512                         # bytes; HDF5 wants a power of two >= 512
MAGIC = b"taisph sha256 "               # then 64 hex digits and a newline; the rest of the block is zeros
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"   # the first bytes of an HDF5 file without a user block


def create(path: Path | str) -> h5py.File:
    """A new HDF5 file (mode "w") with the user block :func:`seal` fills once the file is closed."""
    return h5py.File(path, "w", userblock_size=USERBLOCK)


@contextmanager
def write_sealed(path: Path | str) -> Iterator[h5py.File]:
    """An HDF5 file written atomically at ``path`` (:func:`taisph.io.atomic.atomic_path`) and sealed once the
    body of the ``with`` is done; if the body raises, nothing is written."""
    with atomic_path(Path(path)) as tmp:
        with create(tmp) as f:
            yield f
        seal(tmp)


def seal(path: Path | str) -> None:
    """Write MAGIC and the SHA-256 of the HDF5 part into the user block of the closed file ``path``."""
    digest = file_sha256(path, USERBLOCK)
    with open(path, "r+b") as fh:
        fh.write(MAGIC + digest.encode("ascii") + b"\n")


def check_seal(what: str, path: Path | str) -> None:
    """RunDirError (one line, naming ``path``) unless the file is sealed and its SHA-256 matches, or it is
    an unsealed HDF5 file (read unchecked); call before opening the file with h5py."""
    with open(path, "rb") as fh:
        head = fh.read(len(MAGIC) + 65)
        if head.startswith(HDF5_SIGNATURE):
            return
        if not head.startswith(MAGIC):
            raise RunDirError(f"{what} {path} is damaged or not a taisph HDF5 file (its first bytes are neither "
                              "taisph's seal nor HDF5's signature)")
        if head[len(MAGIC):] != file_sha256(path, USERBLOCK).encode("ascii") + b"\n":
            raise RunDirError(f"{what} {path} is damaged: its content does not match the SHA-256 in its header")
