"""Refit against rebuild inside a self-gravitating run: the first STEPS steps of a scenario with
TreeGravity(rebuild_interval=INTERVAL), the process CPU time of the tree updates (build or refit) and of
the walks (the scenario's ``gravity.rebuild_interval`` set to INTERVAL).

    PYTHONPATH=. python benchmarks/gravity_refit_run.py INTERVAL STEPS [scenario.toml] [--set a.b=v ...]

One thread (CPU time = work); prints one JSON line.
"""

import contextlib
import json
import sys
import time

with contextlib.redirect_stdout(sys.stderr):
    import taisph.runtime as rt

    rt.init("cpu", "f64", threads=1)
    import taisph.simulation as simulation


def main() -> None:
    interval, steps = int(sys.argv[1]), int(sys.argv[2])
    rest = sys.argv[3:]
    path = rest.pop(0) if rest and not rest[0].startswith("--") else "scenarios/wet_planetesimals.toml"
    overrides = [v for k, v in zip(rest[::2], rest[1::2], strict=False) if k == "--set"]
    overrides.append(f"gravity.rebuild_interval={interval}")
    with contextlib.redirect_stdout(sys.stderr):
        sim = simulation.Simulation.from_file(path, overrides)
    g = sim.gravity
    cpu = {"update": 0.0, "walk": 0.0}

    def timed(name, fn):
        def call(*a, **k):
            c = time.process_time()
            r = fn(*a, **k)
            cpu[name] += time.process_time() - c
            return r
        return call

    g.update, g.walk = timed("update", g.update), timed("walk", g.walk)
    sim.step()                                           # compilation
    cpu.update(update=0.0, walk=0.0)
    b0, r0 = g.builds, g.refits
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(steps):
        sim.step()
    print(json.dumps({"scenario": path, "rebuild_interval": interval, "theta": g.theta, "steps": steps,
                      "n": sim.n, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                      "gravity_update_cpu_s": cpu["update"], "gravity_walk_cpu_s": cpu["walk"],
                      "builds": g.builds - b0, "refits": g.refits - r0, "t": sim.t}))


if __name__ == "__main__":
    main()
