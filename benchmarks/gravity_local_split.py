"""Where a walk's local-expansion (M2L) terms go: the super-bucket's and the buckets' own, per super size.

    PYTHONPATH=. python benchmarks/gravity_local_split.py N ICS SUPER [SUPER ...]

On the particles of ``bench_gravity.py --peer`` (ICS plummer or uniform), TreeGravity at its defaults with
barnes_hut.SUPER_SIZE set to each SUPER: the number of super-buckets and buckets, M2L terms per
super-bucket and per bucket (the super-bucket's shared by its buckets, counted per bucket too) and the RMS
force error.  A middle walk level between super-bucket and bucket pays only if the buckets' own terms fall
as the super-bucket shrinks toward them.
"""

import contextlib
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
with contextlib.redirect_stdout(sys.stderr):
    import taisph.runtime as runtime

    runtime.init("cpu", "f64", threads=1)
    import bench_gravity as bg

    from taisph.gravity import TreeGravity, barnes_hut


def main() -> None:
    n, ics = int(float(sys.argv[1])), sys.argv[2]
    xn, m, h, idx, a_ref = bg.tuning_particles(n, ics)
    for size in (int(s) for s in sys.argv[3:]):
        barnes_hut.SUPER_SIZE = size
        tg = TreeGravity(n, G=1.0)
        tg.build(xn, m, h)
        acc = np.zeros((n, 3))
        tg.walk(acc)
        ls = tg._lcount_s.to_numpy()[:tg._nsb]
        lb = tg._lcount_b.to_numpy()[:tg._nb]
        print(f"super {size}: {tg._nsb} super-buckets, {tg._nb} buckets; M2L terms per super-bucket "
              f"{ls.mean():.1f} ({ls.sum() / tg._nb:.1f} per bucket), per bucket {lb.mean():.1f}, total per "
              f"bucket {(ls.sum() + lb.sum()) / tg._nb:.1f}; RMS error {bg._rms_rel(acc[idx], a_ref):.3g}",
              flush=True)


if __name__ == "__main__":
    main()
