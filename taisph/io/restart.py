"""What a simulation's checkpoint holds, and how a simulation is restored from it.

:func:`checkpoint_arrays` and :func:`checkpoint_meta` are the content :func:`taisph.io.checkpoint.write_checkpoint`
stores (the file format lives there); :func:`restore` puts them back into a freshly built simulation of the
same scenario, bit for bit:

* arrays: every primary particle array (:data:`taisph.state.PRIMARY`) in memory order, each rate
  process's own arrays (:meth:`taisph.sph.process.RateProcess.checkpoint_arrays`, e.g. the flaw
  thresholds ``__flaws``), and the point masses' ``__pm_x``, ``__pm_v``;
* meta: time, step, the proposed next step, rejected steps, right-hand-side count and the sha256 of every
  tabulated EOS file (a resume with another table is refused);
* the positions and smoothing lengths at which the neighbour list in use was built (``__nbr_x_ref``,
  ``__nbr_h_ref``; a list kept with a Verlet skin, ``sph.neighbour_skin``): the restored run builds that
  list again, so that its pairs are summed in the same order.  A list built afresh at the restored
  positions holds the same pairs in another order, and the sums differed from the uninterrupted run's in
  the last bits from the first step on (measured on a loop collision: 9e-10 m after one output, 2e-8 m
  at the end; the loop's chaotic system then went elsewhere; tests/test_restart.py);
* the derived arrays a snapshot shows (:data:`SHOWN`: ``a_grav``, ``local_strain``, ``dalpha_p``), so that a
  snapshot lost after the checkpoint was written can be written again from it, bit for bit;
* for an integrator that keeps the rates of its last right-hand side for the next step
  (:attr:`taisph.integrate.base.Integrator.keeps_rates`, the leapfrog): those rates (:data:`KEPT_RATES`)
  and the point masses' ``__pm_acc``, so the resumed run starts from the same rates, not from rates
  recomputed at the step's end state.
"""

from __future__ import annotations

import numpy as np

from taisph.errors import RunDirError
from taisph.sph.eos_table import read_table
from taisph.state import EVOLVED, PRIMARY

#: what a right-hand side leaves that the next step of a rate-keeping integrator reads
KEPT_RATES = tuple(rate for _, rate in EVOLVED) + ("max_mu", "pot")
#: what a right-hand side leaves that a snapshot shows (Simulation.arrays), kept so that the snapshot of the
#: checkpoint's output can be written again, the same to the last bit (Runner.resume); the next right-hand
#: side overwrites them, so they do not change the run
SHOWN = ("a_grav", "local_strain", "dalpha_p")


def checkpoint_arrays(sim) -> dict[str, np.ndarray]:
    """Everything needed to continue bit-exactly: the primary arrays in memory order, and the rest."""
    data = sim.state.to_numpy(PRIMARY)
    for process in sim.processes:
        data.update(process.checkpoint_arrays(sim))
    if sim.point_masses is not None:
        data["__pm_x"] = sim.point_masses.x.copy()
        data["__pm_v"] = sim.point_masses.v.copy()
    data.update(sim.state.to_numpy(SHOWN))
    if _keeps_rates(sim):
        data.update(sim.state.to_numpy(KEPT_RATES))
        if sim.point_masses is not None:
            data["__pm_acc"] = sim.point_masses.acc.copy()
    reference = sim.grid.reference(sim.n)
    if reference is not None:
        data["__nbr_x_ref"], data["__nbr_h_ref"] = reference
    return data


def _keeps_rates(sim) -> bool:
    """Whether the next step of ``sim`` reads the rates of its last right-hand side."""
    return bool(sim.integrator.keeps_rates and sim._have_rhs)


def eos_table_hashes(materials) -> dict[str, str]:
    """sha256 of each tabulated material's table file (a resume must use the same tables)."""
    return {m.name: read_table(m.eos_table).sha256 for m in materials if m.eos == "tabulated"}


def checkpoint_meta(sim) -> dict:
    return {"t": sim.t, "step": sim.step_count, "dt_next": sim.dt_next, "rejected": sim.rejected,
            "rhs_count": sim.rhs_count, "eos_tables": eos_table_hashes(sim.materials),
            "rates_kept": _keeps_rates(sim)}


def restore(sim, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Restore ``sim`` from :func:`checkpoint_arrays` / :func:`checkpoint_meta` (``arrays`` is consumed)."""
    before = meta.get("eos_tables", {})
    now = eos_table_hashes(sim.materials)
    for name, digest in before.items():
        if now.get(name) != digest:
            mat = next((m for m in sim.materials if m.name == name), None)
            where = mat.eos_table if mat is not None and mat.eos == "tabulated" else "(not tabulated now)"
            raise RunDirError(f"material {name}: its EOS table {where} is not the one the run started "
                             f"with (sha256 {digest[:12]}... then, {str(now.get(name))[:12]}... now); "
                             "restore that table to resume")
    for process in sim.processes:
        process.restore(sim, arrays)
    if sim.point_masses is not None and "__pm_x" in arrays:
        sim.point_masses.x = arrays.pop("__pm_x")
        sim.point_masses.v = arrays.pop("__pm_v")
        if "__pm_acc" in arrays:
            sim.point_masses.acc = arrays.pop("__pm_acc")
    kept = bool(meta.get("rates_kept", False)) and sim.integrator.keeps_rates
    if not kept:
        for name in set(KEPT_RATES) - set(SHOWN):
            arrays.pop(name, None)
    x_ref, h_ref = arrays.pop("__nbr_x_ref", None), arrays.pop("__nbr_h_ref", None)
    sim.state.from_numpy(arrays)   # names it does not hold (e.g. another run's "__flaws") are skipped
    sim.t = float(meta["t"])
    sim.step_count = int(meta["step"])
    sim.dt_next = meta["dt_next"]
    sim.rejected = int(meta.get("rejected", 0))
    sim.rhs_count = int(meta.get("rhs_count", 0))
    if x_ref is not None and h_ref is not None and x_ref.shape == (sim.n, sim.dim):
        sim.grid.build(x_ref, h_ref, sim.n)   # the list the run was summing over, in its order
    else:
        sim.grid.invalidate()
    sim._have_rhs = kept
    if kept:
        sim.refresh_derived()      # p, c, σ of the state, as the step that wrote the checkpoint left them
