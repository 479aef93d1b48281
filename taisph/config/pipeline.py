"""``[pipeline]``: what ``taisph pipeline`` does after the SPH run (fragments, hand-off, N-body, report).

Every key is optional; command-line options (``--system``, ``--nbody-years``, ``--mass-cut``) override
the table, and the table overrides the defaults below. Units: kg, years, au and degrees (orbits).

    [pipeline]
    system = "early_disk"       # a preset (taisph/nbody/presets) or a system file, relative to the scenario
    nbody_years = 1000.0        # length of the REBOUND integration, yr
    mass_cut = 1.0e18           # kg: lighter groups are not integrated (their mass and water are accounted)
    handoff = "aggregates"      # hand off bound aggregates of fragments, or the fragments themselves
    collision = { body = "embryo_13" }   # or heliocentric elements {a, e, inc, Omega, omega, M}

Without ``collision`` the system file's ``[collision]`` is used, and without that the pipeline picks an
embryo (see :func:`taisph.pipeline.default_collision_orbit`).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, PositiveInt, field_validator


class PipelineConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True, strict=True)

    @field_validator("*", mode="before")
    @classmethod
    def _no_booleans(cls, value: Any, info) -> Any:
        if isinstance(value, bool) and cls.model_fields[info.field_name].annotation is not bool:
            raise ValueError("must be a number or a string, not a boolean")
        return value

    system: str = "early_disk"                   # preset name or system file (relative to the scenario file)
    nbody_years: PositiveFloat = 1000.0           # yr
    mass_cut: float = Field(0.0, ge=0.0)          # kg
    handoff: Literal["aggregates", "fragments"] = "aggregates"
    collision: dict[str, Any] | None = None       # keys of taisph.nbody.CollisionOrbit
    snapshot: int | Literal["last"] = "last"      # SPH output whose fragments are handed off
    linking_length: PositiveFloat = 1.0           # friends-of-friends b, in units of h
    exclude_damaged: bool = False                 # leave fully damaged particles out of the fragments
    integrator: Literal["ias15", "mercurius"] = "ias15"
    n_samples: PositiveInt = 100                  # outputs of the N-body run (orbits, water history)
    perfect_merging: bool = True                  # also integrate the perfect-merging comparison
    density: PositiveFloat = 3000.0               # kg/m^3, radius of a group whose volume is unknown
