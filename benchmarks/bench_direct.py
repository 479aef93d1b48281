"""Benchmark of direct-summation self-gravity: the current kernel against an older one, and the tree.

    PYTHONPATH=. python benchmarks/bench_direct.py [--old-ref 43e604c] [--ns 500,1000,2000,5000]
        [--repeat 7] [--out benchmarks/results/bench_direct.json]

The older ``taisph/gravity/direct.py`` is read from git (``git show REF:taisph/gravity/direct.py``, default
the last commit before the vectorised kernel) into a scratch module, and both run in this process on the
same particles, one Taichi CPU thread: a uniform-density unit sphere (random positions), equal masses,
G = 1, kernel softening with h = 1.2 x the mean spacing; cases: ``kernel`` with the particles in random
order and in cell order (cells of 2h, sorted as a simulation's periodic reordering leaves them), and
``plummer`` (eps = 0.01, random order).  Each call is timed by process CPU time (``time.process_time``,
after ``ti.sync``); the old and new kernels (and the tree, kernel cases) are called alternately,
``--repeat`` times each after a warm-up call, and the minimum is kept.  Reported per N and case: ms per
call, ns per pair (call time / N^2), the speed-up, the largest difference new - old relative to the
largest |acc| and |pot|, and TreeGravity (theta = 0.6, as the collision loop above its direct limit;
repeated calls on the same particles, i.e. refits as in a run) ms per call.  The compile time of each
direct kernel (first call minus a warm call, in a child process with the offline cache off) is
measured once.  ``uptime`` is recorded:
the machine may be shared.  ``tree_crossover_N``: the N where the tree's time equals the direct
kernel's (log-log interpolation; null outside the measured range).  One JSON object to stdout and to
``--out``.
"""

import argparse
import contextlib
import importlib.util
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
from git_module import module_at

with contextlib.redirect_stdout(sys.stderr):      # Taichi prints its banner on stdout: keep stdout JSON
    import taichi as ti

    import taisph.runtime as runtime
    from taisph.gravity import DirectGravity, TreeGravity

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _particles(n: int, rng: np.random.Generator, cells: bool):
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    x = u * rng.uniform(0.0, 1.0, n)[:, None] ** (1.0 / 3.0)
    h = np.full(n, 1.2 * (4.0 * math.pi / 3.0 / n) ** (1.0 / 3.0))
    if cells:
        c = np.floor((x + 1.0) / (2.0 * h[0])).astype(np.int64)
        x = x[np.lexsort((c[:, 2], c[:, 1], c[:, 0]))]
    return np.ascontiguousarray(x), np.full(n, 1.0 / n), h


def _call(solver, x, m, h, acc, pot) -> float:
    ti.sync()
    c0 = time.process_time()
    solver.compute(x, m, h, acc, pot)
    ti.sync()
    return time.process_time() - c0


def _compile_probe(path: str, soft: str) -> None:
    """(In a child process, offline cache off.) Print the first call's time minus a warm call's: the
    compile time of the direct kernel in ``path`` (a direct.py) for softening ``soft``."""
    with contextlib.redirect_stdout(sys.stderr):
        runtime.init("cpu", "f64", threads=1, offline_cache=False)
    spec = importlib.util.spec_from_file_location("direct_probe", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    x, m, h = _particles(64, np.random.default_rng(0), False)
    g = mod.DirectGravity(64, G=1.0, softening=soft, eps=0.01)
    acc, pot = np.zeros((64, 3)), np.zeros(64)
    first = _call(g, x, m, h, acc, pot)
    print(first - min(_call(g, x, m, h, acc, pot) for _ in range(3)))


def _compile_s(path: str, soft: str) -> float:
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run([sys.executable, os.path.abspath(__file__), "--compile-probe", path, soft],
                         check=True, capture_output=True, text=True, env=env, cwd=ROOT)
    return float(res.stdout.strip().splitlines()[-1])


def _crossover(rows: list, case: str, direct_key: str) -> float | None:
    """N where the tree's time equals the direct kernel's, log-log interpolated between measured N."""
    rs = [r for r in rows if r["case"] == case and "tree_ms" in r]
    for a, b in zip(rs[:-1], rs[1:], strict=True):
        ra, rb = math.log(a[direct_key] / a["tree_ms"]), math.log(b[direct_key] / b["tree_ms"])
        if ra <= 0.0 < rb:
            f = -ra / (rb - ra)
            return math.exp(math.log(a["N"]) + f * (math.log(b["N"]) - math.log(a["N"])))
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old-ref", default="43e604c", help="git ref of the older direct.py (default: %(default)s)")
    ap.add_argument("--ns", default="500,1000,2000,5000")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "results", "bench_direct.json"))
    ap.add_argument("--compile-probe", nargs=2, metavar=("PATH", "SOFTENING"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.compile_probe:
        _compile_probe(*args.compile_probe)
        return 0
    with contextlib.redirect_stdout(sys.stderr):
        runtime.init("cpu", "f64", threads=1)
    old = module_at(args.old_ref, "taisph/gravity/direct.py")
    new = sys.modules[DirectGravity.__module__]
    out = {"uptime_before": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
           "threads": 1, "repeat": args.repeat, "old_ref": args.old_ref,
           "timing": "min process CPU time of --repeat alternated calls",
           "compile_s": {f"{name}_{soft}": _compile_s(mod.__file__, soft) for soft in ("kernel", "plummer")
                         for name, mod in (("old", old), ("new", new))},
           "rows": []}
    rng = np.random.default_rng(2026)
    for n in [int(v) for v in args.ns.split(",")]:
        for case, soft, cells in (("kernel_random", "kernel", False), ("kernel_cells", "kernel", True),
                                  ("plummer_random", "plummer", False)):
            x, m, h = _particles(n, rng, cells)
            solvers = {"old": old.DirectGravity(n, G=1.0, softening=soft, eps=0.01),
                       "new": DirectGravity(n, G=1.0, softening=soft, eps=0.01)}
            if soft == "kernel":
                solvers["tree"] = TreeGravity(n, G=1.0, theta=0.6)
            res = {k: (np.zeros((n, 3)), np.zeros(n)) for k in solvers}
            best = {k: math.inf for k in solvers}
            for k, g in solvers.items():
                _call(g, x, m, h, *res[k])                 # warm-up (compiles the tree at its first size)
            for _ in range(args.repeat):
                for k, g in solvers.items():
                    best[k] = min(best[k], _call(g, x, m, h, *res[k]))
            (a0, p0), (a1, p1) = res["old"], res["new"]
            row = {"N": n, "case": case,
                   "old_ms": 1e3 * best["old"], "new_ms": 1e3 * best["new"],
                   "old_ns_per_pair": 1e9 * best["old"] / n ** 2, "new_ns_per_pair": 1e9 * best["new"] / n ** 2,
                   "speedup": best["old"] / best["new"],
                   "max_rel_diff_acc": float(np.abs(a1 - a0).max() / np.abs(a0).max()),
                   "max_rel_diff_pot": float(np.abs(p1 - p0).max() / np.abs(p0).max()),
                   "rel_diff_energy": solvers["new"].potential_energy() / solvers["old"].potential_energy() - 1.0}
            if "tree" in best:
                row["tree_ms"] = 1e3 * best["tree"]
                row["tree_over_new"] = best["tree"] / best["new"]
            out["rows"].append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    out["tree_crossover_N"] = {f"{case}_{k}": _crossover(out["rows"], case, f"{k}_ms")
                               for case in ("kernel_random", "kernel_cells") for k in ("old", "new")}
    out["uptime_after"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
