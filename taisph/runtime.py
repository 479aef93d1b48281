"""The one ``ti.init`` of a process: backend, precision and threads.

Physics code never calls ``ti.init``; the CLI, the tests (``tests/conftest.py``) and user scripts call
:func:`init` once; it also installs the lean kernel launch of :mod:`taisph.launch`.  A second call with
the same settings is a no-op; a second call with different settings raises, because Taichi would
silently drop every compiled kernel and allocated array.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
from dataclasses import dataclass

import taichi as ti

from taisph import caches, launch, resources, taichi_frontend
from taisph.errors import TaisphError

ARCHS = ("cpu", "gpu", "cuda", "vulkan", "metal")
PRECISIONS = ("f64", "f32")


@dataclass(frozen=True)
class Runtime:
    arch: str          # what was asked for
    backend: str       # what Taichi started on (x64, arm64, cuda, vulkan, metal)
    precision: str
    threads: int | None

    @property
    def real(self):
        """The Taichi float type of the run (ti.f64 or ti.f32)."""
        return ti.f64 if self.precision == "f64" else ti.f32

    @property
    def np_real(self):
        import numpy as np

        return np.float64 if self.precision == "f64" else np.float32

    def describe(self) -> str:
        t = f", {self.threads} thread{'s' if self.threads != 1 else ''}" if self.threads else ""
        version = ".".join(str(x) for x in ti.__version__)
        return f"taichi {version} on {self.backend} ({self.precision}{t})"


_current: Runtime | None = None

#: the GPU backends ``arch="gpu"`` tries, in order (Metal only exists on macOS)
GPU_BACKENDS = ("cuda", "vulkan", "metal") if sys.platform == "darwin" else ("cuda", "vulkan")

_PROBE = ("import sys, taichi as ti\n"
          "ti.init(arch=getattr(ti, sys.argv[1]), log_level=ti.ERROR)\n"
          "print('BACKEND', str(ti.lang.impl.current_cfg().arch).split('.')[-1])\n")


def probe_backend(arch: str, timeout: float = 120.0) -> tuple[bool, str]:
    """Whether Taichi starts on the GPU backend ``arch`` (cuda, vulkan, metal) on this machine.

    Tried in a child process, because ``ti.init`` on a machine without the device may crash the process
    (Taichi 1.7.4, ``arch=ti.gpu`` without a GPU: a segmentation fault) or silently start on the CPU.
    Returns (ok, why-not).
    """
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE, arch], capture_output=True, text=True,
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"no answer in {timeout:.0f} s"
    backend = next((ln.split()[1] for ln in res.stdout.splitlines() if ln.startswith("BACKEND ")), None)
    if res.returncode != 0:
        return False, f"ti.init failed (exit status {res.returncode})"
    if backend != arch:
        return False, f"taichi started on {backend} instead"
    return True, ""


def resolve_arch(arch: str) -> tuple[str, str | None]:
    """The backend to start for ``arch``, and a one-line note when that is not what was asked for.

    ``cpu``: the CPU.  ``gpu``: the first of :data:`GPU_BACKENDS` that starts (probed safely, see
    :func:`probe_backend`), else the CPU with a note.  ``cuda``/``vulkan``/``metal``: that backend if it
    starts, else a :class:`TaisphError` (asking for one backend by name and getting another is an error).
    """
    if arch == "cpu":
        return "cpu", None
    if arch == "gpu":
        tried = []
        for cand in GPU_BACKENDS:
            ok, why = probe_backend(cand)
            if ok:
                return cand, None
            tried.append(f"{cand}: {why}")
        return "cpu", f"no GPU backend available ({'; '.join(tried)}); running on the CPU"
    ok, why = probe_backend(arch)
    if not ok:
        raise TaisphError(f"arch = {arch!r}: the {arch} backend does not start on this machine ({why}); "
                          "use --arch cpu, or --arch gpu to take any GPU backend or else the CPU")
    return arch, None


def init(arch: str = "cpu", precision: str = "f64", threads: int | None = None,
         debug: bool = False, offline_cache: bool = True) -> Runtime:
    """Initialise Taichi once for this process and return what was started.

    ``arch="gpu"`` takes the first GPU backend that starts (CUDA, Vulkan, Metal; probed in a child
    process, :func:`resolve_arch`) and falls back to the CPU with one line on stderr if there is none;
    ``arch="cuda"`` (or vulkan, metal) raises :class:`TaisphError` if that backend does not start.
    ``threads`` sets the CPU thread count (default: every core this process may use,
    :func:`taisph.resources.usable_cores`;
    must be >= 1).
    """
    global _current
    if arch not in ARCHS:
        raise TaisphError(f"runtime.arch = {arch!r}: must be one of {', '.join(ARCHS)}")
    if precision not in PRECISIONS:
        raise TaisphError(f"runtime.precision = {precision!r}: must be one of {', '.join(PRECISIONS)}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise TaisphError(f"runtime.threads = {threads!r}: must be a whole number >= 1 (leave it out for all "
                          "cores)")
    if _current is not None:
        if (arch, precision, threads) != (_current.arch, _current.precision, _current.threads):
            if arch == _current.arch and precision == _current.precision and threads is None:
                return _current
            raise TaisphError(
                f"taichi already initialised as {_current.describe()}; "
                f"cannot re-initialise as arch={arch}, precision={precision} in the same process")
        return _current
    start, note = resolve_arch(arch)
    if note:
        print(f"taisph: {note}", file=sys.stderr, flush=True)
    if offline_cache:   # a home that cannot be written crashed the process at exit (taisph.caches)
        offline_cache = caches.taichi_kernel_cache()
    ti_arch = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "metal": ti.metal}[start]
    kwargs = dict(arch=ti_arch, default_fp=ti.f64 if precision == "f64" else ti.f32,
                  default_ip=ti.i32, debug=debug, offline_cache=offline_cache,
                  log_level=ti.WARN)
    threads_used = None
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    elif ti_arch == ti.cpu:
        kwargs["cpu_max_num_threads"] = threads_used = resources.usable_cores()
    # ti.init prints "[Taichi] Starting on arch=x64" on stdout, a command's result (taisph/__init__.py): the
    # commands name the backend on stderr themselves (Runtime.describe), so the line is dropped
    with contextlib.redirect_stdout(io.StringIO()):
        ti.init(**kwargs)
    launch.install()          # lean kernel launches (taisph.launch), bit-identical to Taichi's own
    taichi_frontend.install()  # position strings formatted once (taisph.taichi_frontend), the same IR
    backend = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    _current = Runtime(arch=arch, backend=backend, precision=precision,
                       threads=threads or (threads_used if backend in ("x64", "arm64") else None))
    return _current


def numpy_dtype(arr):
    """The numpy dtype of a Taichi ndarray (without copying the array to find out)."""
    import numpy as np
    from taichi.lang.util import to_numpy_type

    return np.dtype(to_numpy_type(arr.dtype))


def current() -> Runtime:
    """The runtime of this process, initialising the CPU f64 default if nobody did."""
    return _current if _current is not None else init()


def is_initialised() -> bool:
    return _current is not None
