"""A/B timing of TreeGravity's group and leaf sizes, alternated in one process (build + walk per call).

    PYTHONPATH=. python benchmarks/gravity_ab_groups.py N ICS G/L [G/L ...]
    PYTHONPATH=. python benchmarks/gravity_ab_groups.py SNAPSHOT.h5 G/L [G/L ...]

N and ICS (plummer, uniform) give the particles of ``bench_gravity.py --peer`` (G = 1, h = 1.2 mean
spacings) and the RMS relative force error over their 500 cached targets; a taisph snapshot (x, m, sml;
SI units, G = 6.674e-11) gives a run's own particles, and the largest acceleration difference against the
first setting instead.  Each setting (G/L: group size, leaf size; theta 0.6) has its own TreeGravity; every
round calls each once, the order reversed every other round.  REP rounds (default 11), THREADS threads
(default 1); process CPU time.  One JSON line per setting: min and median, error or difference,
multipoles and pairs per particle.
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


def main() -> None:
    args = sys.argv[1:]
    if args[0].endswith(".h5"):
        import h5py

        with h5py.File(args[0]) as f:
            x, m, h = np.ascontiguousarray(f["x"][...]), f["m"][...], f["sml"][...]
        G, idx, a_ref, label, cfg_args = 6.674e-11, None, None, os.path.basename(args[0]), args[1:]
    else:
        n, ics = int(float(args[0])), args[1]
        x, m, h, idx, a_ref = bg.tuning_particles(n, ics)
        G, label, cfg_args = 1.0, f"{ics} {n}", args[2:]
    n = len(m)
    cfgs = [tuple(int(v) for v in c.split("/")) for c in cfg_args]
    solvers = {}
    for g, leaf in cfgs:
        tg = TreeGravity(n, G=G, group_size=g, leaf_size=leaf)
        acc, pot = np.zeros((n, 3)), np.zeros(n)
        tg.build(x, m, h)
        tg.walk(acc, pot)                                   # compiles
        solvers[(g, leaf)] = (tg, acc, pot)
    times: dict = {c: [] for c in cfgs}
    for r in range(int(os.environ.get("REP", "11"))):
        for c in (cfgs if r % 2 == 0 else cfgs[::-1]):
            tg, acc, pot = solvers[c]
            c0 = time.process_time()
            tg.build(x, m, h)
            tg.walk(acc, pot)
            times[c].append(time.process_time() - c0)
    a0 = solvers[cfgs[0]][1]
    for c in cfgs:
        tg, acc, _ = solvers[c]
        t = sorted(times[c])
        row = {"particles": label, "group/leaf": f"{c[0]}/{c[1]}", "cpu_min": round(t[0], 4),
               "cpu_med": round(t[len(t) // 2], 4), "int_per_p": [round(v / n) for v in tg.interactions()]}
        if a_ref is not None:
            row["err"] = float(f"{bg._rms_rel(acc[idx], a_ref):.4g}")
        else:
            row["maxdiff_a_vs_first"] = float(f"{np.abs(acc - a0).max() / np.abs(a0).max():.3g}")
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
