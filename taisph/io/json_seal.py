"""JSON files that detect their own damage: a SHA-256 of the content under the key :data:`SEAL_KEY`.

The evolve loop resumes from small JSON files (the settings of the run, the Python side of each
snapshot), and a byte changed on disk there can still parse: a digit of a water mass or a time, read back
silently wrong.  :func:`write_sealed_json` stores, beside the object's own keys, the SHA-256 of its
canonical text (:func:`json_digest`: ``json.dumps`` with sorted keys of the object as it reads back, so
the digest of what was written equals that of what is read: Python writes every float as its shortest
round-trip repr); :func:`read_sealed_json` recomputes it.  A file without the key (written before
2026-12-24) is returned unchecked, as before.  The same digest stands for files that cannot carry a key
of their own: a snapshot stores that of the collision ledger it continues (:mod:`taisph.evolve.loop`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from taisph.errors import RunDirError
from taisph.io.atomic import atomic_write_text

SEAL_KEY = "sha256"


def json_digest(obj) -> str:
    """SHA-256 of ``obj``'s canonical JSON text, equal for ``obj`` and for ``json.loads(json.dumps(obj))``."""
    canonical = json.loads(json.dumps(obj))           # tuples -> lists, non-string keys -> strings
    return hashlib.sha256(json.dumps(canonical, sort_keys=True).encode("ascii")).hexdigest()


def write_sealed_json(path: Path | str, obj: dict, indent: int | None = None) -> None:
    """Write ``obj`` (a dict without :data:`SEAL_KEY`) atomically as JSON, with its digest under that key."""
    if SEAL_KEY in obj:
        raise ValueError(f"the key {SEAL_KEY!r} is the seal's")
    atomic_write_text(Path(path), json.dumps({**obj, SEAL_KEY: json_digest(obj)}, indent=indent))


def read_sealed_json(what: str, path: Path | str, required: tuple[str, ...],
                     optional: tuple[str, ...] = ()) -> dict:
    """The object of a JSON file written by :func:`write_sealed_json`, its seal removed and checked.

    RunDirError (one line naming ``what`` and ``path``) if the file cannot be read, is not a JSON object,
    does not match its seal, lacks one of the ``required`` keys or holds a key that is neither required
    nor ``optional``.  A file without a seal is not checked against one; the key check still catches a
    seal whose own name was damaged.
    """
    try:
        obj = json.loads(Path(path).read_bytes())
    except (OSError, ValueError) as exc:             # UnicodeDecodeError and JSONDecodeError are ValueErrors
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else "not valid JSON"
        raise RunDirError(f"{what} {path} cannot be read ({reason})") from None
    if not isinstance(obj, dict):
        raise RunDirError(f"{what} {path} is damaged: not a JSON object")
    if SEAL_KEY in obj:
        seal = obj.pop(SEAL_KEY)
        if seal != json_digest(obj):
            raise RunDirError(f"{what} {path} is damaged: its content does not match its SHA-256")
    missing = [k for k in required if k not in obj]
    if missing:
        raise RunDirError(f"{what} {path} is damaged: it lacks the key {missing[0]!r}")
    unknown = sorted(set(obj) - set(required) - set(optional))
    if unknown:
        raise RunDirError(f"{what} {path} is damaged: it holds an unknown key {unknown[0]!r}")
    return obj


def read_sealed_cache(what: str, path: Path | str, keys: tuple[str, ...]) -> dict | None:
    """A cache written by :func:`write_sealed_json` with exactly ``keys``; None if it is missing or fails
    :func:`read_sealed_json`'s checks (the caller then computes it again)."""
    if not Path(path).is_file():
        return None
    try:
        return read_sealed_json(what, path, keys)
    except RunDirError:
        return None
