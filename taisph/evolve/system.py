"""The input of ``taisph evolve``: a planetary system with a composition per body, and the loop's settings.

An evolve system file is an ordinary system file (:mod:`taisph.nbody.system`: ``[star]``, ``[[bodies]]``,
``[disk]``, ``preset``, ``hz``, ...) with two additions, read and removed here before the system is
validated by :func:`taisph.nbody.system.system_from_dict`:

* a composition per body: ``water_fraction`` (water mass fraction, already a body key) AND
  ``core_fraction`` (iron-core mass fraction) in every ``[[bodies]]`` entry, or defaults for the bodies
  that come from a preset or a ``[disk]`` (``[composition] core_fraction = ...``; their water fraction is
  the preset's value or the disk's ``water_steps``). A body without a composition is an error (exit 2).
  Giant planets (``kind = "giant"``) need none: they are gas giants whose water is not followed
  (water and core fractions as given, else 0); anything hitting a giant merges into it.
* ``[evolve]``: the loop's settings (:class:`EvolveSettings`, every key optional).
* a system without ``seed`` (its own or its preset's) gets ``evolve.seed``: a ``[disk]`` must be the same
  disk at every load, or ``--resume`` would continue another system.

Layering assumed by the outcome models (``water partition``, see :mod:`taisph.evolve.outcomes`): an iron
core, a rock mantle, a water (ice) shell outermost; core + water <= 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from taisph.config.loader import read_toml
from taisph.errors import ConfigError
from taisph.nbody.system import SystemSpec, available_presets, system_from_dict

OUTCOME_MODELS = ("sph", "scaling", "merge")
SPH_ISOLATIONS = ("worker", "process")   # where an SPH collision runs (taisph/evolve/sph_task.py)
INTEGRATORS = ("ias15", "mercurius", "trace")


class SPHSettings(BaseModel):
    """Settings handed to ``taisph.parallel.resolve_sph`` (its documented defaults where left out)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    n_particles: int | None = None
    end_time_factor: float | None = None
    strength: Literal["auto"] | bool | None = None
    relax: Literal["hydrostatic"] | bool | None = None
    max_steps: int | None = None
    linking_length: float | None = None
    scheme: Literal["auto", "rk2_adaptive", "leapfrog"] | None = None
    direct_gravity_max: int | None = None

    def as_dict(self) -> dict:
        return {k: v for k, v in self.model_dump().items() if v is not None}


class EvolveSettings(BaseModel):
    """``[evolve]`` of a system file (time in yr).

    * ``years``: simulated time of the N-body run.
    * ``integrator``: ``ias15`` (adaptive, default; exact for the compact swarm), ``mercurius`` or
      ``trace`` (hybrid symplectic for long runs, fixed ``dt_yr``, default 1/30 of the shortest period).
    * ``snapshot_every_yr``: a Simulationarchive snapshot at these regular times (and at every collision);
      default ``years / 200``.
    * ``outcome``: default outcome model (``--outcome`` overrides).
    * ``realisations``: default ensemble size; realisation k > 0 perturbs every body's mean anomaly by a
      normal deviate of ``perturb_deg`` degrees drawn from seed ``seed + k`` (realisation 0 is the file's
      system unchanged).
    * ``min_remnant_fraction``: remnants lighter than this fraction of the pair's mass go to the debris
      budget (not integrated).
    * ``r_max_au``: bodies farther than this from the star are removed as ejected.
    * ``radius_factor``: N-body collision spheres this many times the bodies' radii (a numerical choice
      that speeds up collisions; its effect: :mod:`taisph.evolve.collision`); the collisions themselves
      are measured and resolved for the real radii.
    * ``[evolve.sph]``: settings of the SPH outcome (:class:`SPHSettings`).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    years: float = 1.0e4
    integrator: Literal["ias15", "mercurius", "trace"] = "ias15"
    dt_yr: float | None = None
    snapshot_every_yr: float | None = None
    outcome: Literal["sph", "scaling", "merge"] = "sph"
    realisations: int = 1
    seed: int = 0
    perturb_deg: float = 1.0e-3
    min_remnant_fraction: float = 1.0e-3
    r_max_au: float = 100.0
    radius_factor: float = 1.0
    sph: SPHSettings = SPHSettings()

    @model_validator(mode="after")
    def _check(self) -> EvolveSettings:
        if not self.years > 0:
            raise ValueError("years: must be > 0 (yr)")
        if self.dt_yr is not None and not self.dt_yr > 0:
            raise ValueError("dt_yr: must be > 0 (yr)")
        if self.snapshot_every_yr is not None and not self.snapshot_every_yr > 0:
            raise ValueError("snapshot_every_yr: must be > 0 (yr)")
        if self.realisations < 1:
            raise ValueError("realisations: must be >= 1")
        if self.seed < 0:
            raise ValueError("seed: must be >= 0 (seed + k seeds realisation k's numpy generator)")
        if not (0 <= self.min_remnant_fraction < 0.5):
            raise ValueError("min_remnant_fraction: must be within [0, 0.5)")
        if not self.radius_factor >= 1.0:
            raise ValueError("radius_factor: the N-body collision radii are >= 1 times the bodies' radii")
        if not self.perturb_deg >= 0 or not self.r_max_au > 0:
            raise ValueError("perturb_deg must be >= 0 and r_max_au > 0")
        return self

    @property
    def snapshot_interval_yr(self) -> float:
        return self.snapshot_every_yr if self.snapshot_every_yr is not None else self.years / 200.0


@dataclass(frozen=True)
class Composition:
    """Mass fractions of a body: water (outer shell) and iron core; rock mantle = the rest."""

    water_fraction: float
    core_fraction: float


@dataclass
class EvolveSystem:
    system: SystemSpec
    composition: dict[str, Composition]
    settings: EvolveSettings
    source: str
    raw_text: str


def _fraction(file: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not (0 <= value <= 1) \
            or not math.isfinite(value):
        raise ConfigError(file, key, value, "a mass fraction must be a number within [0, 1]")
    return float(value)


def load_evolve_system(path: str | Path) -> EvolveSystem:
    """An :class:`EvolveSystem` from an evolve system file (see module doc); ConfigError on bad input."""
    p = Path(path)
    if p.suffix != ".toml" and not p.exists():
        raise ConfigError(str(p), "(file)", str(p),
                          "taisph evolve needs a system file with a composition per body (core_fraction, "
                          f"water_fraction); presets ({', '.join(available_presets())}) have none: start a "
                          "file with preset = NAME and [composition] core_fraction = ...")
    file = str(p)
    raw = read_toml(p)
    text = p.read_text()
    evolve = raw.pop("evolve", {})
    comp_defaults = raw.pop("composition", {})
    if not isinstance(evolve, dict):
        raise ConfigError(file, "evolve", evolve, "[evolve] must be a table")
    if not isinstance(comp_defaults, dict):
        raise ConfigError(file, "composition", comp_defaults, "[composition] must be a table")
    for k, v in comp_defaults.items():
        if k != "core_fraction":
            raise ConfigError(file, f"composition.{k}", v, "unknown key; [composition] has core_fraction "
                                                          "(water comes from the bodies or the disk)")
    default_core = (_fraction(file, "composition.core_fraction", comp_defaults["core_fraction"])
                    if "core_fraction" in comp_defaults else None)
    try:
        settings = EvolveSettings.model_validate(evolve)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(x) for x in err.get("loc", ()))
        msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        key = loc or msg.split(":")[0]
        value = evolve
        for part in key.split("."):
            value = value.get(part, err.get("input")) if isinstance(value, dict) else err.get("input")
        if err.get("type") == "extra_forbidden":
            msg = "unknown key"
        raise ConfigError(file, f"evolve.{key}", value, msg) from None

    explicit: dict[str, dict] = {}
    for i, b in enumerate(raw.get("bodies", []) if isinstance(raw.get("bodies"), list) else []):
        if isinstance(b, dict) and "core_fraction" in b:
            b = dict(b)
            core = _fraction(file, f"bodies[{i}].core_fraction", b.pop("core_fraction"))
            raw["bodies"][i] = b
            explicit[str(b.get("name"))] = {"core": core, "index": i, "water": "water_fraction" in b}
        elif isinstance(b, dict):
            explicit[str(b.get("name"))] = {"core": None, "index": i, "water": "water_fraction" in b}
    system = system_from_dict(raw, file)
    if not system.bodies:
        raise ConfigError(file, "bodies", [], "taisph evolve needs at least one body besides the star "
                                              "([[bodies]], a [disk] or a preset's)")
    if system.seed is None:  # a [disk] without a seed would differ at every load (and on --resume)
        raw["seed"] = settings.seed
        system = system_from_dict(raw, file)

    composition: dict[str, Composition] = {}
    for body in system.bodies:
        e = explicit.get(body.name)
        core = e["core"] if e is not None and e["core"] is not None else default_core
        water_given = e is None or e["water"]  # preset / disk bodies carry their water fraction
        if body.kind == "giant" and (core is None or not water_given):
            core = core if core is not None else 0.0
        elif core is None or not water_given:
            key = f"bodies[{e['index']}]" if e is not None else f"(body {body.name!r} of the preset/disk)"
            missing = "core_fraction" if core is None else "water_fraction"
            raise ConfigError(file, f"{key}.{missing}", None,
                              f"body {body.name!r} has no composition: give water_fraction and core_fraction "
                              "(or [composition] core_fraction for preset and disk bodies)")
        if core + body.water_fraction > 1.0 + 1e-12:
            raise ConfigError(file, f"{body.name}.core_fraction", core,
                              f"core_fraction + water_fraction = {core + body.water_fraction:g} > 1")
        composition[body.name] = Composition(body.water_fraction, core)
    return EvolveSystem(system, composition, settings, file, text)
