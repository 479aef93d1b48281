"""The fracture and porosity models as rate processes (:mod:`taisph.sph.process`).

:func:`solid_processes` returns, only where the run needs them:

* :class:`Fracture` (:mod:`taisph.sph.damage`), when any particle carries flaws: the damage rate
  d D^{1/d}/dt in the right-hand side (after the forces), the D ≤ D_max cap and D = (D^{1/d})^d after every
  integrator stage, and the activated-flaw counts saved at the start of a step and restored when an
  adaptive step is rejected (activation is irreversible and must not depend on a trial step that was
  thrown away).  It is left out of the set-up relaxation (:mod:`taisph.setup.relax`).
* :class:`Porosity` (:mod:`taisph.sph.porosity`), when any material is porous: the distension rate dα/dt
  in the right-hand side (the shear modulus μ_s/α is applied in :func:`taisph.sph.strength.stress_rate`) and
  the 1 ≤ α ≤ α(step start) clamp after every stage.

Snapshots carry their miluphcuda-named datasets ``DIM_root_of_damage_tensile``, ``damage_total``,
``number_of_activated_flaws``, ``maximum_number_of_flaws``, ``local_strain`` (fracture) and ``alpha_jutzi``,
``dalphadt`` (porosity).  The rate limits of D^{1/d} and α are the ``damage_porosity`` criterion of the
fused time-step kernel (:mod:`taisph.integrate.timestep`).  The porous EOS itself is evaluated by
:func:`taisph.sph.hydro.stress_and_artificial_stress`.
"""

from __future__ import annotations

import numpy as np

from taisph.errors import ConfigError
from taisph.integrate import ops
from taisph.sph.damage import damage_limit, damage_rate
from taisph.sph.porosity import distension_limit, distension_rate
from taisph.sph.process import RateProcess


def needs_fracture(sim) -> bool:
    """True when any particle of the run carries flaws."""
    return bool(np.any(sim.state.get("n_flaws") > 0))


def needs_porosity(sim) -> bool:
    """True when any material of the run uses the p–α model."""
    return any(getattr(m, "porous", False) for m in sim.materials)


class Fracture(RateProcess):
    """Grady–Kipp tensile fracture (:mod:`taisph.sph.damage`)."""

    name = "fracture"
    evolved = (("damage_root", "ddamage_root"),)
    arrays = ("damage", "n_active", "n_active_0", "local_strain", "n_flaws", "flaw_offset")
    dt_criterion = "damage_porosity"
    active_in_relaxation = False

    def rate(self, sim) -> None:
        st = sim.state
        damage_rate(st.sigma, st.sml, st.damage, st.damage_root, st.mat, sim.mp, st.n_flaws,
                    st.flaw_offset, st.flaws, sim.n, st.n_active, st.local_strain, st.ddamage_root, sim.dim)

    def post_stage(self, sim, final: bool) -> None:
        st = sim.state
        damage_limit(st.damage_root, st.damage, st.n_active, st.n_flaws, sim.n, sim.dim)

    def start_step(self, sim) -> None:
        ops.copy(sim.state.n_active_0, sim.state.n_active)

    def reject_step(self, sim) -> None:
        ops.copy(sim.state.n_active, sim.state.n_active_0)

    def outputs(self, sim) -> dict[str, np.ndarray]:
        st = sim.state
        return {"DIM_root_of_damage_tensile": st.get("damage_root"), "damage_total": st.get("damage"),
                "number_of_activated_flaws": st.get("n_active"), "maximum_number_of_flaws": st.get("n_flaws"),
                "local_strain": st.get("local_strain")}

    def checkpoint_arrays(self, sim) -> dict[str, np.ndarray]:
        return {"__flaws": sim.state.flaws.to_numpy()}

    def restore(self, sim, arrays: dict[str, np.ndarray]) -> None:
        flaws = arrays.pop("__flaws", None)
        if flaws is not None:
            sim.state.set_flaws(flaws)


class Porosity(RateProcess):
    """p–α compaction of porous materials (:mod:`taisph.sph.porosity`)."""

    name = "porosity"
    evolved = (("alpha_p", "dalpha_p"),)
    dt_criterion = "damage_porosity"

    def rate(self, sim) -> None:
        st = sim.state
        distension_rate(st.rho, st.u, st.drho, st.du, st.alpha_p, st.mat, sim.mp, sim.n, st.dalpha_p)

    def post_stage(self, sim, final: bool) -> None:
        st = sim.state
        distension_limit(st.alpha_p, st.alpha_p_0, st.rho, st.u, st.mat, sim.mp, sim.n)

    def outputs(self, sim) -> dict[str, np.ndarray]:
        return {"alpha_jutzi": sim.state.get("alpha_p"), "dalphadt": sim.state.get("dalpha_p")}


def solid_processes(sim) -> list[RateProcess]:
    """The fracture and porosity processes ``sim`` needs (module docstring), fracture first."""
    out: list[RateProcess] = []
    if needs_fracture(sim):
        out.append(Fracture())
    if needs_porosity(sim):
        if sim.scenario.sph.density == "summation":
            raise ConfigError(sim.source, "sph.density", "summation",
                              "porous materials need density = \"continuity\": the p-alpha model compacts "
                              "with dρ/dt, which summation density does not provide")
        out.append(Porosity())
    return out
