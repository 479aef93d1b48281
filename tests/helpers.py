"""Shared helpers of the test-suite: run a shipped scenario, small, on the CPU backend."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from taisph.simulation import Simulation

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def scenario(name: str) -> Path:
    return SCENARIOS / f"{name}.toml"


def run_scenario(name: str, overrides: list[str] | None = None, t_end: float | None = None) -> Simulation:
    sim = Simulation.from_file(scenario(name), overrides=overrides)
    sim.advance_to(t_end if t_end is not None else sim.scenario.simulation.end_time)
    return sim


def tiny_system_toml(name: str, *, density: float, years: float, seed: int | None = None, extra: str = "") -> str:
    """A system file of six ~0.01 Earth-mass embryos on crossing orbits near 1 au (``taisph evolve``).

    ``density`` (kg/m^3) sets the N-body radii: a tiny density inflates them so that a test sees collisions
    within years; ``extra`` is appended (e.g. ``[evolve.sph]`` settings or ``radius_factor``).
    """
    head = f'name = "{name}"\n' + (f"seed = {seed}\n" if seed is not None else "")
    return head + f"""[star]
mass = 1.988409870698051e30
radius = 6.957e8
[composition]
core_fraction = 0.3
[disk]
n = 6
a_min = 0.95
a_max = 1.05
spacing = "linear"
sigma_1au = 30.0
e_max = 0.15
inc_max = 0.5
density = {density!r}
water_steps = [[0.0, 0.0], [1.0, 0.1]]
[evolve]
years = {years!r}
snapshot_every_yr = 5
""" + extra


def planet_body_toml(name: str, n_particles: int, spin_period: float | None = None) -> str:
    """The ``[[bodies]]`` table of a 10^23 kg two-layer SESAME planet: an iron core (3e22 kg) under a basalt
    mantle (7e22 kg), isothermal profiles ("power=0"), 1500 K surface; ``spin_period`` in s spins it."""
    spin = f"spin_period = {spin_period!r}\n" if spin_period is not None else ""
    return f"""[[bodies]]
name = "{name}"
material = "basalt_sesame"
n_particles = {n_particles}
flaws = false
[bodies.shape]
type = "planet"
surface_temperature = 1500.0
{spin}[[bodies.shape.layers]]
material = "iron_sesame"
mass = 3.0e22
T_rho = "power=0"
[[bodies.shape.layers]]
material = "basalt_sesame"
mass = 7.0e22
T_rho = "power=0"
"""


def planet_toml(name: str, end: float, spin_period: float | None = None) -> str:
    """That planet (1000 particles, strengthless mantle) alone, self-gravitating, run to ``end`` s (the planet
    tests; ``spin_period`` in s gives WoMa's spinning profile)."""
    return f"""[simulation]
name = "{name}"
dim = 3
end_time = {end!r}
output_interval = {end!r}
[sph]
sml = "density"
sml_factor = 1.3
[gravity]
enabled = true
method = "tree"
theta = 0.5
softening = "plummer"
eps = 1.0e4
""" + planet_body_toml("planet", 1000, spin_period) + """[materials.basalt_sesame]
has_strength = false
"""


def outputs_by_thread_count(script: str, tmp_path, threads=(1, 2)) -> dict:
    """Run ``script`` (Python source) once per CPU thread count, each in a fresh interpreter at the repository
    root as ``python -c script THREADS OUT.npz``; returns {threads: the loaded .npz} (thread-count determinism
    tests: Taichi's thread count is fixed at ``ti.init``).

    The interpreters run at the same time: the thread count is part of the key of Taichi's offline cache
    (``cpu_max_num_threads``, taichi/analysis/offline_cache_util.cpp), so each compiles its kernels itself;
    run one after the other, on a cold cache they paid both compiles in turn."""
    import numpy as np

    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    files = {n: Path(tmp_path) / f"t{n}.npz" for n in threads}
    procs = {n: subprocess.Popen([sys.executable, "-c", script, str(n), str(files[n])], cwd=root, env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for n in threads}
    try:
        for n, proc in procs.items():
            _, err = proc.communicate(timeout=600)
            if proc.returncode != 0:
                raise AssertionError(f"the script with {n} thread(s) exited {proc.returncode}: "
                                     f"{err.decode(errors='replace')[-2000:]}")
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return {n: np.load(f) for n, f in files.items()}
