"""Tuning run of TreeGravity: build/walk time (wall and process CPU), RMS force error, interactions.

    PYTHONPATH=. python benchmarks/gravity_tune.py N THETA GROUP LEAF [mono]

Environment: ICS (plummer,uniform), REP (timed calls, 2), THREADS (1), LR (local_ratio: local-expansion
opening angle over theta, default barnes_hut.LOCAL_RATIO; 0 = none), PTG=1 also times pytreegrav
(theta 0.5, same particles, one call).  Particles and softening as in ``bench_gravity.py --peer``; the error
is over 500 random particles against the exact sum (cached in /tmp by N and ICs).  One JSON line per run.
"""

import contextlib
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
with contextlib.redirect_stdout(sys.stderr):
    import taisph.runtime as runtime

    runtime.init("cpu", "f64", threads=int(os.environ.get("THREADS", "1")))
    import bench_gravity as bg

    from taisph.gravity import TreeGravity
    from taisph.gravity.barnes_hut import LOCAL_RATIO


def run(n: int, ics: str, theta: float, gs: int, ls: int, quad: bool, rep: int) -> None:
    xn, m, h, idx, a_ref = bg.tuning_particles(n, ics)
    acc, pot = np.zeros((n, 3)), np.zeros(n)
    lr = float(os.environ.get("LR", LOCAL_RATIO))
    tg = TreeGravity(n, theta=theta, G=1.0, leaf_size=ls, group_size=gs, quadrupole=quad, local_ratio=lr)
    tg.build(xn, m, h)
    tg.walk(acc, pot)
    cpu: list = []
    tb = bg._median_time(lambda: tg.build(xn, m, h), rep, cpu)
    tw = bg._median_time(lambda: tg.walk(acc, pot), rep, cpu)
    print(json.dumps({"ics": ics, "N": n, "theta": theta, "group": gs, "leaf": ls, "quad": quad, "lr": lr,
                      "build": round(tb, 4), "walk": round(tw, 4), "build_cpu": round(cpu[0], 4),
                      "walk_cpu": round(cpu[1], 4), "err": bg._rms_rel(acc[idx], a_ref),
                      "int_per_p": [round(v / n) for v in tg.interactions()],
                      "local_per_bucket": round(tg.local_interactions() / max(tg._nb, 1))}), flush=True)
    if os.environ.get("PTG"):
        import numba
        import pytreegrav

        numba.set_num_threads(int(os.environ.get("THREADS", "1")))
        pytreegrav.Accel(xn[:2000], m[:2000], 2 * h[:2000], theta=0.5, parallel=True, method="tree")
        c0, t0 = time.process_time(), time.perf_counter()
        a = pytreegrav.Accel(xn, m, 2 * h, theta=0.5, parallel=True, method="tree")
        c1, t1 = time.process_time() - c0, time.perf_counter() - t0
        a_ref_ptg = pytreegrav.AccelTarget(xn[idx], xn, m, 2 * h[idx], 2 * h, method="bruteforce")
        print(json.dumps({"ptg": ics, "wall": round(t1, 3), "cpu": round(c1, 3),
                          "err": bg._rms_rel(a[idx], a_ref_ptg)}), flush=True)


def main() -> None:
    n, theta, gs, ls = int(float(sys.argv[1])), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    quad = len(sys.argv) <= 5 or sys.argv[5] != "mono"
    for ics in os.environ.get("ICS", "plummer,uniform").split(","):
        run(n, ics, theta, gs, ls, quad, int(os.environ.get("REP", "2")))


if __name__ == "__main__":
    main()
