"""What a Newtonian tree walk plus a short-range kernel correction would cost, beside the kernel walk.

    PYTHONPATH=. python benchmarks/gravity_hybrid_bound.py [N] [ICS] [THETAS]      (1e5 uniform 0.6,0.8,1.0)

The kernel-softened force can be split as a_i = a_i^Newton + sum_j m_j [phi'_K(r_ij)/r_ij - 1/r_ij^3] r_ij,
the second sum over the pairs within the support r_ij < h_i + h_j only (cubic spline, support 2 h_ij).  A
solver could then walk the tree as for point masses (no softening test on the bucket's support-inflated box,
no kernel pairs, no kernel/Newtonian split of the pair list) and add the correction from a neighbour list.
This script measures both halves on the particles of ``bench_gravity.py --peer`` (equal masses,
h = 1.2 mean spacings), 1 thread (THREADS), process CPU time, configurations alternated REP times
(default 7, the first round dropped):

- per opening angle: TreeGravity's default kernel walk (build + walk) and its RMS relative force error
  against the exact softened sum (500 targets, ``bench_gravity.tuning_particles``); the same tree walked
  for point masses (``softening="plummer"``, eps = 0), and the error of that walk plus the exact correction;
- the correction: ``taisph.sph.neighbors.NeighbourGrid.build`` (its list holds every j != i with
  r_ij < h_i + h_j, exactly the correction's pairs) on the particles as given and in the grid's cell order,
  and one Taichi loop that sums the correction over that list (``tree._pair_kernel_branchless`` minus the
  Newtonian pair, acceleration and potential).

The walk with the correction gives up the kernel-softening guarantee (every pair within the support summed
exactly as a pair): the Newtonian part of a close pair may come from a multipole.  It is a bound on what a
solver of that kind could gain, not a solver.  Prints one JSON object.
"""

import contextlib
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
with contextlib.redirect_stdout(sys.stderr):      # Taichi's banner: keep stdout JSON
    import taisph.runtime as runtime

    rt = runtime.init("cpu", "f64", threads=int(os.environ.get("THREADS", "1")))
    import bench_gravity as bg
    import taichi as ti

    from taisph.gravity import TreeGravity
    from taisph.gravity.tree import _pair_kernel_branchless
    from taisph.sph.neighbors import NeighbourGrid


@ti.kernel
def correction_kernel(x: ti.types.ndarray(), m: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32,
                      nbr: ti.types.ndarray(), nnb: ti.types.ndarray(), acc: ti.types.ndarray(),
                      pot: ti.types.ndarray()):
    """acc_i += sum_j m_j [phi'_K/r - 1/r^3] r_ij, pot_i += sum_j m_j [phi_K + 1/r] over i's list (G = 1)."""
    for i in range(n):
        ax, ay, az, phi = 0.0, 0.0, 0.0, 0.0
        for k in range(nnb[i]):
            j = nbr[i, k]
            rx = x[i, 0] - x[j, 0]
            ry = x[i, 1] - x[j, 1]
            rz = x[i, 2] - x[j, 2]
            r2 = rx * rx + ry * ry + rz * rz
            f, p = _pair_kernel_branchless(r2, 0.5 * (h[i] + h[j]), ti.f64)
            pos = r2 > 0.0
            inv = 1.0 / ti.sqrt(ti.select(pos, r2, 1.0))
            c = m[j] * (f - ti.select(pos, inv * inv * inv, 0.0))
            ax -= c * rx
            ay -= c * ry
            az -= c * rz
            phi += m[j] * (p + ti.select(pos, inv, 0.0))
        acc[i, 0] += ax
        acc[i, 1] += ay
        acc[i, 2] += az
        pot[i] += phi


def main() -> None:
    n = int(float(sys.argv[1])) if len(sys.argv) > 1 else 100_000
    ics = sys.argv[2] if len(sys.argv) > 2 else "uniform"
    thetas = [float(v) for v in (sys.argv[3] if len(sys.argv) > 3 else "0.6,0.8,1.0").split(",")]
    rep = int(os.environ.get("REP", "7"))
    x, m, h, idx, a_ref = bg.tuning_particles(n, ics)

    # the exact correction for every particle, from the list on the particles as given
    grid = NeighbourGrid(n, 3)
    grid.build(x, h, n)
    corr_a, corr_p = np.zeros((n, 3)), np.zeros(n)
    correction_kernel(x, m, h, n, grid.nbr, grid.nnb, corr_a, corr_p)
    pairs = float(grid.nnb.to_numpy()[:n].mean())
    order = grid.sorted_index.to_numpy()[:n]
    xc, mc, hc = x[order].copy(), m[order].copy(), h[order].copy()
    grid_c = NeighbourGrid(n, 3)
    grid_c.build(xc, hc, n)
    scratch_a, scratch_p = np.zeros((n, 3)), np.zeros(n)

    acc, pot = np.zeros((n, 3)), np.zeros(n)
    fns, rows = {}, {}
    for th in thetas:
        for soft in ("kernel", "newton"):
            tg = (TreeGravity(n, theta=th, G=1.0) if soft == "kernel"
                  else TreeGravity(n, theta=th, G=1.0, softening="plummer", eps=0.0))
            tg.build(x, m, h)
            tg.walk(acc, pot)                                   # warm-up (compilation, scratch)
            a = acc[idx] + (corr_a[idx] if soft == "newton" else 0.0)
            mult, pair = tg.interactions()
            rows[(th, soft)] = {"theta": th, "walk": soft, "err": bg._rms_rel(a, a_ref),
                                "multipoles_per_particle": mult / n, "pairs_per_particle": pair / n}

            def call(tg=tg):
                tg.build(x, m, h)
                tg.walk(acc, pot)
            fns[(th, soft)] = call
    fns["grid_as_given"] = lambda: grid.build(x, h, n)
    fns["grid_cell_order"] = lambda: grid_c.build(xc, hc, n)
    fns["correction_cell_order"] = lambda: correction_kernel(xc, mc, hc, n, grid_c.nbr, grid_c.nnb, scratch_a,
                                                             scratch_p)
    _, times = bg.alternated_samples(fns, rep)                 # process CPU times
    stat = {k: (float(min(v[1:] or v)), float(np.median(v[1:] or v))) for k, v in times.items()}
    g_given, g_cell, corr = stat["grid_as_given"], stat["grid_cell_order"], stat["correction_cell_order"]
    out_rows = []
    for th in thetas:
        kw, nw = rows[(th, "kernel")], rows[(th, "newton")]
        kw["cpu_min_s"], kw["cpu_median_s"] = stat[(th, "kernel")]
        nw["cpu_min_s"], nw["cpu_median_s"] = stat[(th, "newton")]
        nw["err_walk_plus_exact_correction"] = nw.pop("err")
        nw["with_list_given_min_s"] = nw["cpu_min_s"] + corr[0]
        nw["with_grid_cell_order_min_s"] = nw["cpu_min_s"] + g_cell[0] + corr[0]
        nw["with_grid_as_given_min_s"] = nw["cpu_min_s"] + g_given[0] + corr[0]
        out_rows += [kw, nw]
    out = {"N": n, "ics": ics, "threads": int(os.environ.get("THREADS", "1")), "rounds": rep,
           "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "device": rt.describe(),
           "host": platform.processor() or platform.machine(), "support_pairs_per_particle": pairs,
           "grid_build_as_given_cpu_s": g_given, "grid_build_cell_order_cpu_s": g_cell,
           "correction_cpu_s": corr, "note": "cpu_s pairs are (min, median) of the rounds after the first",
           "rows": out_rows}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
