"""taisph's TreeGravity against pytreegrav at equal accuracy: time against RMS force error, opening angles swept.

    PYTHONPATH=. python benchmarks/gravity_pareto.py [--n 1e5] [--ics plummer,uniform] [--threads 2]
        [--taisph-theta 0.4,0.5,0.6,0.7,0.8,1.0] [--pytreegrav-theta 0.3,0.4,0.5,0.6,0.7] [--rounds 5]
        [--out FILE]

A taisph entry THETA/GROUP/LEAF (e.g. ``0.8/32/4``) also sets the group and leaf sizes of that configuration.

``bench_gravity.py --peer`` compares the two codes at one setting each: taisph's defaults against pytreegrav
at theta = 0.5.  That ratio depends on where each code's default sits on its own accuracy curve.  This
script measures the curves instead.  Both codes run a sweep of opening angles on the same particles as
``--peer`` (Plummer sphere and uniform ball, equal masses, kernel softening h = 1.2 mean spacings, pytreegrav
given the support 2h; the particles and the exact accelerations of 500 targets from
``bench_gravity.tuning_particles``).  Every configuration of both codes is called once per round, the order
reversed every other round (``bench_gravity._alternated``), after a warm-up call each.  taisph's time is
build + walk of the accelerations only (``walk(acc)``, no potential: what pytreegrav's ``Accel`` returns, as
in ``--peer`` since the seventeenth session; the fourteenth session's curves included the potential), its
other settings the defaults (theta_L = min(local_ratio x theta, THETA_L_MAX)); pytreegrav's
is ``Accel(method="tree", parallel=True)``, monopole.

The comparison at equal accuracy: T_code(e) is the median time of the fastest configuration of that code
whose RMS relative force error is at most e (the code's Pareto front, a step function: no interpolation, so
no configuration is credited with an accuracy it was not measured at).  For every measured error e of
either code, ``ratio_at_equal_error`` gives T_pytreegrav(e) / T_taisph(e), where both are defined.  The
row at pytreegrav's theta = 0.5 error is the issue's target read at equal accuracy: the fastest taisph
configuration at least as accurate as pytreegrav's default.

Prints one JSON object (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import sys
import time
from importlib.metadata import version

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
with contextlib.redirect_stdout(sys.stderr):      # Taichi prints its banner on stdout: keep stdout JSON
    import taisph.runtime as runtime


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def _taisph_config(spec: str) -> tuple[float, int, int]:
    """THETA or THETA/GROUP/LEAF -> (theta, group size, leaf size); the defaults where not given."""
    from taisph.gravity.barnes_hut import GROUP_SIZE, LEAF_SIZE

    parts = spec.split("/")
    if len(parts) == 1:
        return float(parts[0]), GROUP_SIZE, LEAF_SIZE
    if len(parts) == 3:
        return float(parts[0]), int(parts[1]), int(parts[2])
    raise ValueError(f"{spec!r} is neither THETA nor THETA/GROUP/LEAF")


def front(points: list[dict], err: float) -> dict | None:
    """The fastest of ``points`` (dicts with "err" and "s") whose error is at most ``err``; None if none is."""
    ok = [p for p in points if p["err"] <= err]
    return min(ok, key=lambda p: p["s"]) if ok else None


def equal_error_rows(taisph: list[dict], ptg: list[dict]) -> list[dict]:
    """For every measured error e of either code: the two Pareto fronts' configurations at e and the ratio
    T_pytreegrav(e) / T_taisph(e) (absent where one code has no configuration that accurate)."""
    rows = []
    for e in sorted({p["err"] for p in taisph + ptg}):
        a, b = front(taisph, e), front(ptg, e)
        row: dict = {"err": e}
        if a is not None:
            row["taisph_theta"], row["taisph_s"], row["taisph_err"] = a["theta"], a["s"], a["err"]
            row["taisph_group"], row["taisph_leaf"] = a["group"], a["leaf"]
        if b is not None:
            row["pytreegrav_theta"], row["pytreegrav_s"], row["pytreegrav_err"] = b["theta"], b["s"], b["err"]
        if a is not None and b is not None:
            row["ratio"] = b["s"] / a["s"]
        rows.append(row)
    return rows


def sweep(n: int, ics: str, t_thetas: list[str], p_thetas: list[float], rounds: int) -> dict:
    import bench_gravity as bg
    import pytreegrav

    from taisph.gravity import TreeGravity

    x, m, h, idx, a_ref = bg.tuning_particles(n, ics)
    fns, errs = {}, {}
    for spec in t_thetas:
        th, gs, ls = _taisph_config(spec)
        tg = TreeGravity(n, theta=th, G=1.0, group_size=gs, leaf_size=ls)
        acc = np.zeros((n, 3))

        def call(tg=tg, acc=acc):
            tg.build(x, m, h)
            tg.walk(acc)                                        # accelerations only, as pytreegrav's Accel
        call()                                                  # warm-up (compilation)
        errs[("taisph", spec)] = bg._rms_rel(acc[idx], a_ref)
        fns[("taisph", spec)] = call
    pytreegrav.Accel(x[:2000], m[:2000], 2 * h[:2000], theta=0.5, parallel=True, method="tree")   # Numba
    for th in p_thetas:
        def pcall(th=th):
            return pytreegrav.Accel(x, m, 2 * h, theta=th, parallel=True, method="tree")
        errs[("pytreegrav", th)] = bg._rms_rel(pcall()[idx], a_ref)
        fns[("pytreegrav", th)] = pcall
    load0 = os.getloadavg()[0]
    t0 = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    timed = bg._alternated(fns, rounds)
    pts = {"taisph": [], "pytreegrav": []}
    for (code, th), (med, mn, cpu) in timed.items():
        pt = {"theta": th, "s": med, "min_s": mn, "cpu_s": cpu, "err": errs[(code, th)]}
        if code == "taisph":
            pt["theta"], pt["group"], pt["leaf"] = _taisph_config(th)
        pts[code].append(pt)
    out = {"N": n, "ics": ics, "rounds": rounds, "started": t0, "load_average_1min": [load0, os.getloadavg()[0]],
           "taisph": pts["taisph"], "pytreegrav": pts["pytreegrav"],
           "ratio_at_equal_error": equal_error_rows(pts["taisph"], pts["pytreegrav"])}
    if ("pytreegrav", 0.5) in errs:
        e = errs[("pytreegrav", 0.5)]
        a = front(pts["taisph"], e)
        out["at_pytreegrav_theta_0.5"] = {"err": e, "pytreegrav_s": timed[("pytreegrav", 0.5)][0],
                                          "taisph": a, "ratio": timed[("pytreegrav", 0.5)][0] / a["s"] if a else None}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=float, default=1e5)
    ap.add_argument("--ics", default="plummer,uniform")
    ap.add_argument("--taisph-theta", default="0.4,0.5,0.6,0.7,0.8,1.0")
    ap.add_argument("--pytreegrav-theta", default="0.3,0.4,0.5,0.6,0.7")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2, help="CPU threads of Taichi and Numba")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    specs = [v.strip() for v in args.taisph_theta.split(",") if v.strip()]
    try:
        for spec in specs:
            _taisph_config(spec)
        p_thetas = _floats(args.pytreegrav_theta)
    except ValueError as err:
        ap.error(f"--taisph-theta / --pytreegrav-theta: {err}")      # one line, exit 2
    with contextlib.redirect_stdout(sys.stderr):
        rt = runtime.init("cpu", "f64", threads=args.threads)
    import numba

    numba.set_num_threads(args.threads)
    rows = [sweep(int(args.n), ics, specs, p_thetas, args.rounds)
            for ics in args.ics.split(",")]
    out = {"device": rt.describe(), "host": platform.processor() or platform.machine(), "threads": args.threads,
           "peer": f"pytreegrav {version('pytreegrav')}, method tree, monopole, parallel (Numba threads)",
           "taisph": "TreeGravity defaults except theta (and group/leaf where given); time = build + walk, "
                     "accelerations only",
           "ratio": "T_pytreegrav(e) / T_taisph(e), T the median time of the fastest configuration with RMS "
                    "relative force error <= e", "rows": rows}
    import bench_gravity as bg

    bg._emit(out, args.out)


if __name__ == "__main__":
    main()
