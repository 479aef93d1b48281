"""Result records of the N-body stage: one :class:`RunRecord` per integration (the resolved collision or
the perfect-merging comparison) and the :class:`NBodyResult` of a hand-off.

:func:`taisph.nbody.simulate.run_nbody` fills them; :func:`taisph.nbody.report.water_report` reads them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from taisph.nbody.handoff import NBodySetup


@dataclass
class RunRecord:
    """One N-body run (the resolved collision or the perfect-merging comparison)."""

    label: str
    t_end_yr: float
    archive: Path | None
    star_name: str
    kinds: dict[str, str]
    water_initial: float  # kg, bodies + debris at t = 0
    water_debris: float  # kg, never integrated
    samples: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    water: dict[str, float] = field(default_factory=dict)  # final, per surviving particle (incl. star)
    water_ejected: float = 0.0
    mass_ejected: float = 0.0  # kg
    mass_accreted_by_star: float = 0.0  # kg
    momentum_ejected: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # code units
    totals_start: dict = field(default_factory=dict)  # mass (M_sun) and momentum (code) of the simulation
    totals_end: dict = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def water_star(self) -> float:
        return self.water.get(self.star_name, 0.0)

    @property
    def water_on_bodies(self) -> float:
        return sum(w for n, w in self.water.items() if n != self.star_name)

    @property
    def water_final_total(self) -> float:
        return self.water_on_bodies + self.water_star + self.water_ejected + self.water_debris


@dataclass
class NBodyResult:
    setup: NBodySetup
    resolved: RunRecord
    perfect: RunRecord | None
    out_dir: Path
    integrator: str
    t_end_yr: float
    hz: tuple[float, float]
    report_path: Path | None = None
