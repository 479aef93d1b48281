"""What writing HDF5 files through memory costs: a checkpoint of N particles (the arrays of a 3-D run, ~480
bytes a particle) written with this checkout's :func:`taisph.io.hdf5.write_sealed` (built in HDF5's core
driver, its image written with Python I/O, the SHA-256 of the image in memory) against the one of an older
revision (``--old-ref``; HDF5 writing the file itself, then the file read back for its SHA-256), alternated in
one process, each the minimum of ``--repeat`` calls, into ``--dir`` (default: the temporary folder).

    python benchmarks/bench_write.py [--max-n 1e6] [--repeat 5] [--old-ref 425ee05] [--dir DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from git_module import module_at  # noqa: E402

from taisph.io import hdf5  # noqa: E402


def arrays(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(1)
    out = {k: rng.normal(size=(n, 3)) for k in ("x", "v", "dxdt", "dvdt")}
    out.update({k: rng.normal(size=(n, 3, 3)) for k in ("S", "dS")})
    out.update({k: rng.uniform(size=n) for k in ("m", "rho", "u", "sml", "drho", "du", "dsml", "damage",
                                                  "plastic_strain", "pot", "max_mu", "water_fraction")})
    out.update({k: np.arange(n, dtype=np.int32) for k in ("pid", "body", "mat", "n_flaws")})
    return out


def fill(f, data: dict[str, np.ndarray]) -> None:
    f.attrs["meta"] = '{"t": 0.0}'
    for name, value in data.items():
        f.create_dataset(name, data=value)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--max-n", type=float, default=1e6)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--old-ref", default="425ee05")
    p.add_argument("--dir", default=None)
    args = p.parse_args()
    old = module_at(args.old_ref, "taisph/io/hdf5.py")
    folder = Path(args.dir or tempfile.mkdtemp(prefix="taisph_write_"))
    sizes = [n for n in (1e4, 1e5, 1e6, 1e7) if n <= args.max_n]
    print(f"{'N':>8} {'MB':>8} {'memory s':>9} {'disk s':>9} {'ratio':>6}   (min of {args.repeat}, {folder})")
    for n in sizes:
        data = arrays(int(n))
        times = {"memory": [], "disk": []}
        for r in range(args.repeat):
            order = ("memory", "disk") if r % 2 == 0 else ("disk", "memory")
            for which in order:
                path = folder / f"{which}.h5"
                writer = hdf5.write_sealed if which == "memory" else old.write_sealed
                t0 = time.perf_counter()
                with writer(path) as f:
                    fill(f, data)
                times[which].append(time.perf_counter() - t0)
        mb = (folder / "memory.h5").stat().st_size / 1e6
        tm, td = min(times["memory"]), min(times["disk"])
        print(f"{n:8.0e} {mb:8.1f} {tm:9.3f} {td:9.3f} {tm / td:6.2f}")
        for which in times:
            (folder / f"{which}.h5").unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
