"""A/B timing of this checkout's TreeGravity walk against the walk kernel of main at f657617, in one process.

    PYTHONPATH=. python benchmarks/gravity_ab_rev.py N ICS [SUB ...]

f657617's ``taisph/gravity/tree.py`` is read with ``git show`` and loaded as a second module; both walks run on
the same tree (built by this checkout: the build is unchanged since then), alternated REP times (default 5,
the first dropped), 1 thread (THREADS).  SUB: sub-group sizes of the pair-list split to compare (default the
solver's).  One JSON line per configuration: min and median process CPU time of a walk, RMS relative force
error (500 targets, as gravity_ab.py), largest force difference against f657617 relative to the largest force.
"""

import contextlib
import json
import os
import sys
import time

import numpy as np

REV = "f657617"
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from git_module import module_at  # noqa: E402

with contextlib.redirect_stdout(sys.stderr):
    import taisph.runtime as runtime

    runtime.init("cpu", "f64", threads=int(os.environ.get("THREADS", "1")))
    import bench_gravity as bg
    import taichi as ti

    from taisph.gravity import TreeGravity, barnes_hut, tree


def _walk_old(old, s, acc, pot) -> None:
    """f657617's TreeGravity.walk (its walk_kernel signature) on the tree arrays of s (its local list, which the
    solver no longer has, made here)."""
    if getattr(s, "_llist", None) is None:
        s._llist = ti.ndarray(ti.f64, shape=(tree.M_COLS, s._nchunk * s._lcap))
    old.walk_kernel(s._n, s._nsb, s._nchunk, s._mcap, s._pcap, s._xs, s._ms, s._hs, s._brow, s._bfirst, s._sbrow,
                    s._sbb, s._pend, s._qcap, s.group_size, barnes_hut.PEND_RADIUS, s._skip, s._lo_row, s._wnode,
                    s._wmom, s._mlist, s._plist, s._pidx, s._llist, s._lcap, s.theta_local, s.leaf_size,
                    s.eps ** 2, s.mode, s.quadrupole, s._asort, s._stats, tree.CPU_GRAIN)
    tree.scatter_kernel(s._n, s._ms, s._perm, s.G, s._asort, acc, pot, s._eblock, s._energy)


def main() -> None:
    n, ics = int(float(sys.argv[1])), sys.argv[2]
    old = module_at(REV, "taisph/gravity/tree.py")
    xn, m, h, idx, a_ref = bg.tuning_particles(n, ics)
    tg = TreeGravity(n, G=1.0)
    tg.build(xn, m, h)
    runs = [(REV, None)] + [(f"sub{s}", int(s)) for s in (sys.argv[3:] or [tg.sub_size])]
    times: dict = {k: [] for k, _ in runs}
    out: dict = {}
    for _ in range(int(os.environ.get("REP", "5"))):
        for k, sub in runs:
            acc, pot = np.zeros((n, 3)), np.zeros(n)
            c0 = time.process_time()
            if sub is None:
                _walk_old(old, tg, acc, pot)
            else:
                tg.sub_size = sub
                tg.walk(acc, pot)
            times[k].append(time.process_time() - c0)
            out[k] = (acc, tg.interactions(), tg.softened_pairs() if sub is not None else None)
    a0 = out[REV][0]
    for k, _ in runs:
        t = sorted(times[k][1:] or times[k])
        acc, inter, soft = out[k]
        print(json.dumps({"cfg": k, "N": n, "ics": ics, "cpu_min": round(t[0], 3), "cpu_med": round(t[len(t) // 2], 3),
                          "err": float(f"{bg._rms_rel(acc[idx], a_ref):.3g}"),
                          "maxdiff": float(f"{np.abs(acc - a0).max() / np.abs(a0).max():.3g}"),
                          "int_per_p": [round(v / n) for v in inter],
                          "soft_per_p": None if soft is None else round(soft / n)}), flush=True)


if __name__ == "__main__":
    main()
