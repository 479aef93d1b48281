"""The simulation object: builds the particle state from a scenario and advances it in time.

This is the Python API the CLI is a thin layer over::

    import taisph
    sim = taisph.Simulation.from_file("scenarios/rubber_rings.toml", overrides=["setup.spacing=0.2"])
    sim.advance_to(1.0)
    data = sim.arrays()          # numpy arrays, snapshot names
    print(sim.conserved())

A step is: the right-hand side (:meth:`Simulation.rhs`: neighbours, density, stress, forces, then each
rate process's rate, :mod:`taisph.sph.process`), the stable step (:mod:`taisph.integrate.timestep` plus the
processes' own limits), and the integrator named by ``integrator.scheme`` (:data:`taisph.integrate.INTEGRATORS`).
Checkpoint content and restore are in :mod:`taisph.io.restart`; run directories, snapshots, checkpoints and
progress are handled by :class:`taisph.run.Runner`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import taichi as ti

from taisph import __version__, runtime
from taisph.config import Scenario, load_scenario
from taisph.errors import ConfigError, StateError
from taisph.gravity import gravity_solver
from taisph.gravity.point_masses import PointMasses, particle_point_mass_energy
from taisph.integrate import make_integrator, ops
from taisph.integrate.timestep import CRITERIA, timestep
from taisph.io import restart
from taisph.materials.library import Material, build_param_table
from taisph.materials.scenario import scenario_materials
from taisph.setup.scene import build_scene
from taisph.sph import kernels, neighbors
from taisph.sph.hydro import (
    density_gradients,
    forces,
    pack_kinematics,
    pack_width,
    pair_rates,
    stress_and_artificial_stress,
    stress_and_pack,
)
from taisph.sph.process import RateProcess
from taisph.sph.smoothing_length import SmoothingLength
from taisph.sph.solid_processes import solid_processes
from taisph.sph.strength import plastic_return, stress_rate
from taisph.state import ParticleState

_QUANTITY_NAMES = ("position x", "velocity v", "density rho", "internal energy u", "deviatoric stress S",
                   "smoothing length sml")


class Simulation:
    """A particle system and its time integration, built from a validated :class:`Scenario`."""

    def __init__(self, scenario: Scenario, source: str | None = None) -> None:
        self.scenario = scenario
        self.source = source
        cfg = scenario
        self.runtime = runtime.init(cfg.runtime.arch, cfg.runtime.precision, cfg.runtime.threads) \
            if not runtime.is_initialised() else runtime.current()
        self.dim = cfg.simulation.dim
        self.kernel_id = kernels.KERNEL_NAMES[cfg.sph.kernel]
        self.materials: list[Material] = self._load_materials()
        table = build_param_table(self.materials, dtype=self.runtime.np_real)
        self.mp = ti.ndarray(self.runtime.real, shape=table.shape)
        self.mp.from_numpy(table)
        scene = build_scene(cfg, self.materials, source)
        self.body_names = scene.body_names
        self.n = len(scene.m)
        self.state = ParticleState(self.n, self.dim, self.runtime.real)
        st = self.state
        st.set("x", scene.x)
        st.set("v", scene.v)
        st.set("m", scene.m)
        st.set("rho", scene.rho)
        st.set("u", scene.u)
        st.set("sml", scene.h)
        st.set("mat", scene.material)
        st.set("body", scene.body)
        st.set("dx0", scene.spacing)
        st.set("pid", np.arange(self.n, dtype=np.int32))
        st.set("alpha_p", np.ones(self.n))
        st.set("water_fraction", np.zeros(self.n))
        #: the scene carries sub-resolution water as a tracer (taisph.setup.scene): snapshots hold it
        self.has_water_tracer = "water_fraction" in scene.extra
        for name, values in scene.extra.items():
            st.set(name, values)
        if scene.flaw_thresholds is not None:
            st.set_flaws(scene.flaw_thresholds)
        self.grid = neighbors.NeighbourGrid(self.n, self.dim, skin=cfg.sph.neighbour_skin)
        self.pack = ti.ndarray(self.runtime.real, shape=(self.n, pack_width(self.dim)))
        self.gravity = self._make_gravity()
        self.point_masses = self._make_point_masses()
        self.t = 0.0
        self.step_count = 0
        self.dt_next: float | None = cfg.integrator.dt_initial
        self.last_dt = 0.0
        self.rejected = 0
        self.rhs_count = 0
        self.dt_limits = np.zeros(7)
        self._dt_buf = ti.ndarray(self.runtime.real, shape=(7,))
        self._dt_limiter: str | None = None   # a process's name when its own dt_limit set the step
        self._bad_buf = ti.ndarray(ti.i32, shape=(6,))
        self._perm_tmp: dict[tuple, ti.Ndarray] = {}
        # the plastic return only runs when some material has a yield criterion
        self._any_yield = any(m.has_strength and m.yield_model != "none" for m in self.materials)
        # the stress is a pressure everywhere: pass B takes its isotropic form (one number per neighbour)
        self._isotropic = not any(m.has_strength for m in self.materials) and not cfg.sph.artificial_stress.enabled
        # pass A needs the velocity-gradient tensor for the stress rate, or for a corrected ∇·v
        self._velocity_gradient = any(m.has_strength for m in self.materials) or cfg.sph.tensorial_correction
        # compile-time switches of the pair loops: artificial stress, tensorial correction, XSPH
        art = cfg.sph.artificial_stress
        self._pair_switches = (bool(art.enabled and art.epsilon > 0.0), bool(cfg.sph.tensorial_correction),
                               cfg.sph.xsph > 0.0)
        self._have_rhs = False
        self.integrator = make_integrator(cfg.integrator.scheme)
        # the rate processes of this run, in the order their rates are evaluated (taisph.sph.process)
        self.processes: list[RateProcess] = []
        if cfg.sph.sml in ("density", "evolve"):
            self.processes.append(SmoothingLength(cfg.sph.sml, cfg.sph.sml_factor, cfg.sph.sml_min, cfg.sph.sml_max))
        self.processes += solid_processes(self)
        if not any(rate == "dsml" for p in self.processes for _, rate in p.evolved):
            ops.fill(self.state.dsml, 0.0)   # both buffers of dh/dt stay zero: nothing writes them
            ops.fill(self.state.arrays["dsml_1"], 0.0)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_file(cls, path: str | Path, overrides: list[str] | None = None) -> Simulation:
        return cls(load_scenario(path, overrides), source=str(path))

    def _load_materials(self) -> list[Material]:
        return scenario_materials(self.scenario, self.source)

    def _make_gravity(self):
        g = self.scenario.gravity
        if not g.enabled:
            return None
        if self.dim != 3:
            raise ConfigError(self.source, "gravity.enabled", True, "self-gravity needs simulation.dim = 3")
        kw = dict(G=g.G, softening=g.softening, eps=g.eps)
        if g.method == "tree":
            kw.update(theta=g.theta, quadrupole=g.quadrupole, rebuild_interval=g.rebuild_interval,
                      interaction_precision=g.interaction_precision)
        return gravity_solver(g.method, self.n, **kw)

    def _make_point_masses(self):
        pms = self.scenario.point_masses
        if not pms:
            return None
        if self.dim != 3 or self.gravity is None:
            raise ConfigError(self.source, "point_masses", len(pms),
                              "point masses need simulation.dim = 3 and gravity.enabled = true")
        for k, p in enumerate(pms):
            for key in ("position", "velocity"):
                val = getattr(p, key)
                if val is not None and len(val) != 3:
                    raise ConfigError(self.source, f"point_masses.{k}.{key}", val, "must have 3 components")
        return PointMasses(names=[p.name or f"point_mass{k}" for k, p in enumerate(pms)],
                           x=np.array([p.position for p in pms], dtype=float),
                           v=np.array([p.velocity or [0.0, 0.0, 0.0] for p in pms], dtype=float),
                           m=np.array([p.mass for p in pms], dtype=float),
                           eps=np.array([p.softening for p in pms], dtype=float))

    # ------------------------------------------------------------------ right-hand side
    def rhs(self) -> None:
        """Evaluate every time derivative of the current state (one right-hand-side evaluation)."""
        cfg = self.scenario
        st = self.state
        n, d, kind = self.n, self.dim, self.kernel_id
        sph = cfg.sph
        for process in self.processes:
            process.prepare(self)
        if not self.grid.still_valid(st.x, st.sml, n):
            self.grid.build(st.x, st.sml, n)
        vis = sph.viscosity
        art = sph.artificial_stress
        art_on, corr, xsph_on = self._pair_switches
        if sph.density == "summation":
            pack_kinematics(st.x, st.v, st.m, st.rho, st.sml, n, self.pack, d)
            # pass B needs the summed density's EOS: two neighbour loops with the stress between them
            density_gradients(self.pack, self.grid.nbr, self.grid.nnb, n, corr, sph.xsph, st.rho_sum, st.drho,
                              st.eps_dot, st.rot, st.divv, st.dxdt, kind, d, self._velocity_gradient, xsph_on)
            ops.copy(st.rho, st.rho_sum)
            ops.fill(st.drho, 0.0)
            self._stress(pack=True)
            forces(self.pack, self.grid.nbr, self.grid.nnb, n, vis.alpha, vis.beta, art_on, art.n, st.dvdt,
                   st.du, st.max_mu, kind, d, self._isotropic)
        else:
            # the stress depends on the state only: the whole packed row in one kernel, both passes in one
            # neighbour loop (bit-identical)
            self._stress(pack=True, kinematics=True)
            pair_rates(self.pack, self.grid.nbr, self.grid.nnb, n, corr, sph.xsph, st.rho_sum, st.drho, st.eps_dot,
                       st.rot, st.divv, st.dxdt, vis.alpha, vis.beta, art_on, art.n, st.dvdt, st.du, st.max_mu, kind, d,
                       self._velocity_gradient, self._isotropic, xsph_on)
        stress_rate(st.S, st.eps_dot, st.rot, st.alpha_p, st.mat, self.mp, n, st.dS, d)
        for process in self.processes:
            process.rate(self)
        if self.gravity is not None:
            self._gravity()
            ops.add_scaled(st.dvdt, st.a_grav, 1.0)
        self.rhs_count += 1
        self._have_rhs = True

    def _gravity(self) -> None:
        """Self-gravity (tree or direct) plus the point masses: fills a_grav, pot and the point masses' acc."""
        st = self.state
        self.gravity.compute(st.x, st.m, st.sml, st.a_grav, st.pot)
        if self.point_masses is not None:
            self.point_masses.couple(st.x, st.m, self.n, self.scenario.gravity.G, st.a_grav, st.pot,
                                     self.runtime.real)

    def _stress(self, pack: bool = False, kinematics: bool = False) -> None:
        """p, c, the damaged stress σ and the artificial stress of the current state (one kernel); with
        ``pack`` the same kernel also fills the stress columns of the packed rows for the neighbour loop,
        with ``kinematics`` too the x, v, m, h columns (the whole row)."""
        st = self.state
        art = self.scenario.sph.artificial_stress
        eps = art.epsilon if art.enabled else 0.0
        if pack:
            stress_and_pack(st.rho, st.u, st.mat, st.S, st.damage, st.alpha_p, self.mp, self.n, eps, st.dx0,
                            st.sml, st.p, st.cs, st.sigma, st.art_stress, self.pack, self.kernel_id, self.dim,
                            st.x, st.v, st.m, kinematics)
        else:
            stress_and_artificial_stress(st.rho, st.u, st.mat, st.S, st.damage, st.alpha_p, self.mp, self.n, eps,
                                         st.p, st.cs, st.sigma, st.art_stress, self.dim)

    def refresh_derived(self) -> None:
        """Recompute p, c and σ of the current state (after a step they belong to the last stage)."""
        self._stress()

    # ------------------------------------------------------------------ time stepping
    def stable_dt(self) -> float:
        """Largest step allowed by the Courant, force and rate criteria at the current rates."""
        st = self.state
        ic = self.scenario.integrator
        vis = self.scenario.sph.viscosity
        timestep(st.sml, st.cs, st.max_mu, st.dvdt, st.rho, st.drho, st.u, st.du, st.S, st.dS, st.dsml,
                 st.damage_root, st.ddamage_root, st.alpha_p, st.dalpha_p, st.mat, self.mp, self.n, ic.courant,
                 ic.force_factor, ic.rate_fraction, vis.alpha, vis.beta, self._dt_buf, self.dim)
        self.dt_limits = self._dt_buf.to_numpy()
        self._dt_limiter = None
        dt = float(self.dt_limits.min())
        for process in self.processes:   # limits of processes outside the fused kernel
            own = process.dt_limit(self)
            if own is not None and own < dt:
                dt, self._dt_limiter = own, process.name
        if ic.dt_max:
            dt = min(dt, ic.dt_max)
        return dt

    @property
    def dt_limiter(self) -> str:
        """The criterion that set the last stable step: a name of ``CRITERIA`` or a process's name."""
        return self._dt_limiter or CRITERIA[int(np.argmin(self.dt_limits))]

    def post_stage(self, final: bool) -> None:
        """After an integrator stage: plastic return, the h clamp, each process's post-stage update."""
        st = self.state
        sph = self.scenario.sph
        if self._any_yield:
            plastic_return(st.S, st.p, st.u, st.damage, st.mat, self.mp, self.n, int(final), st.plastic_strain,
                           self.dim)
        if sph.sml_min or sph.sml_max:
            ops.clamp(st.sml, sph.sml_min or 0.0, sph.sml_max or 1e300)
        for process in self.processes:
            process.post_stage(self, final)

    def step(self, dt_limit: float | None = None) -> float:
        """Advance one (accepted) step, at most ``dt_limit`` long; returns the step taken."""
        ic = self.scenario.integrator
        if self.step_count > 0 and self.step_count % ic.reorder_interval == 0:
            self.reorder()
        if not self._have_rhs:
            self.rhs()
        dt_stable = self.stable_dt()
        dt = dt_stable if self.dt_next is None else min(self.dt_next, dt_stable)
        if dt_limit is not None:
            dt = min(dt, dt_limit)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise StateError(f"time step {dt!r} at t = {self.t:.6g} (limited by {self.dt_limiter})")
        dt, self.dt_next = self.integrator.step(self, dt)
        self._have_rhs = self.integrator.keeps_rates
        self.t += dt
        self.step_count += 1
        self.last_dt = dt
        self.check_finite()
        return dt

    def advance_to(self, t_end: float, max_steps: int | None = None, callback=None) -> None:
        """Step until t = t_end exactly (the last step is shortened to land on it)."""
        steps = 0
        while self.t < t_end * (1 - 1e-12) and (max_steps is None or steps < max_steps):
            remaining = t_end - self.t
            self.step(dt_limit=remaining)
            if abs(t_end - self.t) <= 1e-12 * max(abs(t_end), 1e-300):
                self.t = t_end
            steps += 1
            if callback is not None:
                callback(self)

    def check_finite(self) -> None:
        st = self.state
        ops.find_nonfinite(st.x, st.v, st.rho, st.u, st.S, st.sml, self.n, self._bad_buf, self.dim)
        bad = self._bad_buf.to_numpy()
        for q, idx in enumerate(bad):
            if idx < self.n:
                pid = int(st.get("pid")[idx])
                x = st.get("x")[idx]
                val = {0: x, 1: st.get("v")[idx], 2: st.get("rho")[idx], 3: st.get("u")[idx],
                       4: st.get("S")[idx].ravel(), 5: st.get("sml")[idx]}[q]
                shown = np.array2string(np.asarray(val), precision=4)
                where = np.array2string(x, precision=4)
                raise StateError(f"{_QUANTITY_NAMES[q]} of particle {pid} became {shown} at t = {self.t:.6g} "
                                 f"(step {self.step_count}), position {where}")

    def reorder(self) -> None:
        """Permute all particle arrays into cell order for memory locality (physics unchanged)."""
        st = self.state
        self.grid.build(st.x, st.sml, self.n)
        perm = self.grid.sorted_index
        for arr in st.arrays.values():
            key = (tuple(arr.shape), arr.dtype)
            tmp = self._perm_tmp.get(key)
            if tmp is None:
                tmp = self._perm_tmp[key] = ti.ndarray(arr.dtype, shape=tuple(arr.shape))
            ops.permute(tmp, arr, perm)
            ops.copy(arr, tmp)
        self.grid.invalidate()
        self._have_rhs = False

    # ------------------------------------------------------------------ output
    def arrays(self) -> dict[str, np.ndarray]:
        """The state as numpy arrays with snapshot (miluphcuda) names, in particle-id order."""
        self.refresh_derived()
        st = self.state.to_numpy()
        order = np.argsort(st["pid"], kind="stable")
        out = {
            "x": st["x"], "v": st["v"], "m": st["m"], "rho": st["rho"], "e": st["u"], "sml": st["sml"],
            "p": st["p"], "soundspeed": st["cs"], "material_type": st["mat"], "id": st["pid"].astype(np.int64),
            "body": st["body"], "damage_total": st["damage"],
        }
        if any(m.has_strength for m in self.materials):
            out["deviatoric_stress"] = st["S"]
            out["total_plastic_strain"] = st["plastic_strain"]
        if self.gravity is not None:
            out["a_grav"] = st["a_grav"]
        if self.has_water_tracer:
            out["water_fraction"] = st["water_fraction"]
        for process in self.processes:
            out.update(process.outputs(self))
        out = {k: np.ascontiguousarray(v[order]) for k, v in out.items()}
        if self.point_masses is not None:
            out["point_mass_x"] = self.point_masses.x.copy()
            out["point_mass_v"] = self.point_masses.v.copy()
            out["point_mass_m"] = self.point_masses.m.copy()
        return out

    def attrs(self) -> dict:
        return {
            "time": self.t, "dim": self.dim, "step": self.step_count, "n_particles": self.n,
            "material_names": [m.name for m in self.materials],
            "material_is_water": [bool(m.is_water) for m in self.materials],
            "material_rho0": [float(m.rho0) for m in self.materials],
            "material_eos": [m.eos for m in self.materials],
            "G": self.scenario.gravity.G if self.gravity is not None else 0.0,
            "kernel": self.scenario.sph.kernel, "taisph_version": __version__,
            "scenario_name": self.scenario.simulation.name, "body_names": list(self.body_names),
        }

    def conserved(self) -> dict[str, float]:
        """Mass, momentum, angular momentum and energies of the current state."""
        st = self.state
        m = st.get("m")
        x = st.get("x")
        v = st.get("v")
        u = st.get("u")
        x3 = np.zeros((self.n, 3))
        v3 = np.zeros((self.n, 3))
        x3[:, : self.dim] = x
        v3[:, : self.dim] = v
        p = (m[:, None] * v3).sum(0)
        L = (m[:, None] * np.cross(x3, v3)).sum(0)
        e_kin = 0.5 * float((m * (v3**2).sum(1)).sum())
        e_int = float((m * u).sum())
        e_grav = 0.0
        mass = float(m.sum())
        if self.gravity is not None:
            if not self._have_rhs:
                self._gravity()
            self_pot = st.get("pot")
            e_grav = 0.5 * float((m * self_pot).sum())
            pm = self.point_masses
            if pm is not None:
                # pot holds self-gravity + point masses; the particle–point-mass part counts once, not half
                e_pp = particle_point_mass_energy(st.get("x"), m, pm, self.scenario.gravity.G)
                e_grav += 0.5 * e_pp + pm.mutual_potential_energy(self.scenario.gravity.G)
                mass += float(pm.m.sum())
                p = p + (pm.m[:, None] * pm.v).sum(0)
                L = L + (pm.m[:, None] * np.cross(pm.x, pm.v)).sum(0)
                e_kin += 0.5 * float((pm.m * (pm.v**2).sum(1)).sum())
        return {
            "time": self.t, "step": self.step_count, "n": self.n, "mass": mass,
            "px": p[0], "py": p[1], "pz": p[2], "Lx": L[0], "Ly": L[1], "Lz": L[2],
            "e_kin": e_kin, "e_int": e_int, "e_grav": e_grav, "e_total": e_kin + e_int + e_grav,
        }

    # ------------------------------------------------------------------ checkpoint (taisph.io.restart)
    def checkpoint_arrays(self) -> dict[str, np.ndarray]:
        """Everything needed to continue bit-exactly (:func:`taisph.io.restart.checkpoint_arrays`)."""
        return restart.checkpoint_arrays(self)

    def checkpoint_meta(self) -> dict:
        return restart.checkpoint_meta(self)

    def restore(self, arrays: dict[str, np.ndarray], meta: dict) -> None:
        """Continue from a checkpoint of this scenario (:func:`taisph.io.restart.restore`)."""
        restart.restore(self, arrays, meta)
