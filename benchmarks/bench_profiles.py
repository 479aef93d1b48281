"""Benchmark of the layered hydrostatic profiles of the loop's collision bodies: the current solver against an
older one.

    PYTHONPATH=. python benchmarks/bench_profiles.py [--old-ref 83f39ad] [--cases embryo40_1.3,ceres45_1.3]
        [--repeat 5] [--out FILE]

The bodies are those ``resolve_sph`` builds for the collisions of ``benchmarks/bench_loop_collision.py``
(its layers from :func:`taisph.parallel.sph_collision.collision_scenario`: materials and mass fractions,
u = 0, p_surface = 0): per case the target and the projectile, ``layered_hydrostatic_profile`` of each.  The
older ``taisph/setup/profiles.py`` is read from git (``git show REF:taisph/setup/profiles.py``, default the
last commit before the enclosed-mass solver) into a scratch module, and both run in this process, one
Taichi CPU thread, timed by process CPU time (``time.process_time``), called alternately ``--repeat``
times after a warm-up call; the minimum is kept (the machine may be shared: the load average is recorded).
Reported per case and body: seconds old and new, the speed-up, and how far the profiles are apart: p_c
and R relative, the interface radii relative, and M(r) and p(r) (the new table interpolated linearly at
the old radii) relative to M and to p_c.  One JSON object to stdout and to ``--out``.
"""

import argparse
import contextlib
import json
import os
import sys
import time

import numpy as np

with contextlib.redirect_stdout(sys.stderr):      # Taichi prints its banner on stdout: keep stdout JSON
    import taisph.runtime as runtime

    runtime.init("cpu", "f64", threads=1)

import taisph.setup.profiles as new_profiles  # noqa: E402
from taisph.materials.library import load_material  # noqa: E402
from taisph.parallel.sph_collision import G_SI, collision_scenario  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_loop_collision import collision  # noqa: E402
from git_module import module_at  # noqa: E402


def bodies(case: str) -> list[tuple[str, list, list]]:
    """(name, materials, layer masses) of the case's target and projectile, as the loop builds them."""
    c = collision(case)
    _, derived = collision_scenario(c)
    out = []
    for key, which in (("target", "layers_target"), ("projectile", "layers_projectile")):
        mass = float(c[key]["mass"])
        layers = derived[which]
        out.append((key, [load_material(m) for m, _ in layers], [f * mass for _, f in layers]))
    return out


def apart(old, new) -> dict:
    mass = new.mass
    return {"p_c": new.central_pressure / old.central_pressure - 1.0, "R": new.radius / old.radius - 1.0,
            "interface_radii": float(np.abs(new.interface_radii / old.interface_radii - 1.0).max())
            if new.n_layers > 1 else 0.0,
            "M_of_r": float(np.abs(np.interp(old.r, new.r, new.m) - old.m).max() / mass),
            "p_of_r": float(np.abs(np.interp(old.r, new.r, new.p) - old.p).max() / old.central_pressure)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-ref", default="83f39ad")
    ap.add_argument("--cases", default="embryo40_1.3,ceres45_1.3")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    old_profiles = module_at(args.old_ref, "taisph/setup/profiles.py")
    result = {"old_ref": args.old_ref, "threads": 1, "load_average_start": os.getloadavg(), "cases": {}}
    for case in args.cases.split(","):
        for name, mats, masses in bodies(case):
            times = {"old": [], "new": []}
            profs = {}
            for i in range(args.repeat + 1):
                for label, mod in (("old", old_profiles), ("new", new_profiles)):
                    t0 = time.process_time()
                    profs[label] = mod.layered_hydrostatic_profile(mats, masses, G_SI)
                    if i > 0:
                        times[label].append(time.process_time() - t0)
            t_old, t_new = min(times["old"]), min(times["new"])
            result["cases"][f"{case}/{name}"] = {
                "materials": [m.name for m in mats], "layer_masses": masses, "old_s": t_old, "new_s": t_new,
                "speed_up": t_old / t_new, "apart": apart(profs["old"], profs["new"])}
    result["load_average_end"] = os.getloadavg()
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
