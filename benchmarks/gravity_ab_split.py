"""The tree walk with its M2L in a kernel of its own (``tree.walk_kernel`` + ``tree.local_kernel``) against
main's single walk kernel at REV (default 83f39ad, the last with the M2L inlined), in one process.

    PYTHONPATH=. python benchmarks/gravity_ab_split.py N ICS          # walk time and forces, alternated
    PYTHONPATH=. python benchmarks/gravity_ab_split.py --compile old|new  # compile time, offline cache off

REV's ``taisph/gravity/tree.py`` is read with ``git show`` and loaded as a second module; both walks run on the
same tree (the build is unchanged), alternated REP times (default 7, the first dropped), 1 thread (THREADS).
One JSON line: min and median process CPU time of each walk, RMS relative force error (500 targets, as
gravity_ab.py), largest difference of the accelerations and potentials relative to the largest of REV's,
whether they are bit-identical, the split walk's local_kernel time.  FASTMATH=0 compiles both without Taichi's
fast math (then the two agree bit for bit).  ``--compile``: one walk variant in a fresh process with
``offline_cache=False`` (CACHE=1: on), a 4,000-particle Plummer sphere; compile time = CPU time of the first
walk minus that of the second.
"""

import contextlib
import json
import os
import sys
import time

import numpy as np

REV = os.environ.get("REV", "83f39ad")
COMPILE = sys.argv[1] == "--compile"
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from git_module import module_at  # noqa: E402

with contextlib.redirect_stdout(sys.stderr):
    import taisph.runtime as runtime

    runtime.init("cpu", "f64", threads=int(os.environ.get("THREADS", "1")),
                 offline_cache=not COMPILE or os.environ.get("CACHE") == "1")
    import bench_gravity as bg
    import taichi as ti

    if os.environ.get("FASTMATH") == "0":
        ti.lang.impl.current_cfg().fast_math = False
    from taisph.gravity import TreeGravity, barnes_hut, tree


def _walk_old(old, s, llist, acc, pot) -> None:
    """REV's TreeGravity.walk (its walk_kernel signature, its local list llist) on the tree arrays of s."""
    old.walk_kernel(s._n, s._nsb, s._nchunk, s._mcap, s._pcap, s._xs, s._ms, s._hs, s._brow, s._bfirst, s._sbrow,
                    s._sbb, s._pend, s._qcap, s.group_size, barnes_hut.PEND_RADIUS, s._skip, s._lo_row, s._wnode,
                    s._wmom, s._mlist, s._plist, s._pidx, s._slist, s._sidx, max(int(s.sub_size), 1), llist,
                    s._lcap, s.theta_local, s.leaf_size, s.eps ** 2, s.mode, s.quadrupole, s._asort, s._stats,
                    tree.CPU_GRAIN)
    tree.scatter_kernel(s._n, s._ms, s._perm, s.G, s._asort, acc, pot, s._eblock, s._energy)


def _timed(name: str, log: dict) -> None:
    """Wrap tree.<name> so that the CPU time of each call is appended to log[name]."""
    kernel = getattr(tree, name)

    def wrapped(*args):
        c0 = time.process_time()
        kernel(*args)
        log.setdefault(name, []).append(time.process_time() - c0)
    setattr(tree, name, wrapped)


def compile_time(which: str) -> None:
    n = 4000
    x = bg.plummer_sphere(n, np.random.default_rng(1))
    tg = TreeGravity(n, G=1.0)
    tg.build(x, np.full(n, 1.0 / n), np.full(n, 0.01))
    acc, pot = np.zeros((n, 3)), np.zeros(n)
    tree.scatter_kernel(tg._n, tg._ms, tg._perm, tg.G, tg._asort, acc, pot, tg._eblock, tg._energy)  # compiled
    parts: dict = {}
    if which == "old":
        old = module_at(REV, "taisph/gravity/tree.py", stable=True)
        llist = ti.ndarray(ti.f64, shape=(tree.M_COLS, tg._nchunk * tg._lcap))

        def walk():
            _walk_old(old, tg, llist, acc, pot)
    else:
        for name in ("walk_kernel", "local_kernel"):
            _timed(name, parts)

        def walk():
            tg.walk(acc, pot)
    t = []
    for _ in range(2):
        c0 = time.process_time()
        walk()
        t.append(time.process_time() - c0)
    out = {"walk": which, "rev": REV if which == "old" else "this checkout", "compile_cpu": round(t[0] - t[1], 2),
           "offline_cache": os.environ.get("CACHE") == "1", "load": os.getloadavg()[0]}
    if parts:
        out["kernels"] = {k: round(v[0] - v[1], 2) for k, v in parts.items()}
    print(json.dumps(out))


def main() -> None:
    n, ics = int(float(sys.argv[1])), sys.argv[2]
    old = module_at(REV, "taisph/gravity/tree.py", stable=True)
    log: dict = {}
    _timed("local_kernel", log)
    xn, m, h, idx, a_ref = bg.tuning_particles(n, ics)
    tg = TreeGravity(n, G=1.0)
    tg.build(xn, m, h)
    llist = ti.ndarray(ti.f64, shape=(tree.M_COLS, tg._nchunk * tg._lcap))
    times: dict = {REV: [], "split": []}
    out: dict = {}
    for _ in range(int(os.environ.get("REP", "7"))):
        for k in times:
            acc, pot = np.zeros((n, 3)), np.zeros(n)
            c0 = time.process_time()
            if k == REV:
                _walk_old(old, tg, llist, acc, pot)
            else:
                tg.walk(acc, pot)
            times[k].append(time.process_time() - c0)
            out[k] = (acc, pot, tg._stats.to_numpy()[:tg._nchunk].sum(0))
    (a0, p0, s0), (a1, p1, s1) = out[REV], out["split"]
    res: dict = {"N": n, "ics": ics, "load": os.getloadavg()[0]}
    for k, t in times.items():
        t = sorted(t[1:] or t)
        res[k] = {"cpu_min": round(t[0], 4), "cpu_med": round(t[len(t) // 2], 4),
                  "err": float(f"{bg._rms_rel(out[k][0][idx], a_ref):.4g}")}
    res.update({"acc_maxdiff": float(f"{np.abs(a1 - a0).max() / np.abs(a0).max():.3g}"),
                "pot_maxdiff": float(f"{np.abs(p1 - p0).max() / np.abs(p0).max():.3g}"),
                "bit_identical": bool(np.array_equal(a0, a1) and np.array_equal(p0, p1)),
                "same_interactions": bool(np.array_equal(s0, s1)),
                "local_kernel_cpu_min": round(min(log["local_kernel"][1:] or log["local_kernel"]), 4)})
    print(json.dumps(res))


if __name__ == "__main__":
    if COMPILE:
        compile_time(sys.argv[2])
    else:
        main()
