"""SPH engine throughput: particle-steps per second of one full integrator step (neighbour search included).

    python benchmarks/bench_sph.py [--arch cpu|gpu] [--threads N] [--max-n 1000000] [--steps 5]
        [--scheme rk2_adaptive|leapfrog] [--gravity-n N] [--out FILE]

Prints JSON: the 2D rubber rings at ~17,600 particles, a 3D basalt sphere at ~100,000 particles, and the
time per step of the 3D sphere for N = 1e4 ... max-n (to show linear scaling).  Each case runs 2 warm-up
steps (compilation) before the timed steps.  One "step" is one accepted step of the integrator: with the
default ``rk2_adaptive`` (Heun) 2 RHS evaluations, with ``--scheme leapfrog`` 1 (``rhs_evaluations`` in the
output counts them); ``--scheme`` sets ``integrator.scheme`` of both cases.

``--gravity-n N`` adds the issue-10 GPU row: the 3D basalt sphere of N particles with self-gravity (tree, the
defaults of ``[gravity]``, G = 6.674e-11), its time per step, and the time of one gravity solve (tree build +
walk, ``Simulation.gravity.compute`` on the state after the steps, median of 5 after the steps) against
the time of one RHS evaluation (``--steps`` steps over ``rhs_evaluations``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _time_steps(sim, steps: int, warmup: int = 2) -> dict:
    for _ in range(warmup):
        sim.step()
    t0 = time.perf_counter()
    c0 = time.process_time()
    rhs0 = sim.rhs_count
    for _ in range(steps):
        sim.step()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0   # all threads of the process: ≈ threads × wall on an idle machine
    return {"n_particles": sim.n, "steps": steps, "rhs_evaluations": sim.rhs_count - rhs0, "wall_s": wall,
            "s_per_step": wall / steps, "particle_steps_per_s": sim.n * steps / wall, "cpu_s": cpu,
            "cpu_s_per_step": cpu / steps}


def rings(spacing: float, steps: int, scheme: str | None = None) -> dict:
    from taisph.simulation import Simulation

    overrides = [f"setup.spacing={spacing}"] + ([f"integrator.scheme={scheme}"] if scheme else [])
    sim = Simulation.from_file(ROOT / "scenarios" / "rubber_rings.toml", overrides=overrides)
    return {"case": "rubber_rings_2d", "spacing": spacing, "scheme": sim.scenario.integrator.scheme,
            **_time_steps(sim, steps)}


def basalt_sphere(n_target: int, steps: int, scheme: str | None = None, gravity: bool = False) -> dict:
    from taisph.config import validate_scenario
    from taisph.simulation import Simulation

    radius = 1.0
    spacing = (4.0 / 3.0 * np.pi * radius**3 / n_target) ** (1.0 / 3.0)
    data = {
        "simulation": {"name": "bench", "dim": 3, "end_time": 1.0},
        "sph": {"tensorial_correction": True},
        **({"integrator": {"scheme": scheme}} if scheme else {}),
        **({"gravity": {"enabled": True, "method": "tree"}} if gravity else {}),
        "bodies": [{"material": "basalt", "shape": {"type": "sphere", "radius": radius}, "spacing": spacing,
                    "spin": [0.0, 0.0, 100.0]}],
    }
    sim = Simulation(validate_scenario(data))
    out = {"case": "basalt_sphere_3d_gravity" if gravity else "basalt_sphere_3d", "spacing": spacing,
           "scheme": sim.scenario.integrator.scheme, **_time_steps(sim, steps)}
    if gravity:
        from bench_gravity import _median_time

        st = sim.state
        out["gravity_solve_s"] = _median_time(lambda: sim.gravity.compute(st.x, st.m, st.sml, st.a_grav, st.pot), 5)
        out["s_per_rhs"] = out["wall_s"] / out["rhs_evaluations"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--precision", default="f64")
    ap.add_argument("--max-n", type=float, default=1e6)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--gravity-n", type=float, default=0,
                    help="also the 3D sphere of this many particles with self-gravity (0: not run)")
    ap.add_argument("--scheme", choices=("rk2_adaptive", "leapfrog"), default=None,
                    help="integrator.scheme of every case (default: each case's own, rk2_adaptive)")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()

    from taisph import runtime

    rt = runtime.init(args.arch, args.precision, args.threads)
    result = {
        "benchmark": "taisph SPH step throughput", "runtime": rt.describe(), "backend": rt.backend,
        "threads": rt.threads, "machine": {"cpu_count": os.cpu_count(), "processor": platform.processor(),
                                           "python": platform.python_version()},
        "date": time.strftime("%Y-%m-%d %H:%M:%S"), "load_average_start": os.getloadavg(),
        "rings": rings(0.05, args.steps, args.scheme),
        "basalt_100k": basalt_sphere(100_000, args.steps, args.scheme),
        "scaling_3d": [],
    }
    if not args.skip_scaling:
        for n in (1e4, 3e4, 1e5, 3e5, 1e6):
            if n > args.max_n:
                break
            result["scaling_3d"].append(basalt_sphere(int(n), max(2, args.steps // 2), args.scheme))
        pts = result["scaling_3d"]
        if len(pts) >= 2:
            ns = np.array([p["n_particles"] for p in pts], dtype=float)
            ts = np.array([p["s_per_step"] for p in pts])
            result["scaling_exponent"] = float(np.polyfit(np.log(ns), np.log(ts), 1)[0])
    if args.gravity_n:
        result["basalt_gravity"] = basalt_sphere(int(args.gravity_n), args.steps, args.scheme, gravity=True)
    result["load_average_end"] = os.getloadavg()
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
