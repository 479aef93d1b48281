"""Planetary systems for the N-body hand-off: TOML system files, presets, validation.

A system file (units: a in au, angles in degrees, mass in kg, radius in m, density in kg/m^3)::

    name = "my system"
    preset = "early_disk"        # optional: start from a preset (taisph/nbody/presets/NAME.toml)
    seed = 7                     # optional: seed of everything random (the preset's disk), an integer >= 0
    remove = ["Saturn"]          # optional: drop bodies of the preset by name
    hz = [0.95, 1.37]            # optional: habitable zone in au (default: see below)

    [star]                       # overrides single keys of the preset's star
    mass = 1.9884e30
    luminosity = 0.7             # optional, in L_sun (scales the default habitable zone)

    [[bodies]]                   # a new body, or (same name as a preset body) an override of some keys
    name = "target"
    kind = "embryo"              # giant | embryo | planetesimal | body
    a = 1.0
    e = 0.02
    inc = 0.5
    Omega = 10.0
    omega = 20.0
    M = 30.0
    mass = 6e24
    radius = 6.4e6               # or leave out and give density (default 3000 kg/m^3)
    water_fraction = 1e-3

    [disk]                       # a seeded disk of embryos (see DiskSpec); keys override the preset's
    n = 10                       # 1 to MAX_DISK_BODIES (100,000)

    [collision]                  # where the SPH collision happens: the orbit of a body of the system
    body = "target"              # (it is replaced by the fragments) ...
    # ... or its own heliocentric elements: a, e, inc, Omega, omega, M

Semi-major axes (bodies and the disk's a_min, a_max) lie within (0, A_MAX_AU = 1e6 au]; the star's mass
within STAR_MASS_RANGE = [1e20, 1e33] kg.

**Habitable zone.**  Without ``hz`` it is Kasting et al.'s (1993) conservative zone of the present Sun,
0.95–1.37 au, scaled to the star's luminosity at equal stellar flux, d ∝ √(L/L_sun) (the dependence of
the flux limits on the stellar temperature is neglected); ``star.luminosity`` defaults to 1 L_sun only
for a star of 1 M_sun (±1 %): for any other mass give ``luminosity`` or ``hz``, the code does not guess
a mass–luminosity relation.  A young system's Sun was fainter (~0.7 L_sun): set ``luminosity`` if the
habitable zone should be that of the young star.

Orbital elements are heliocentric (primary: the star, mu = G (M_star + m)). Every mistake a user can
make raises :class:`taisph.errors.ConfigError` naming the file, the key (``bodies[2].e``) and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from taisph.config.loader import read_toml
from taisph.errors import ConfigError
from taisph.nbody.units import AU, M_SUN

PRESET_DIR = Path(__file__).with_name("presets")
DEFAULT_HZ = (0.95, 1.37)  # au, the present Sun (Kasting, Whitmire & Reynolds 1993, conservative limits)
DEFAULT_DENSITY = 3000.0  # kg/m^3
A_MAX_AU = 1.0e6           # largest semi-major axis taken (au; the Oort cloud reaches ~1e5 au)
STAR_MASS_RANGE = (1.0e20, 1.0e33)  # kg: from a 100-km asteroid to ~500 M_sun (a star of 1e-300 kg is 0 M_sun)
MAX_DISK_BODIES = 100_000  # a [disk] larger than this is refused (REBOUND's direct sum is O(n^2) per step)
TOP_LEVEL_KEYS = ("name", "preset", "seed", "remove", "hz", "star", "bodies", "disk", "collision")


def available_presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class StarSpec(_Strict):
    name: str = "Sun"
    mass: float  # kg
    radius: float  # m
    luminosity: float | None = None  # L_sun (nominal solar luminosity, IAU 2015 B3)

    @field_validator("mass", "radius", "luminosity")
    @classmethod
    def _positive(cls, v: float | None) -> float | None:
        if v is not None and not (v > 0 and math.isfinite(v)):
            raise ValueError("must be a positive finite number (mass in kg, radius in m, luminosity in L_sun)")
        return v

    @field_validator("mass")
    @classmethod
    def _mass_range(cls, v: float) -> float:
        if not (STAR_MASS_RANGE[0] <= v <= STAR_MASS_RANGE[1]):
            raise ValueError(f"the central body's mass must be within [{STAR_MASS_RANGE[0]:g}, "
                             f"{STAR_MASS_RANGE[1]:g}] kg (the N-body run counts masses in solar masses)")
        return v


def _check_elements(a: float | None, e: float | None, inc: float | None) -> None:
    if a is not None and not (0 < a <= A_MAX_AU):
        raise ValueError(f"a: the semi-major axis of a bound orbit must be within (0, {A_MAX_AU:g}] au")
    if e is not None and not (0 <= e < 1):
        raise ValueError("e: a bound orbit needs 0 <= e < 1")
    if inc is not None and not (0 <= inc <= 180):
        raise ValueError("inc: the inclination must be within [0, 180] degrees")


class BodySpec(_Strict):
    """One body on a bound heliocentric orbit."""

    name: str
    kind: Literal["giant", "embryo", "planetesimal", "body"] = "body"
    a: float  # au
    e: float = 0.0
    inc: float = 0.0  # deg
    Omega: float = 0.0  # deg
    omega: float = 0.0  # deg
    M: float = 0.0  # deg, mean anomaly
    mass: float  # kg
    radius: float | None = None  # m; from mass and density if not given
    density: float = DEFAULT_DENSITY  # kg/m^3
    water_fraction: float = 0.0

    @field_validator("a")
    @classmethod
    def _a(cls, v: float) -> float:
        if not (0 < v <= A_MAX_AU):
            raise ValueError(f"the semi-major axis of a bound orbit must be within (0, {A_MAX_AU:g}] au")
        return v

    @field_validator("e")
    @classmethod
    def _e(cls, v: float) -> float:
        if not (0 <= v < 1):
            raise ValueError("a bound orbit needs 0 <= e < 1")
        return v

    @field_validator("inc")
    @classmethod
    def _inc(cls, v: float) -> float:
        if not (0 <= v <= 180):
            raise ValueError("the inclination must be within [0, 180] degrees")
        return v

    @field_validator("mass")
    @classmethod
    def _mass(cls, v: float) -> float:
        if not (v >= 0 and math.isfinite(v)):
            raise ValueError("mass must be >= 0 (kg)")
        return v

    @field_validator("radius", "density")
    @classmethod
    def _pos(cls, v: float | None) -> float | None:
        if v is not None and not (v > 0 and math.isfinite(v)):
            raise ValueError("must be > 0 (radius in m, density in kg/m^3)")
        return v

    @field_validator("water_fraction")
    @classmethod
    def _wf(cls, v: float) -> float:
        if not (0 <= v <= 1):
            raise ValueError("the water mass fraction must be within [0, 1]")
        return v

    @model_validator(mode="after")
    def _fill_radius(self) -> BodySpec:
        if self.radius is None:
            if self.mass <= 0:
                raise ValueError("a massless body needs an explicit radius (m)")
            self.radius = (3.0 * self.mass / (4.0 * math.pi * self.density)) ** (1.0 / 3.0)
            if not math.isfinite(self.radius):   # a density so small that m / rho overflows
                raise ValueError(f"density: {self.density:g} kg/m^3 gives this body of {self.mass:g} kg an "
                                 "infinite radius; give a larger density or the radius (m)")
        return self

    @property
    def water_mass(self) -> float:
        return self.mass * self.water_fraction


class DiskSpec(_Strict):
    """A seeded disk of embryos: n bodies in annuli between a_min and a_max (au), each with the mass of
    its annulus for Sigma(a) = sigma_1au (a / au)^sigma_power (kg/m^2), water fraction from the step
    table ``water_steps`` = [[a_from, fraction], ...] (ascending a_from), e ~ U(0, e_max),
    inc ~ U(0, inc_max) deg, Omega, omega, M ~ U(0, 360) deg, radii from ``density``."""

    n: int = 20
    a_min: float = 0.5
    a_max: float = 4.0
    spacing: Literal["log", "linear"] = "log"
    sigma_1au: float = 80.0
    sigma_power: float = -1.5
    e_max: float = 0.01
    inc_max: float = 0.5
    density: float = DEFAULT_DENSITY
    water_steps: list[tuple[float, float]] = [(0.0, 1e-5), (2.0, 1e-3), (2.5, 0.05)]
    name_prefix: str = "embryo"
    kind: Literal["giant", "embryo", "planetesimal", "body"] = "embryo"

    @model_validator(mode="after")
    def _check(self) -> DiskSpec:
        if self.n < 1:
            raise ValueError("n: a disk needs at least one body")
        if self.n > MAX_DISK_BODIES:
            raise ValueError(f"n: at most {MAX_DISK_BODIES} bodies (the N-body run sums their gravity pair by "
                             "pair, O(n^2) per step)")
        if not (0 < self.a_min < self.a_max <= A_MAX_AU):
            raise ValueError(f"a_min, a_max: need 0 < a_min < a_max <= {A_MAX_AU:g} au (got {self.a_min}, "
                             f"{self.a_max})")
        if not (0 <= self.e_max < 1) or not (0 <= self.inc_max <= 180):
            raise ValueError("e_max must be within [0, 1) and inc_max within [0, 180] deg")
        self.e_max += 0.0       # -0.0 -> 0.0: numpy's uniform(0, -0.0) refuses a "negative" width
        self.inc_max += 0.0
        if not self.sigma_1au > 0:
            raise ValueError("sigma_1au: the surface density at 1 au must be > 0 (kg/m^2)")
        if not self.density > 0:
            raise ValueError("density: must be > 0 (kg/m^3)")
        masses = self.annulus_masses()
        bad = np.flatnonzero(~(np.isfinite(masses) & (masses > 0)))
        if bad.size:
            k = int(bad[0])
            lo, hi = self.edges()[k:k + 2]
            raise ValueError(f"sigma_power: Sigma(a) = sigma_1au (a / au)^sigma_power gives annulus {k} "
                             f"({lo:.6g}-{hi:.6g} au) a mass of {masses[k]:.3g} kg; every annulus needs a finite "
                             "mass > 0")
        steps = [s[0] for s in self.water_steps]
        fractions_ok = all(0 <= f <= 1 for _, f in self.water_steps)
        if not self.water_steps or steps != sorted(steps) or not fractions_ok:
            raise ValueError("water_steps must be [[a_from, fraction], ...] with ascending a_from and "
                             "fractions within [0, 1]")
        return self

    def edges(self) -> np.ndarray:
        """The n + 1 annulus edges (au)."""
        if self.spacing == "log":
            return np.geomspace(self.a_min, self.a_max, self.n + 1)
        return np.linspace(self.a_min, self.a_max, self.n + 1)

    def annulus_masses(self) -> np.ndarray:
        """M_k = int 2 pi a Sigma(a) da over annulus k = 2 pi Sigma_1 au^2 int s^(1+p) ds (s = a / au), kg;
        inf or nan where the power overflows (the validator refuses those)."""
        edges = self.edges()
        lo, hi = edges[:-1], edges[1:]
        p2 = self.sigma_power + 2.0
        with np.errstate(all="ignore"):
            integral = (hi**p2 - lo**p2) / p2 if abs(p2) > 1e-12 else np.log(hi / lo)
            return 2.0 * math.pi * self.sigma_1au * AU**2 * integral

    def bodies(self, seed: int | None) -> list[dict[str, Any]]:
        """The disk's bodies as body dicts (reproducible for a given seed)."""
        rng = np.random.default_rng(seed)
        edges = self.edges()
        masses = self.annulus_masses()
        out = []
        width = len(str(self.n - 1))
        for k in range(self.n):
            lo, hi = edges[k], edges[k + 1]
            mass = masses[k]
            a = float(np.sqrt(lo * hi) if self.spacing == "log" else 0.5 * (lo + hi))
            wf = [f for a0, f in self.water_steps if a >= a0]
            out.append({
                "name": f"{self.name_prefix}_{k:0{max(width, 2)}d}", "kind": self.kind, "a": a,
                "e": float(rng.uniform(0.0, self.e_max)), "inc": float(rng.uniform(0.0, self.inc_max)),
                "Omega": float(rng.uniform(0.0, 360.0)), "omega": float(rng.uniform(0.0, 360.0)),
                "M": float(rng.uniform(0.0, 360.0)), "mass": float(mass), "density": self.density,
                "water_fraction": float(wf[-1] if wf else 0.0),
            })
        return out


class CollisionOrbit(_Strict):
    """Where the SPH collision sits in the system: ``body`` (its orbit; the body is replaced by the
    fragments) or heliocentric elements (a in au, angles in degrees)."""

    body: str | None = None
    a: float | None = None
    e: float = 0.0
    inc: float = 0.0
    Omega: float = 0.0
    omega: float = 0.0
    M: float = 0.0

    @model_validator(mode="after")
    def _one_of(self) -> CollisionOrbit:
        if (self.body is None) == (self.a is None):
            raise ValueError("give either body = NAME or the orbit's elements (a, e, inc, Omega, omega, M)")
        _check_elements(self.a, self.e, self.inc)
        return self

    def elements(self, system: SystemSpec) -> dict[str, float]:
        """(a, e, inc, Omega, omega, M) in au and degrees, from the body of ``system`` if ``body``."""
        if self.body is not None:
            b = system.body(self.body)
            return {k: getattr(b, k) for k in ("a", "e", "inc", "Omega", "omega", "M")}
        return {k: getattr(self, k) for k in ("a", "e", "inc", "Omega", "omega", "M")}


@dataclass
class SystemSpec:
    """A validated planetary system (see module doc for units)."""

    name: str
    star: StarSpec
    bodies: list[BodySpec]
    collision: CollisionOrbit | None = None
    hz: tuple[float, float] = DEFAULT_HZ
    seed: int | None = None
    source: str = ""
    presets: list[str] = field(default_factory=list)

    def body(self, name: str) -> BodySpec:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    @property
    def names(self) -> list[str]:
        return [b.name for b in self.bodies]


# --------------------------------------------------------------------------------------------------
# loading


def _reason(err: dict) -> str:
    msg = str(err.get("msg", "invalid"))
    if err.get("type") == "extra_forbidden":
        return "unknown key"
    if err.get("type") == "missing":
        return "required key is missing"
    return msg.removeprefix("Value error, ")


def _raise_validation(exc: ValidationError, file: str | None, prefix: str, data: dict,
                      origins: dict[str, tuple[str | None, str]] | None = None,
                      field_files: dict[str, str] | None = None) -> None:
    """Turn the first pydantic error into a ConfigError naming file, key and value.

    Errors of a whole-model check name their key as "key: reason" (first key of "k1, k2: reason").
    ``origins`` maps a key to the (file, key prefix) that set it (bodies merged over presets);
    ``field_files`` maps a key to the file that set it (star, disk).
    """
    err = exc.errors()[0]
    loc = [str(p) for p in err.get("loc", ())]
    reason = _reason(err)
    if not loc and ": " in reason:
        head, rest = reason.split(": ", 1)
        first = head.split(",")[0].strip()
        if first in data:
            loc, reason = [first], rest if "," not in head else reason
    key = loc[0] if loc else ""
    if origins and key in origins:
        file, prefix = origins[key]
    elif origins and "" in origins:
        file, prefix = origins[""]
    if field_files and key in field_files:
        file = field_files[key]
    full_key = f"{prefix}.{'.'.join(loc)}" if loc else prefix
    value = data.get(key, err.get("input")) if loc else data
    raise ConfigError(file, full_key.lstrip("."), value, reason) from None


def _read_toml(path: Path) -> dict:
    """A system file as a dict (the scenario loader's reader: missing file and bad TOML name the file)."""
    return read_toml(path)


@dataclass
class _Merged:
    name: str = ""
    star: dict = field(default_factory=dict)
    star_origin: dict = field(default_factory=dict)
    ops: list = field(default_factory=list)  # ("body", dict, file, key) or ("remove", name, file, key)
    disk: dict | None = None
    disk_origin: dict = field(default_factory=dict)
    collision: dict | None = None
    collision_file: str | None = None
    hz: Any = None
    hz_file: str | None = None
    seed: int | None = None
    presets: list = field(default_factory=list)


def _resolve(raw: dict, file: str, chain: tuple[str, ...]) -> _Merged:
    for key, value in raw.items():
        if key not in TOP_LEVEL_KEYS:
            raise ConfigError(file, key, value, f"unknown key; a system file has {', '.join(TOP_LEVEL_KEYS)}")
    merged = _Merged()
    preset = raw.get("preset")
    if preset is not None:
        if not isinstance(preset, str) or preset not in available_presets():
            raise ConfigError(file, "preset", preset,
                              f"unknown preset; available: {', '.join(available_presets())}")
        if preset in chain:
            raise ConfigError(file, "preset", preset, f"presets include each other: {' -> '.join(chain)}")
        ppath = PRESET_DIR / f"{preset}.toml"
        merged = _resolve(_read_toml(ppath), str(ppath), (*chain, preset))
        merged.presets.append(preset)
    merged.name = str(raw.get("name", merged.name or Path(file).stem))
    if "seed" in raw:
        if not isinstance(raw["seed"], int) or isinstance(raw["seed"], bool) or raw["seed"] < 0:
            raise ConfigError(file, "seed", raw["seed"], "the seed must be an integer >= 0 (numpy's generators)")
        merged.seed = raw["seed"]
    for key in ("star", "disk", "collision"):
        table = raw.get(key)
        if table is not None and not isinstance(table, dict):
            raise ConfigError(file, key, table, f"[{key}] must be a table")
    if "star" in raw:
        merged.star.update(raw["star"])
        merged.star_origin.update({k: file for k in raw["star"]})
    if "disk" in raw:
        merged.disk = {**(merged.disk or {}), **raw["disk"]}
        merged.disk_origin.update({k: file for k in raw["disk"]})
    if "collision" in raw:
        merged.collision, merged.collision_file = dict(raw["collision"]), file
    if "hz" in raw:
        merged.hz, merged.hz_file = raw["hz"], file
    removes = raw.get("remove", [])
    if not isinstance(removes, list) or not all(isinstance(r, str) for r in removes):
        raise ConfigError(file, "remove", removes, "remove must be a list of body names")
    for i, name in enumerate(removes):
        merged.ops.append(("remove", name, file, f"remove[{i}]"))
    bodies = raw.get("bodies", [])
    if not isinstance(bodies, list):
        raise ConfigError(file, "bodies", bodies, "bodies must be an array of tables ([[bodies]])")
    for i, b in enumerate(bodies):
        if not isinstance(b, dict):
            raise ConfigError(file, f"bodies[{i}]", b, "each body must be a table")
        if not isinstance(b.get("name"), str) or not b["name"]:
            raise ConfigError(file, f"bodies[{i}].name", b.get("name"), "every body needs a name")
        merged.ops.append(("body", b, file, f"bodies[{i}]"))
    return merged


def load_system(path_or_preset: str | Path) -> SystemSpec:
    """A :class:`SystemSpec` from a system file (TOML) or a preset name (``available_presets()``)."""
    p = Path(path_or_preset)
    if isinstance(path_or_preset, Path) or p.suffix == ".toml" or p.exists():
        file, raw = str(p), _read_toml(p)
    else:
        name = str(path_or_preset)
        if name not in available_presets():
            raise ConfigError(None, "preset", name,
                              f"unknown preset; available: {', '.join(available_presets())}")
        file = str(PRESET_DIR / f"{name}.toml")
        raw = _read_toml(Path(file))
    return _build(raw, file)


def _build(raw: dict, file: str) -> SystemSpec:
    m = _resolve(raw, file, (Path(file).stem,))

    if not m.star:
        raise ConfigError(file, "star", None, "a system needs a [star] table (mass in kg, radius in m)")
    try:
        star = StarSpec.model_validate(m.star)
    except ValidationError as exc:
        _raise_validation(exc, file, "star", m.star, field_files=m.star_origin)

    # bodies: the disk's first, then the explicit entries and removals in file order (presets first)
    entries: dict[str, dict] = {}
    origins: dict[str, dict[str, tuple[str | None, str]]] = {}
    if m.disk is not None:
        try:
            disk = DiskSpec.model_validate(m.disk)
        except ValidationError as exc:
            _raise_validation(exc, file, "disk", m.disk, field_files=m.disk_origin)
        for b in disk.bodies(m.seed):
            entries[b["name"]] = b
            origins[b["name"]] = {"": (m.disk_origin.get("n", file), f"disk -> {b['name']}")}
    for kind, item, ofile, okey in m.ops:
        if kind == "remove":
            if item not in entries:
                raise ConfigError(ofile, okey, item,
                                  f"no body of that name to remove; bodies: {list(entries)}")
            del entries[item], origins[item]
        else:
            name = item["name"]
            if name in entries:
                entries[name] = {**entries[name], **item}
            else:
                entries[name] = dict(item)
                origins[name] = {"": (ofile, okey)}
            origins[name].update({k: (ofile, okey) for k in item})
    bodies = []
    for name, data in entries.items():
        try:
            bodies.append(BodySpec.model_validate(data))
        except ValidationError as exc:
            _raise_validation(exc, None, "", data, origins[name])

    collision = None
    if m.collision is not None:
        try:
            collision = CollisionOrbit.model_validate(m.collision)
        except ValidationError as exc:
            _raise_validation(exc, m.collision_file, "collision", m.collision)
        if collision.body is not None and collision.body not in entries:
            raise ConfigError(m.collision_file, "collision.body", collision.body,
                              f"no body of that name in the system; bodies: {list(entries)}")
    if star.luminosity is not None:
        hz = (DEFAULT_HZ[0] * math.sqrt(star.luminosity), DEFAULT_HZ[1] * math.sqrt(star.luminosity))
    elif abs(star.mass / M_SUN - 1.0) <= 0.01 or m.hz is not None:
        hz = DEFAULT_HZ
    else:
        raise ConfigError(m.star_origin.get("mass", file), "star.mass", star.mass,
                          f"a star of {star.mass / M_SUN:.3g} M_sun: the default habitable zone "
                          f"({DEFAULT_HZ[0]}-{DEFAULT_HZ[1]} au) is the Sun's; give star.luminosity "
                          "(in L_sun) or hz = [inner, outer] (au)")
    if m.hz is not None:
        ok = (isinstance(m.hz, list) and len(m.hz) == 2 and all(isinstance(v, int | float) for v in m.hz)
              and 0 < m.hz[0] < m.hz[1])
        if not ok:
            raise ConfigError(m.hz_file, "hz", m.hz, "hz must be [inner, outer] in au with 0 < inner < outer")
        hz = (float(m.hz[0]), float(m.hz[1]))
    if star.name in entries:
        raise ConfigError(file, "star.name", star.name, "the star and a body have the same name")
    return SystemSpec(name=m.name, star=star, bodies=bodies, collision=collision, hz=hz, seed=m.seed,
                      source=file, presets=m.presets)


def system_from_dict(data: dict, file: str = "<dict>") -> SystemSpec:
    """Like :func:`load_system` for an in-memory dict laid out like a system file (scripts, tests)."""
    return _build(data, file)
