"""HDF5 files written whole or not at all, and files that detect their own damage: a SHA-256 of the file
in its user block, checked before HDF5 reads a byte.

A snapshot or checkpoint that a disk, a copy or a transfer damaged must fail its read in one line, not
hand wrong numbers to a resumed run or a fragment search, and not crash: the HDF5 library itself reads
some damaged files silently wrong (a flipped byte in a name drops a dataset, one in a datatype message
changes values) and crashes on others (a segmentation fault, measured in tests/test_io_damage.py).  So
the writers reserve HDF5's *user block*, the first :data:`USERBLOCK` bytes, which the HDF5 format leaves
to the application (every HDF5 reader skips it: h5py, ParaView through the XDMF file, swiftsimio), and
:func:`write_sealed` writes there, once the file is complete, :data:`MAGIC` and the SHA-256 of everything
after the user block.  :func:`check_seal` recomputes it before the file is opened.  A file that starts
with HDF5's own signature instead (written before 2026-12-24, or by another program) is read unchecked,
as before.  Cost: one hashing pass over the file (~1.3 GB/s here) at each write and read.

Every HDF5 file taisph writes goes through :func:`write_file`, which builds it in memory, so that a full
disk or a failing write reaches taisph as one ``OSError`` and never inside the HDF5 library.
"""

from __future__ import annotations

import contextlib
import hashlib
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py

from taisph.errors import RunDirError
from taisph.io.atomic import TEMP_MARKER, atomic_path
from taisph.io.digest import file_sha256

USERBLOCK = 512                         # bytes; HDF5 wants a power of two >= 512
MAGIC = b"taisph sha256 "               # then 64 hex digits and a newline; the rest of the block is zeros
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"   # the first bytes of an HDF5 file without a user block


#: the core driver grows its buffer by this much: a few reallocations even for a 1e7-particle checkpoint
MEMORY_BLOCK = 4 << 20


@contextmanager
def write_file(path: Path | str, sealed: bool = False) -> Iterator[h5py.File]:
    """An HDF5 file built in memory and written to ``path`` atomically once the body of the ``with`` is done.

    HDF5 never touches the disk here: the file is filled through HDF5's core driver (no backing store),
    its image taken, and the image written with ordinary file I/O inside
    :func:`taisph.io.atomic.atomic_path`.  A disk that fills up or fails during the write is then one
    ``OSError`` naming the file, and whatever was at ``path`` before stays; an HDF5 library that meets a
    full disk itself fails in its clean-up instead (a page of "Can't decrement id ref count" and a
    segmentation fault, measured on a 200 kB tmpfs).  The bytes equal those HDF5 writes to disk (checked
    in tests/test_io_disk_full.py).  Cost: the file is held in memory twice while it is written.

    ``sealed``: the file gets the user block of :data:`USERBLOCK` bytes holding :data:`MAGIC` and the
    SHA-256 of the image (:func:`check_seal`).  If the body raises, nothing is written.
    """
    path = Path(path)
    name = f"{path.name}{TEMP_MARKER}memory-{secrets.token_hex(6)}"   # a name only: no backing store
    f = h5py.File(name, "w", driver="core", backing_store=False, block_size=MEMORY_BLOCK,
                  userblock_size=USERBLOCK if sealed else 0)
    try:
        yield f
        f.flush()
        image = f.id.get_file_image()       # the file after its user block
    finally:
        f.close()
    head = (MAGIC + hashlib.sha256(image).hexdigest().encode("ascii") + b"\n").ljust(USERBLOCK, b"\0") \
        if sealed else b""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(head)
            fh.write(image)


def write_sealed(path: Path | str) -> contextlib.AbstractContextManager[h5py.File]:
    """:func:`write_file` with the seal: a snapshot's or checkpoint's way to disk."""
    return write_file(path, sealed=True)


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
