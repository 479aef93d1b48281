"""A/B timing of this checkout's TreeGravity walk against main's walk and local kernels, in one process.

    PYTHONPATH=. python benchmarks/gravity_ab_walk.py N ICS

main's ``taisph/gravity/tree.py`` (REV, default ``main``) is loaded beside this checkout's (git_module.module_at);
both walks run on the same tree (built by this checkout: the build is main's), alternated REP times (default 7,
the first dropped), 1 thread (THREADS).  PREC: the interaction_precision of both (default f64; REV's kernels
take it when REV has one, i.e. has ``tree._k``); NEWPREC: this checkout's, when it differs (then this
checkout walks a second solver built on the same particles).  NEWPOT=0: this checkout's walk without the
potential (``walk(acc)``, pot=None; its potential difference is then not reported); OLDPOT=0: REV's too, when
REV can (it has ``scatter_acc_kernel``), so that both sides do the same job.  One JSON line per
version: min and median process CPU time of a walk (walk + local + scatter kernels), RMS relative force
error (500 targets, as gravity_ab.py), the largest acceleration and potential differences against REV
relative to the largest, and whether they are bit-identical.
"""

import contextlib
import json
import os
import sys
import time

import numpy as np

REV = os.environ.get("REV", "main")
REV_OLD_LOCAL = os.environ.get("OLD_LOCAL") == "1"   # REV predates local_kernel's traceless flag
PREC = os.environ.get("PREC", "f64")
NEWPREC = os.environ.get("NEWPREC", PREC)
NEWPOT = os.environ.get("NEWPOT", "1") != "0"
OLDPOT = os.environ.get("OLDPOT", "1") != "0"
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from git_module import module_at  # noqa: E402

with contextlib.redirect_stdout(sys.stderr):
    import taisph.runtime as runtime

    runtime.init("cpu", "f64", threads=int(os.environ.get("THREADS", "1")))
    import bench_gravity as bg

    from taisph.gravity import TreeGravity, barnes_hut, tree


def _walk_old(old, s, acc, pot) -> None:
    """REV's TreeGravity.walk (its walk_kernel signature: no record scratch) on the tree arrays of s."""
    n = s._n
    dt = (s._sum_dt,) if hasattr(old, "_k") else ()       # REV has interaction_precision
    if hasattr(old, "scatter_acc_kernel"):                 # REV's walk can leave the potential out (OLDPOT=0)
        dt = (*dt, OLDPOT)
    old.walk_kernel(n, s._nsb, s._nchunk, s._mcap, s._pcap, s._xs, s._ms, s._hs, s._brow, s._bfirst, s._sbrow,
                    s._sbb, s._pend, s._qcap, s.group_size, barnes_hut.PEND_RADIUS, s._skip, s._lo_row, s._wnode,
                    s._wmom, s._mlist, s._plist, s._pidx, s._slist, s._sidx, max(int(s.sub_size), 1), s._lrow,
                    s._lnext, s._lpool, s._lcount_s, s._lcount_b, s.theta_local, s.leaf_size, s.eps ** 2, s.mode,
                    s.quadrupole, s._asort, s._stats, tree.CPU_GRAIN, *dt)
    old.local_kernel(s._nsb, s._nchunk, s._xs, s._brow, s._bfirst, s._sbrow, s._sbb, s._skip, s._wnode, s._wmom,
                     s._lrow, s._lnext, s._lcount_s, s._lcount_b, s._lcap, s.eps ** 2, s.quadrupole, s._asort,
                     tree.CPU_GRAIN, *(() if REV_OLD_LOCAL else (s.eps == 0.0,)), *dt)
    if OLDPOT or not hasattr(old, "scatter_acc_kernel"):
        old.scatter_kernel(n, s._ms, s._perm, s.G, s._asort, acc, pot, s._eblock, s._energy)
    else:
        old.scatter_acc_kernel(n, s._perm, s.G, s._asort, acc)


def main() -> None:
    n, ics = int(float(sys.argv[1])), sys.argv[2]
    old = module_at(REV, "taisph/gravity/tree.py")
    xn, m, h, idx, a_ref = bg.tuning_particles(n, ics)
    tg = TreeGravity(n, G=1.0, interaction_precision=PREC)
    tg.build(xn, m, h)
    tg.walk(np.zeros((n, 3)), np.zeros(n))           # grows the local store to the walk's need
    tg_new = tg
    if NEWPREC != PREC:
        tg_new = TreeGravity(n, G=1.0, interaction_precision=NEWPREC)
        tg_new.build(xn, m, h)
        tg_new.walk(np.zeros((n, 3)), np.zeros(n))
    runs = (REV, "new")
    times: dict = {k: [] for k in runs}
    out: dict = {}
    for _ in range(int(os.environ.get("REP", "7"))):
        for k in runs:
            acc, pot = np.zeros((n, 3)), np.zeros(n)
            c0 = time.process_time()
            if k == "new":
                tg_new.walk(acc, pot if NEWPOT else None)
            else:
                _walk_old(old, tg, acc, pot)
            times[k].append(time.process_time() - c0)
            src = tg_new if k == "new" else tg
            out[k] = (acc, pot, src.interactions(), src.softened_pairs(), src.local_interactions())
    a0, p0 = out[REV][0], out[REV][1]
    for k in runs:
        t = sorted(times[k][1:] or times[k])
        acc, pot, inter, soft, loc = out[k]
        print(json.dumps({"cfg": k, "N": n, "ics": ics, "cpu_min": round(t[0], 4), "cpu_med": round(t[len(t) // 2], 4),
                          "err": float(f"{bg._rms_rel(acc[idx], a_ref):.4g}"),
                          "maxdiff_a": float(f"{np.abs(acc - a0).max() / np.abs(a0).max():.3g}"),
                          "maxdiff_phi": (float(f"{np.abs(pot - p0).max() / np.abs(p0).max():.3g}")
                                          if NEWPOT and OLDPOT else None),
                          "identical": bool(np.array_equal(acc, a0) and (np.array_equal(pot, p0)
                                                                          or not (NEWPOT and OLDPOT))),
                          "int_per_p": [round(v / n) for v in inter], "soft_per_p": round(soft / n),
                          "local": loc, "load": os.getloadavg()[0]}), flush=True)


if __name__ == "__main__":
    main()
