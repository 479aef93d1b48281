"""The ``sph`` outcome as a Dask task that runs :func:`taisph.parallel.resolve_sph` in a child process.

Why a child process: each collision's Taichi fields, kernels and memory are released when it ends, and a
crash in the SPH run (an LLVM assertion, running out of memory) takes down only the child, not the worker.
(Taichi's CPU backend builds fields only in the thread that called ``ti.init``; the worker plugin of
:class:`taisph.parallel.Engine` initialises in the task thread, so tasks may also run Taichi directly.)
The cost is one Python start and Taichi initialisation per collision (kernels come from
Taichi's offline cache after the first). The child writes the outcome as JSON (atomically); a failed
child raises, so Dask retries the task, and ``resolve_sph`` resumes a half-run collision from its
checkpoint.

    python -m taisph.evolve.sph_task COLLISION.json COLLISIONS_DIR SETTINGS.json OUT.json ARCH THREADS
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import taisph.runtime as runtime
from taisph.io.atomic import atomic_write_text
from taisph.parallel import resolve_sph


def resolve_sph_in_process(collision: dict, collisions_dir: str, settings: dict, arch: str = "cpu",
                           threads: int = 1) -> dict:
    """``resolve_sph(collision, collisions_dir, settings)`` in a child process (module doc)."""
    Path(collisions_dir).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=collisions_dir, prefix=".task-") as tmp:
        c_path, s_path, o_path = Path(tmp) / "collision.json", Path(tmp) / "settings.json", Path(tmp) / "out.json"
        c_path.write_text(json.dumps(collision))
        s_path.write_text(json.dumps(settings))
        proc = subprocess.run([sys.executable, "-m", "taisph.evolve.sph_task", str(c_path), str(collisions_dir),
                               str(s_path), str(o_path), arch, str(threads)], capture_output=True, text=True)
        if proc.returncode != 0 or not o_path.exists():
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-5:])
            raise RuntimeError(f"SPH collision {collision.get('id')} failed (exit {proc.returncode}): {tail}")
        return json.loads(o_path.read_text())


def main(argv: list[str]) -> int:
    c_path, collisions_dir, s_path, o_path, arch, threads = argv
    runtime.init(arch=arch, precision="f64", threads=int(threads))
    outcome = resolve_sph(json.loads(Path(c_path).read_text()), collisions_dir, json.loads(Path(s_path).read_text()))
    atomic_write_text(o_path, json.dumps(outcome))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
