"""The SHA-256 of a file, the one digest every seal and stamp of taisph uses (taisph.io.hdf5, taisph.io.json_seal's
callers, the pipeline's stage stamps, the EOS table cache)."""

from __future__ import annotations

import hashlib
from pathlib import Path


def file_sha256(path: Path | str, start: int = 0) -> str:
    """SHA-256 (hex) of the bytes of ``path`` from offset ``start`` on, read in 16 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        fh.seek(start)
        while chunk := fh.read(1 << 24):
            h.update(chunk)
    return h.hexdigest()
