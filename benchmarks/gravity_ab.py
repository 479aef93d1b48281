"""A/B timing of TreeGravity configurations in one process on the same particles (walks alternated).

    PYTHONPATH=. python benchmarks/gravity_ab.py N ICS CFG [CFG ...]

CFG = theta,local_ratio,super_size,pend_radius[,group,leaf[,sub]][:f32|:f64] (super_size and pend_radius
set barnes_hut.SUPER_SIZE and PEND_RADIUS for that solver; group and leaf default to TreeGravity's; the
suffix its interaction_precision, default f64).
ICS plummer or uniform; particles, softening and error targets as in gravity_tune.py (the exact sums
cached in /tmp).  Environment: REP (walks per config, 3; the first is dropped as a warm-up when REP > 1),
THREADS (1).  One JSON line per config: minimum and median process CPU time of a walk, RMS relative force
error, interactions per particle, local terms per bucket, number of super-buckets, and the largest
acceleration difference against the first config relative to the largest acceleration.  Alternating the
configs makes their ratio robust on a loaded machine.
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

    from taisph.gravity import TreeGravity, barnes_hut


def main() -> None:
    n, ics, cfgs = int(float(sys.argv[1])), sys.argv[2], sys.argv[3:]
    xn, m, h, idx, a_ref = bg.tuning_particles(n, ics)
    runs = []
    for c in cfgs:
        nums, _, prec = c.partition(":")
        v = [float(t) for t in nums.split(",")]
        gs = int(v[4]) if len(v) > 4 else barnes_hut.GROUP_SIZE
        ls = int(v[5]) if len(v) > 5 else barnes_hut.LEAF_SIZE
        barnes_hut.SUPER_SIZE = int(v[2])
        tg = TreeGravity(n, theta=v[0], G=1.0, local_ratio=v[1], group_size=gs, leaf_size=ls,
                         interaction_precision=prec or barnes_hut.INTERACTION_PRECISION)
        if len(v) > 6:
            tg.sub_size = int(v[6])
        tg.build(xn, m, h)
        runs.append((c, tg, v[3], [], np.zeros((n, 3)), np.zeros(n)))
    for _ in range(int(os.environ.get("REP", "3"))):
        for _c, tg, pend, times, acc, pot in runs:
            barnes_hut.PEND_RADIUS = pend
            c0 = time.process_time()
            tg.walk(acc, pot)
            times.append(time.process_time() - c0)
    a0 = runs[0][4]
    for c, tg, _pend, times, acc, _pot in runs:
        cpu = sorted(times[1:] or times)
        print(json.dumps({"cfg": c, "N": n, "ics": ics, "cpu_min": round(cpu[0], 3),
                          "cpu_med": round(cpu[len(cpu) // 2], 3), "err": float(f"{bg._rms_rel(acc[idx], a_ref):.3g}"),
                          "int_per_p": [round(k / n) for k in tg.interactions()],
                          "soft_per_p": round(tg.softened_pairs() / n),
                          "local_per_bucket": round(tg.local_interactions() / max(tg._nb, 1)), "nsb": tg._nsb,
                          "maxdiff_a": float(f"{np.abs(acc - a0).max() / np.abs(a0).max():.3g}")}),
              flush=True)


if __name__ == "__main__":
    main()
