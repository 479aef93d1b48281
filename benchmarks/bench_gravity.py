"""Benchmark of the self-gravity solvers: tree build and walk time against N, direct summation, accuracy.

    PYTHONPATH=. python benchmarks/bench_gravity.py [--max-n 1e6] [--arch cpu|gpu] [--theta 0.6]
    PYTHONPATH=. python benchmarks/bench_gravity.py --peer [--max-n 1e5] [--out benchmarks/results/gravity_peer.json]

``--peer``: taisph's TreeGravity (its defaults) against pytreegrav (``pip install .[bench]``; Accel,
method "tree", theta 0.5, quadrupole off, parallel Numba) in one process on identical particles (Plummer
sphere and uniform ball, N = 1e4, 1e5, 1e6 up to ``--max-n``, kernel softening h = 1.2 mean spacing,
pytreegrav's softening = support 2h, the same M4 kernel; taisph computes accelerations only, ``pot=None``,
as pytreegrav's Accel does, and is also timed with the potential): wall time of both (median and minimum of
``--repeat`` calls after a warm-up call that compiles, excluded; the two codes called alternately, the order
reversed every other round), their ratio, RMS relative force error of both over ``--targets`` random
particles against each code's own exact sum (the two exact sums agree to 1e-13), and the time of a
refit-only update against a full build.  The machine may be shared: the headline ratio is of the medians.

Prints one JSON object.  Particles: a uniform-density sphere (random positions, a solid body as taisph
simulates it), equal masses, kernel softening with h = 1.2 x the mean spacing, G = 1.  Times are the best
of ``--repeat`` calls after a warm-up call (compilation excluded; one timed call above N = 1e5),
synchronised with ``ti.sync``; ``*_cpu_s`` is the process CPU time of the same call (all threads: on a
shared machine a steadier measure of the work than wall-clock time).
Direct summation is timed up to ``--direct-max-n`` and extrapolated as N^2 beyond; at N = 1e5 it is
measured once if the extrapolation predicts less than ``--direct-budget`` seconds.  Force errors are RMS
relative errors over ``--targets`` random particles, against an exact sum over all particles for each.
"""

import argparse
import contextlib
import json
import math
import os
import sys
import time
from importlib.metadata import version

import numpy as np

try:
    import pytreegrav  # optional (the `bench` extra): only --peer needs it
except ImportError:
    pytreegrav = None

with contextlib.redirect_stdout(sys.stderr):      # Taichi prints its banner on stdout: keep stdout JSON
    import taichi as ti

    import taisph.runtime as runtime
    from taisph.gravity import DirectGravity, TreeGravity
    from taisph.gravity.barnes_hut import (
        GROUP_SIZE,
        INTERACTION_PRECISION,
        INTERACTION_PRECISIONS,
        LEAF_SIZE,
        LOCAL_RATIO,
        THETA,
    )
    from taisph.gravity.softening import KERNEL, pair

NS = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)


@ti.kernel
def _direct_targets(x: ti.types.ndarray(), m: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32,
                    idx: ti.types.ndarray(), acc: ti.types.ndarray(), pot: ti.types.ndarray()):
    """Exact (kernel-softened, G = 1) field at the particles idx[t] from all n particles."""
    for t in range(idx.shape[0]):
        i = idx[t]
        xi = ti.Vector([x[i, 0], x[i, 1], x[i, 2]])
        a = ti.Vector([0.0, 0.0, 0.0])
        phi = 0.0
        for j in range(n):
            if j != i:
                dx = xi - ti.Vector([x[j, 0], x[j, 1], x[j, 2]])
                f, p = pair(dx.dot(dx), h[i], h[j], 0.0, KERNEL)
                a -= m[j] * f * dx
                phi += m[j] * p
        for d in ti.static(range(3)):
            acc[t, d] = a[d]
        pot[t] = phi


def uniform_sphere(n: int, rng: np.random.Generator) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u * rng.uniform(0.0, 1.0, n)[:, None] ** (1.0 / 3.0)


def _arrays(n: int, rng: np.random.Generator, real) -> tuple:
    x = ti.ndarray(real, shape=(n, 3))
    x.from_numpy(uniform_sphere(n, rng))
    m = ti.ndarray(real, shape=(n,))
    m.fill(1.0 / n)
    h = ti.ndarray(real, shape=(n,))
    h.fill(1.2 * (4.0 * math.pi / 3.0 / n) ** (1.0 / 3.0))
    return x, m, h, ti.ndarray(real, shape=(n, 3)), ti.ndarray(real, shape=(n,))


def _timed(fn, repeat: int) -> tuple[float, float]:
    """Best wall-clock time of ``repeat`` calls, and the process CPU time (all threads) of that call."""
    best = (math.inf, math.inf)
    for _ in range(repeat):
        ti.sync()
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        ti.sync()
        best = min(best, (time.perf_counter() - t0, time.process_time() - c0))
    return best


def _errors(x, m, h, acc, pot, n: int, targets: int, rng: np.random.Generator) -> tuple[float, float]:
    idx = np.sort(rng.choice(n, size=min(targets, n), replace=False)).astype(np.int32)
    a_ref = np.zeros((len(idx), 3))
    p_ref = np.zeros(len(idx))
    _direct_targets(x, m, h, n, idx, a_ref, p_ref)
    a = acc.to_numpy()[idx]
    p = pot.to_numpy()[idx]
    ea = np.sqrt(np.mean(np.sum((a - a_ref) ** 2, axis=1) / np.sum(a_ref ** 2, axis=1)))
    ep = np.sqrt(np.mean(((p - p_ref) / p_ref) ** 2))
    return float(ea), float(ep)


def _slope(ns, ts) -> float:
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def _crossover(ns, tree_t, direct_t) -> float | None:
    """N where tree time = direct time, by log-log interpolation between the table's rows."""
    ratio = np.log(np.asarray(direct_t) / np.asarray(tree_t))
    for k in range(len(ns) - 1):
        if ratio[k] <= 0.0 < ratio[k + 1]:
            f = -ratio[k] / (ratio[k + 1] - ratio[k])
            return float(math.exp(math.log(ns[k]) + f * (math.log(ns[k + 1]) - math.log(ns[k]))))
    return None


def _measure(n: int, args, rt, rng: np.random.Generator, direct_fit, notes: list) -> dict:
    """One row of the table: tree build/walk times and errors, direct time (measured or extrapolated)."""
    x, m, h, acc, pot = _arrays(n, rng, rt.real)
    tg = TreeGravity(n, theta=args.theta, G=1.0, leaf_size=args.leaf_size, group_size=args.group_size,
                     local_ratio=args.local_ratio, interaction_precision=args.interaction_precision)
    rep = args.repeat if n <= 100_000 else 1
    if rep > 1:
        tg.compute(x, m, h, acc, pot)             # warm-up: compiles what this size needs
    else:
        tg.build(x, m, h)                         # the walk kernel is compiled already at smaller N
    t_build, c_build = _timed(lambda: tg.build(x, m, h), rep)
    t_walk, c_walk = _timed(lambda: tg.walk(acc, pot), rep)
    ea, ep = _errors(x, m, h, acc, pot, n, args.targets, rng)
    row = {"N": n, "build_s": t_build, "walk_s": t_walk, "tree_s": t_build + t_walk,
           "build_cpu_s": c_build, "walk_cpu_s": c_walk, "rms_force_err": ea, "rms_pot_err": ep}
    want_direct = n <= args.direct_max_n
    if n == 100_000 and not want_direct and direct_fit is not None:
        predicted = direct_fit[1] * (n / direct_fit[0]) ** 2
        want_direct = predicted < args.direct_budget
        if not want_direct:
            notes.append(f"direct at N=1e5 predicted {predicted:.0f} s > budget: extrapolated")
    if want_direct:
        d = DirectGravity(n, G=1.0)
        if n <= 10_000:                               # warm-up (compiles); larger N: one timed call
            d.compute(x, m, h, acc, pot)
        row["direct_s"], row["direct_cpu_s"] = _timed(lambda: d.compute(x, m, h, acc, pot),
                                                      1 if n > 10_000 else rep)
        row["direct_measured"] = True
    elif direct_fit is not None:
        row["direct_s"] = direct_fit[1] * (n / direct_fit[0]) ** 2
        row["direct_measured"] = False
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max-n", type=float, default=1e6)
    ap.add_argument("--arch", default="cpu", choices=["cpu", "gpu", "cuda", "vulkan", "metal"])
    ap.add_argument("--precision", default="f64", choices=["f64", "f32"])
    ap.add_argument("--theta", type=float, default=THETA)
    ap.add_argument("--leaf-size", type=int, default=LEAF_SIZE)
    ap.add_argument("--group-size", type=int, default=GROUP_SIZE)
    ap.add_argument("--local-ratio", type=float, default=LOCAL_RATIO,
                    help="local-expansion opening angle over theta (0: no local expansions)")
    ap.add_argument("--monopole", action="store_true", help="taisph without quadrupoles")
    ap.add_argument("--interaction-precision", default=INTERACTION_PRECISION, choices=INTERACTION_PRECISIONS,
                    help="TreeGravity's interaction_precision: the arithmetic of its walk's interactions")
    ap.add_argument("--peer", action="store_true", help="compare with pytreegrav (see the module docstring)")
    ap.add_argument("--out", default=None, help="also write the JSON to this file")
    ap.add_argument("--direct-max-n", type=float, default=3e4)
    ap.add_argument("--direct-budget", type=float, default=120.0, help="max seconds for direct at 1e5")
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="CPU threads of Taichi and Numba (default: all)")
    ap.add_argument("--min-n", type=float, default=0, help="--peer: skip the sizes below this N")
    args = ap.parse_args()
    with contextlib.redirect_stdout(sys.stderr):
        rt = runtime.init(args.arch, args.precision, threads=args.threads)
    if args.threads and pytreegrav is not None:
        import numba

        numba.set_num_threads(args.threads)
    if args.peer:
        _emit(peer(args, rt), args.out)
        return
    rng = np.random.default_rng(1)
    notes = []
    rows = []
    direct_fit = None                                  # (N0, t0) of the largest measured direct sum
    for n in (k for k in NS if k <= args.max_n):
        row = _measure(n, args, rt, rng, direct_fit, notes)
        if row.get("direct_measured"):
            direct_fit = (n, row["direct_s"])
        rows.append(row)
    big = [r for r in rows if r["N"] >= 10_000]
    out = {
        "device": rt.describe(), "theta": args.theta, "leaf_size": args.leaf_size,
        "group_size": args.group_size, "quadrupole": True,
        "ics": "uniform sphere, kernel softening h = 1.2 mean spacing", "rows": rows,
    }
    if len(big) >= 2:
        ns = [r["N"] for r in big]
        out["scaling_exponent"] = {k: _slope(ns, [r[k] for r in big])
                                   for k in ("build_s", "walk_s", "tree_s", "build_cpu_s", "walk_cpu_s")}
    with_direct = [r for r in rows if "direct_s" in r]
    if len(with_direct) >= 2:
        measured = [r for r in with_direct if r["direct_measured"]]
        if len(measured) >= 2:
            out["scaling_exponent_direct"] = {k: _slope([r["N"] for r in measured], [r[k] for r in measured])
                                              for k in ("direct_s", "direct_cpu_s")}
        out["crossover_N"] = _crossover([r["N"] for r in with_direct], [r["tree_s"] for r in with_direct],
                                        [r["direct_s"] for r in with_direct])
        if out["crossover_N"] is None:
            notes.append("no crossover inside the table (tree faster or slower at every N)")
    r5 = next((r for r in rows if r["N"] == 100_000 and "direct_s" in r), None)
    if r5 is not None:
        out["speedup_1e5"] = {"speedup": r5["direct_s"] / r5["tree_s"], "direct_measured": r5["direct_measured"],
                              "rms_force_err": r5["rms_force_err"], "rms_pot_err": r5["rms_pot_err"]}
    if any(not r.get("direct_measured", True) for r in rows):
        notes.append("direct_s with direct_measured = false is extrapolated as N^2 from the largest measured N")
    out["notes"] = notes
    _emit(out, args.out)


def _emit(out: dict, path: str | None) -> None:
    text = json.dumps(out, indent=1)
    print(text)
    if path:
        with open(path, "w") as f:
            f.write(text + "\n")


def plummer_sphere(n: int, rng: np.random.Generator, rmax: float = 20.0) -> np.ndarray:
    """Plummer (1911) sphere of scale radius 1, M(<r)/M = r^3/(r^2 + 1)^(3/2), truncated at rmax."""
    X = rng.uniform(1e-6, 1.0, n)
    r = np.minimum(1.0 / np.sqrt(X ** (-2.0 / 3.0) - 1.0), rmax)
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1)[:, None] * r[:, None]


def _median_time(fn, repeat: int, cpu: list | None = None) -> float:
    """Median wall time of ``repeat`` calls; the median process CPU time (all threads) is appended to cpu."""
    ts, cs = [], []
    for _ in range(repeat):
        ti.sync()
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        ti.sync()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    if cpu is not None:
        cpu.append(float(np.median(cs)))
    return float(np.median(ts))


def alternated_samples(fns: dict, rounds: int) -> tuple[dict, dict]:
    """Each function called once per round, the order reversed every other round (so that a slow drift of
    a shared machine loads both alike): per name the lists of wall times and of process CPU times (all
    threads) of its ``rounds`` calls, in call order."""
    ts: dict = {k: [] for k in fns}
    cs: dict = {k: [] for k in fns}
    names = list(fns)
    for r in range(rounds):
        for k in (names if r % 2 == 0 else names[::-1]):
            ti.sync()
            t0, c0 = time.perf_counter(), time.process_time()
            fns[k]()
            ti.sync()
            ts[k].append(time.perf_counter() - t0)
            cs[k].append(time.process_time() - c0)
    return ts, cs


def _alternated(fns: dict, rounds: int) -> dict:
    """:func:`alternated_samples` summarised: per name (median wall time, minimum wall time, median process
    CPU time) of its ``rounds`` calls."""
    ts, cs = alternated_samples(fns, rounds)
    return {k: (float(np.median(ts[k])), float(min(ts[k])), float(np.median(cs[k]))) for k in fns}


def tuning_particles(n: int, ics: str):
    """The particles of ``gravity_tune.py`` / ``gravity_ab.py`` (as ``--peer``'s: Plummer or uniform ball,
    equal masses, h = 1.2 mean spacings) and the exact accelerations of 500 random ones (cached in /tmp by
    N and ICs): (x, m, h, target indices, exact accelerations of the targets)."""
    rng = np.random.default_rng(1)
    x = plummer_sphere(n, rng) if ics == "plummer" else uniform_sphere(n, rng)
    m = np.full(n, 1.0 / n)
    h = np.full(n, 1.2 * (4.0 * math.pi / 3.0 / n) ** (1.0 / 3.0))
    idx = np.sort(rng.choice(n, size=min(500, n), replace=False)).astype(np.int32)
    cache = f"/tmp/gravity_tune_ref_{ics}_{n}.npy"
    if os.path.exists(cache):
        a_ref = np.load(cache)
    else:
        a_ref, p_ref = np.zeros((len(idx), 3)), np.zeros(len(idx))
        _direct_targets(x, m, h, n, idx, a_ref, p_ref)
        np.save(cache, a_ref)
    return x, m, h, idx, a_ref


def _rms_rel(a, a_ref) -> float:
    return float(np.sqrt(np.mean(np.sum((a - a_ref) ** 2, axis=1) / np.sum(a_ref ** 2, axis=1))))


def _peer_row(n: int, ics: str, args, rt) -> dict:
    """One (N, ICs) row of the pytreegrav comparison.  pytreegrav gets the particles in float64; taisph
    gets them, and returns its forces, in the runtime's precision (``--precision``)."""
    rep = args.repeat if n <= 100_000 else min(args.repeat, 2)     # two alternated rounds at 1e6
    rng = np.random.default_rng(1)
    xn = plummer_sphere(n, rng) if ics == "plummer" else uniform_sphere(n, rng)
    m = np.full(n, 1.0 / n)
    h = np.full(n, 1.2 * (4.0 * math.pi / 3.0 / n) ** (1.0 / 3.0))
    real = rt.np_real
    xt, mt, ht = xn.astype(real), m.astype(real), h.astype(real)
    acc, pot, acc_p = np.zeros((n, 3), real), np.zeros(n, real), np.zeros((n, 3), real)
    tg = TreeGravity(n, theta=args.theta, G=1.0, leaf_size=args.leaf_size, group_size=args.group_size,
                     quadrupole=not args.monopole, local_ratio=args.local_ratio,
                     interaction_precision=args.interaction_precision)
    tg.build(xt, mt, ht)
    tg.walk(acc)                                                    # warm-up (compilation), both variants
    tg.walk(acc_p, pot)
    load0 = os.getloadavg()[0]
    t_build = _median_time(lambda: tg.build(xt, mt, ht), rep)
    t_refit = _median_time(lambda: tg.update(xt, mt, ht), rep)      # unchanged positions: refits
    t_walk = _median_time(lambda: tg.walk(acc), rep)

    def ptg(k=n):
        return pytreegrav.Accel(xn[:k], m[:k], 2 * h[:k], theta=0.5, parallel=True, method="tree")

    ptg(2000)                                                       # warm-up (Numba compilation)
    # taisph as pytreegrav's Accel: accelerations only; and, timed alongside, with the potential as well
    timed = _alternated({"taisph": lambda: (tg.build(xt, mt, ht), tg.walk(acc)), "pytreegrav": ptg,
                         "taisph_pot": lambda: (tg.build(xt, mt, ht), tg.walk(acc_p, pot))}, rep)
    (t_tree, t_tree_min, c_tree), (t_ptg, t_ptg_min, c_ptg) = timed["taisph"], timed["pytreegrav"]
    t_pot, t_pot_min, c_pot = timed["taisph_pot"]
    load1 = os.getloadavg()[0]
    n_mult, n_pair = tg.interactions()
    a_ptg = ptg()
    idx = np.sort(rng.choice(n, size=min(args.targets, n), replace=False)).astype(np.int32)
    a_ref, p_ref = np.zeros((len(idx), 3)), np.zeros(len(idx))
    _direct_targets(xn, m, h, n, idx, a_ref, p_ref)
    a_ref_ptg = pytreegrav.AccelTarget(xn[idx], xn, m, 2 * h[idx], 2 * h, method="bruteforce")
    return {
        "N": n, "ics": ics, "repeats": rep,
        "taisph_s": t_tree, "taisph_min_s": t_tree_min, "taisph_build_s": t_build, "taisph_refit_s": t_refit,
        "taisph_walk_s": t_walk, "taisph_rms_force_err": _rms_rel(acc[idx], a_ref),
        "pytreegrav_s": t_ptg, "pytreegrav_min_s": t_ptg_min,
        "pytreegrav_rms_force_err": _rms_rel(a_ptg[idx], a_ref_ptg),
        "speed_ratio": t_ptg / t_tree, "speed_ratio_of_minima": t_ptg_min / t_tree_min,
        "exact_sums_agree": _rms_rel(a_ref_ptg, a_ref),
        "taisph_cpu_s": c_tree, "pytreegrav_cpu_s": c_ptg, "cpu_ratio": c_ptg / c_tree,
        "taisph_with_potential_s": t_pot, "taisph_with_potential_min_s": t_pot_min,
        "taisph_with_potential_cpu_s": c_pot, "speed_ratio_with_potential": t_ptg / t_pot,
        "with_potential_acc_max_rel_diff": float(np.abs(acc_p - acc).max() / np.abs(acc).max()),
        "taisph_multipoles_per_particle": n_mult / n, "taisph_pairs_per_particle": n_pair / n,
        "taisph_local_terms_per_particle": tg.local_interactions() / n,
        "taisph_kernel_pairs_per_particle": tg.softened_pairs() / n,
        "load_average_1min": [load0, load1],
    }


def peer(args, rt) -> dict:
    """taisph TreeGravity (defaults) against pytreegrav at theta = 0.5 on identical particles."""
    if pytreegrav is None:
        raise SystemExit("--peer needs pytreegrav: pip install '.[bench]'")
    rows = []
    load_start = os.getloadavg()[0]
    for n in (k for k in (10_000, 100_000, 1_000_000) if args.min_n <= k <= args.max_n):
        for ics in ("plummer", "uniform"):
            rows.append(_peer_row(n, ics, args, rt))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return {
        "device": rt.describe(), "precision": args.precision, "interaction_precision": args.interaction_precision,
        "peer": f"pytreegrav {version('pytreegrav')}, theta 0.5, method tree, monopole, parallel (Numba threads)",
        "taisph": {"theta": args.theta, "group_size": args.group_size, "leaf_size": args.leaf_size,
                   "quadrupole": not args.monopole, "local_ratio": args.local_ratio},
        "ics": "Plummer sphere (a = 1, r < 20) and uniform ball (R = 1), equal masses, kernel softening "
               "h = 1.2 (4 pi / 3 N)^(1/3)",
        "timing": f"wall clock, median (and minimum) of {args.repeat} calls (2 above N = 1e5) after a warm-up "
                  "call, the two codes called alternately (the order reversed every other round); shared machine",
        "speed_ratio": "pytreegrav_s / taisph_s (> 1: taisph faster); taisph_s = build + walk, accelerations "
                       "only (pot=None), as pytreegrav's Accel returns; cpu_ratio the same for the process CPU "
                       "time of the calls (all threads; steadier on a loaded machine); *_with_potential: "
                       "taisph's build + walk with the potential as well, timed in the same rounds",
        "threads": args.threads or os.cpu_count(), "load_average_1min_start_end": [load_start, os.getloadavg()[0]],
        "rows": rows,
    }



if __name__ == "__main__":
    main()
