"""Collisions as the loop runs them: ``resolve_sph`` in the worker or in a fresh child process, per collision
its outcome and cost.

    python benchmarks/bench_loop_collision.py [--settings '{"scheme": "rk2_adaptive"}'] [--threads 1]
        [--cases ceres45_1.3,embryo40_1.3] [--isolation worker,process] [--out FILE]

Four collisions of the kinds ``taisph evolve`` meets (1000 particles each, the loop's defaults): a
Ceres-mass target (10 % water, 25 % iron) and a 3e20 kg projectile (30 % water) at 45° / 1.3 v_esc and
30° / 2 v_esc, an equal-composition pair head-on at 3 v_esc, and a 3.7e23 + 1.85e23 kg embryo pair (30 %
iron, 10 % and 1e-5 water) at 40° / 1.3 v_esc, each into a fresh folder, in the ways ``taisph evolve
--sph-isolation`` runs them (:mod:`taisph.evolve.sph_task`): ``process``, each collision its own Python
process (start-up, set-up and compilation included); ``worker``, all of them one after the other in this
process, as one Dask worker runs them (the first pays the compilation).  ``--isolation worker,process``
runs both, the worker series first.  The JSON gives per way and case the regime, the largest and second
remnant and the debris as fractions of the pair's mass, the water in the largest remnant as a fraction of
all water, the energy error, the steps, the wall, CPU (this process and its children) and SPH time, and
whether the two ways gave the same remnants to the last bit.  To compare with another version, run it
from inside a checkout of that version (the child, started with ``python -m``, imports taisph from the
current folder before ``PYTHONPATH``): ``git archive REV | tar -x -C /tmp/old && cd /tmp/old &&
PYTHONPATH=. python /path/to/this/bench_loop_collision.py``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import tempfile
import time

import numpy as np

from taisph import runtime
from taisph.evolve.sph_task import resolve_sph_in_process
from taisph.parallel.sph_collision import G_SI

ROT = np.array([[0.0, -0.6, 0.8], [0.0, 0.8, 0.6], [-1.0, 0.0, 0.0]])   # some heliocentric orientation
# name: (M_t, M_p, R_t, R_p (N-body radii), water_t, water_p, core_t, core_p, angle (deg), v / v_esc)
CASES = {
    "ceres45_1.3": (9.5e20, 3.0e20, 500e3, 350e3, 0.1, 0.3, 0.25, 0.0, 45.0, 1.3),
    "ceres30_2.0": (9.5e20, 3.0e20, 500e3, 350e3, 0.1, 0.3, 0.25, 0.0, 30.0, 2.0),
    "ceres0_3.0": (9.5e20, 4.75e20, 500e3, 400e3, 0.3, 0.3, 0.1, 0.1, 0.0, 3.0),
    "embryo40_1.3": (3.7e23, 1.85e23, 2.9e6, 2.3e6, 0.1, 1e-5, 0.3, 0.3, 40.0, 1.3),
}


def collision(name: str) -> dict:
    """The collision dict the loop hands to ``resolve_sph``: contact at R_t + R_p, heliocentric axes ROT."""
    mt, mp, rt, rp, wt, wp, ct, cp, angle, v_rel = CASES[name]
    v_esc = math.sqrt(2.0 * G_SI * (mt + mp) / (rt + rp))
    th = math.radians(angle)
    d = ROT @ ((rt + rp) * np.array([math.cos(th), math.sin(th), 0.0]))
    u = ROT @ np.array([-v_rel * v_esc, 0.0, 0.0])
    m = mt + mp
    x0, v0 = np.array([1.5e11, 2.0e10, 1.0e9]), np.array([-3.0e3, 2.9e4, 1.0e2])

    def body(label, mass, r, wf, cf, x, v):
        return {"name": label, "mass": mass, "radius": r, "water_fraction": wf, "core_fraction": cf,
                "x": list(x0 + x), "v": list(v0 + v)}

    return {"id": name, "time_yr": 1.0, "v_imp": v_rel * v_esc, "angle_deg": angle, "v_esc": v_esc,
            "target": body("T", mt, rt, wt, ct, -(mp / m) * d, -(mp / m) * u),
            "projectile": body("P", mp, rp, wp, cp, (mt / m) * d, (mt / m) * u)}


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (a shared machine's load does not enter)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_case(name: str, settings: dict, threads: int, isolation: str = "process") -> dict:
    mt, mp, *_ = CASES[name]
    wt, wp = CASES[name][4], CASES[name][5]
    folder = tempfile.mkdtemp(prefix=f"taisph-loop-{name}-")
    try:
        t0, c0 = time.perf_counter(), _cpu_s()
        task = resolve_sph_in_process
        if isolation == "worker":   # imported here: a version from before it can still run the process way
            from taisph.evolve.sph_task import resolve_sph_in_worker as task
        out = task(collision(name), folder, settings, "cpu", threads)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    mass, water = mt + mp, mt * wt + mp * wp
    rem = out["remnants"]
    return {"regime": out["regime"], "wall_s": wall, "cpu_s": cpu, "sph_wall_s": out["sph_wall_s"],
            "steps": out["steps"],
            "particles": out["particles"], "largest": rem[0]["mass"] / mass if rem else 0.0,
            "second": rem[1]["mass"] / mass if len(rem) > 1 else 0.0,
            "water_in_largest": rem[0]["water_mass"] / water if rem else 0.0, "debris": out["debris_mass"] / mass,
            "remnants": len(rem), "energy_error": out["energy_error"],
            "remnant_masses": [r["mass"] for r in rem], "remnant_water": [r["water_mass"] for r in rem]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="{}", help="resolve_sph settings as JSON (default: its defaults)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--isolation", default="process", help="worker, process or worker,process")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    settings = json.loads(args.settings)
    ways = args.isolation.split(",")
    result = {"settings": settings, "threads": args.threads, "load_average_start": os.getloadavg(), "ways": {}}
    t0 = time.perf_counter()
    if "worker" in ways:
        runtime.init(arch="cpu", precision="f64", threads=args.threads)
        result["worker_init_s"] = time.perf_counter() - t0   # Python imports before it are not counted
    for way in ways:
        result["ways"][way] = {name: run_case(name, settings, args.threads, way) for name in args.cases.split(",")}
    if len(ways) == 2:
        a, b = (result["ways"][w] for w in ways)
        result["same_remnants"] = {n: (a[n]["remnant_masses"], a[n]["remnant_water"])
                                   == (b[n]["remnant_masses"], b[n]["remnant_water"]) for n in a}
        for key in ("wall_s", "cpu_s"):
            result[f"total_{key}"] = {w: sum(c[key] for c in result["ways"][w].values()) for w in ways}
    result["load_average_end"] = os.getloadavg()
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
