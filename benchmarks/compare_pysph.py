"""taisph against PySPH on the colliding rubber rings, measured alternately in one run (shared machines are
noisy: alternating and taking the best of each removes most of the noise from the ratio).

    python benchmarks/compare_pysph.py [--pysph /tmp/pysph-venv/bin/pysph] [--rounds 3] [--threads 2]

PySPH (``pysph run solid_mech.rings --openmp``, its defaults: 17,592 particles, h = 1.5 dx, EPEC, 2 RHS per
step) must be installed separately (see benchmarks/pysph_baseline.md).  taisph runs scenarios/rubber_rings.toml
at spacing 0.05 (17,608 particles) with h = 1.3 dx (its default) and h = 1.5 dx (PySPH's), RK2 = 2 RHS per step.
Prints JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def pysph_once(exe: str, steps: int, threads: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        res = subprocess.run([exe, "run", "solid_mech.rings", "--openmp", "--max-steps", str(steps),
                              "--disable-output", "-d", d], capture_output=True, text=True, env=env, cwd=d)
        m = re.search(r"Run took:\s*([0-9.]+)\s*secs", res.stdout + res.stderr)
        if not m:
            raise RuntimeError("could not read PySPH's run time:\n" + res.stdout[-2000:] + res.stderr[-2000:])
        wall = float(m.group(1))
    return {"steps": steps, "wall_s": wall, "particle_steps_per_s": 17592 * steps / wall}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pysph", default="/tmp/pysph-venv/bin/pysph")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=100)
    args = ap.parse_args()

    load0 = os.getloadavg()
    with contextlib.redirect_stdout(sys.stderr):      # Taichi prints its banner on stdout: keep stdout JSON
        from taisph import runtime
        from taisph.simulation import Simulation

        rt = runtime.init("cpu", "f64", args.threads)
    sims = {f: Simulation.from_file(ROOT / "scenarios" / "rubber_rings.toml",
                                    overrides=["setup.spacing=0.05", f"sph.sml_factor={f}"]) for f in (1.3, 1.5)}
    for sim in sims.values():
        for _ in range(3):
            sim.step()
    have_pysph = Path(args.pysph).exists()
    if have_pysph:
        pysph_once(args.pysph, 5, args.threads)   # compile / warm the cache
    best: dict[str, dict] = {}
    for _ in range(args.rounds):
        for f, sim in sims.items():
            t0 = time.perf_counter()
            c0 = time.process_time()
            for _ in range(args.steps):
                sim.step()
            wall = time.perf_counter() - t0
            rec = {"n_particles": sim.n, "steps": args.steps, "wall_s": wall, "cpu_s": time.process_time() - c0,
                   "particle_steps_per_s": sim.n * args.steps / wall,
                   "mean_neighbours": float(sim.grid.nnb.to_numpy().mean())}
            key = f"taisph_h{f}dx"
            if key not in best or rec["wall_s"] < best[key]["wall_s"]:
                best[key] = rec
        if have_pysph:
            rec = pysph_once(args.pysph, args.steps, args.threads)
            if "pysph" not in best or rec["wall_s"] < best["pysph"]["wall_s"]:
                best["pysph"] = rec
    out = {"runtime": rt.describe(), "threads": args.threads, "rounds": args.rounds, "best": best,
           "date": time.strftime("%Y-%m-%d %H:%M:%S"), "load_average_start": load0,
           "load_average": os.getloadavg()}
    if "pysph" in best:
        for f in (1.3, 1.5):
            ours = best[f"taisph_h{f}dx"]["particle_steps_per_s"]
            out[f"ratio_h{f}dx"] = ours / best["pysph"]["particle_steps_per_s"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
