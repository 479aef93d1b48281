"""EOS evaluations per second: the analytic Tillotson of basalt against the same EOS as a (ρ, u) table.

    python benchmarks/bench_eos.py [--n 1000000] [--table 101,201,401] [--rounds 5] [--arch cpu|gpu]

One call of ``eos_kernel`` on n random states (ρ in [0.5, 2] ρ₀, u in [0, 2e7] J/kg, all Tillotson
branches) per case, cases alternated, best of ``--rounds``.  Uniform and logarithmic table axes are looked
up in O(1); the ``_irregular`` case (the largest table on jittered axes) measures the bisection.  Results
as JSON on stdout (and ``results/bench_eos.json`` with ``--save``).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--table", default="101,201,401", help="table sizes n (an n x n grid each)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--save", action="store_true")
    args = ap.parse_args()

    from taisph import runtime

    rt = runtime.init(args.arch, "f64")
    import taichi as ti

    from taisph.materials import build_param_table, load_material
    from taisph.materials.evaluate import tabulate_material
    from taisph.sph.eos import eos_kernel

    basalt = load_material("basalt")
    rng = np.random.default_rng(1)
    rho = rng.uniform(0.5, 2.0, args.n) * basalt.rho0
    u = rng.uniform(0.0, 2e7, args.n)
    mat = np.zeros(args.n, np.int32)
    cases = {"tillotson": basalt}
    tmp = Path(tempfile.mkdtemp())
    for size in (int(s) for s in args.table.split(",")):
        path = tmp / f"basalt_{size}.h5"
        tabulate_material(basalt, np.linspace(0.4, 2.2, size) * basalt.rho0, np.linspace(0.0, 2.2e7, size), path)
        cases[f"table_{size}x{size}"] = basalt.replace({"eos": "tabulated", "eos_table": str(path)})
    # the same largest table on slightly irregular axes: cells found by bisection instead of O(1)
    size = max(int(s) for s in args.table.split(","))
    jitter = 1.0 + 1e-3 * np.sin(np.arange(size))
    path = tmp / "basalt_irregular.h5"
    tabulate_material(basalt, np.linspace(0.4, 2.2, size) * basalt.rho0 * jitter,
                      np.linspace(0.0, 2.2e7, size) * jitter, path)
    cases[f"table_{size}x{size}_irregular"] = basalt.replace({"eos": "tabulated", "eos_table": str(path)})

    def nd(a, dtype):
        out = ti.ndarray(dtype, shape=a.shape)
        out.from_numpy(a)
        return out

    r_d, u_d, m_d = nd(rho, ti.f64), nd(u, ti.f64), nd(mat, ti.i32)
    p_d, c_d = ti.ndarray(ti.f64, shape=args.n), ti.ndarray(ti.f64, shape=args.n)
    tables = {k: nd(build_param_table([m]), ti.f64) for k, m in cases.items()}
    best = {k: float("inf") for k in cases}
    for t in tables.values():   # compile and warm up
        eos_kernel(r_d, u_d, m_d, t, p_d, c_d)
    ti.sync()
    for _ in range(args.rounds):
        for k, t in tables.items():
            t0 = time.perf_counter()
            eos_kernel(r_d, u_d, m_d, t, p_d, c_d)
            ti.sync()
            best[k] = min(best[k], time.perf_counter() - t0)
    result = {"device": rt.describe(), "n": args.n, "rounds": args.rounds,
              "evaluations_per_s": {k: args.n / v for k, v in best.items()},
              "time_relative_to_tillotson": {k: v / best["tillotson"] for k, v in best.items()}}
    text = json.dumps(result, indent=1)
    print(text)
    if args.save:
        (Path(__file__).parent / "results" / "bench_eos.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
