"""The scenario schema: every key of a scenario file, its type, default, unit and meaning.

Unknown keys are errors (``extra="forbid"``), so a misspelt key never passes silently; non-finite
numbers are rejected.  Types are strict (pydantic ``strict=True``): a number is a TOML integer or
float (an integer is accepted where a float is expected), never a string or a boolean (``dim = true``
is an error, not 1D); a whole number is a TOML integer.  The README's "Scenario file" section documents the same keys.
"""

from __future__ import annotations

from typing import Any, Literal, Union, get_args, get_origin

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    PositiveInt,
    field_validator,
    model_validator,
)

from taisph.config.pipeline import PipelineConfig


def _takes_bool(annotation: Any) -> bool:
    """Whether a field of this annotation may hold a boolean (bool itself, Any, or a union with one)."""
    if annotation is bool or annotation is Any:
        return True
    if get_origin(annotation) is Union or type(annotation).__name__ == "UnionType":
        return any(_takes_bool(a) for a in get_args(annotation))
    return get_origin(annotation) is dict


def _has_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    return isinstance(value, list) and any(_has_bool(v) for v in value)


def reject_booleans(model: type[BaseModel], name: str, value: Any) -> Any:
    """A boolean where a number (or a literal such as ``dim``) is expected is an error: pydantic's strict
    mode still takes ``True`` for ``Literal[1, 2, 3]`` (``True == 1``)."""
    field = model.model_fields.get(name)
    if field is not None and _has_bool(value) and not _takes_bool(field.annotation):
        raise ValueError("must be a number or a string, not a boolean")
    return value


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True, strict=True)

    @field_validator("*", mode="before")
    @classmethod
    def _no_booleans(cls, value: Any, info) -> Any:
        return reject_booleans(cls, info.field_name, value)


#: most outputs a run may ask for (end_time / output_interval): each is a snapshot file and an XDMF entry
MAX_OUTPUTS = 100_000


class SimulationConfig(_Strict):
    name: str = "run"
    dim: Literal[1, 2, 3]
    end_time: PositiveFloat                       # s
    output_interval: PositiveFloat | None = None  # s; default end_time/10
    max_steps: PositiveInt = 10**9
    seed: int = Field(1, ge=0, lt=2**62)          # numpy generators take seeds >= 0; int64 in files

    @field_validator("name")
    @classmethod
    def _name(cls, name: str) -> str:
        # the default run directory is runs/<name>: one plain directory name, nothing outside runs/
        bad = [c for c in name if c in '/\\\0:' or not c.isprintable()]
        if not name.strip() or name in (".", "..") or bad or len(name.encode("utf-8", "surrogateescape")) > 200:
            raise ValueError(f"@simulation.name@{name}@must be a plain directory name (no '/', '\\', ':', "
                             "control characters, '.' or '..'; at most 200 bytes)")
        return name

    @model_validator(mode="after")
    def _outputs(self) -> SimulationConfig:
        if self.output_interval is not None and self.end_time / self.output_interval > MAX_OUTPUTS:
            n = self.end_time / self.output_interval
            raise ValueError(f"@simulation.output_interval@{self.output_interval}@asks for {n:.3g} outputs "
                             f"(end_time {self.end_time} / output_interval); at most {MAX_OUTPUTS:,}")
        return self


class RuntimeConfig(_Strict):
    arch: Literal["cpu", "gpu", "cuda", "vulkan", "metal"] = "cpu"
    precision: Literal["f64", "f32"] = "f64"
    threads: PositiveInt | None = None


class ViscosityConfig(_Strict):
    alpha: float = Field(1.0, ge=0.0)
    beta: float = Field(2.0, ge=0.0)


class ArtificialStressConfig(_Strict):
    enabled: bool = False
    epsilon: float = Field(0.3, ge=0.0)
    n: float = Field(4.0, gt=0.0)


class SphConfig(_Strict):
    kernel: Literal["cubic_spline", "wendland_c2", "wendland_c4", "wendland_c6"] = "cubic_spline"
    density: Literal["continuity", "summation"] = "continuity"
    tensorial_correction: bool = False
    xsph: float = Field(0.0, ge=0.0, le=1.0)
    sml: Literal["constant", "density", "evolve"] = "constant"
    sml_factor: PositiveFloat = 1.3          # h = sml_factor (m/ρ)^(1/d) in mode "density" and at set-up
    sml_min: PositiveFloat | None = None     # m
    sml_max: PositiveFloat | None = None     # m
    neighbour_skin: float = Field(0.1, ge=0.0, le=1.0)   # Verlet skin of the neighbour list, in units of 2h
    viscosity: ViscosityConfig = ViscosityConfig()
    artificial_stress: ArtificialStressConfig = ArtificialStressConfig()


class IntegratorConfig(_Strict):
    scheme: Literal["rk2_adaptive", "predictor_corrector", "leapfrog"] = "rk2_adaptive"
    courant: float = Field(0.3, gt=0.0, le=1.0)
    force_factor: float = Field(0.3, gt=0.0, le=1.0)
    rate_fraction: float = Field(0.1, gt=0.0, le=1.0)
    rtol: PositiveFloat = 1e-3              # embedded error tolerance (rk2_adaptive)
    dt_initial: PositiveFloat | None = None
    dt_max: PositiveFloat | None = None
    dt_min: PositiveFloat = 1e-30
    # a run stops (StateError, state kept) when the stable step falls below dt_collapse x end_time: a step
    # that small means 10^12 steps to the end, i.e. the state has gone bad (0 switches the check off)
    dt_collapse: float = Field(1e-12, ge=0.0, lt=1.0)
    reorder_interval: PositiveInt = 25       # steps between memory reorderings of the particles


class GravityConfig(_Strict):
    enabled: bool = False
    method: Literal["tree", "direct"] = "tree"
    theta: float = Field(0.6, gt=0.0, le=1.5)    # group walk: RMS force error <= pytreegrav at 0.5
    quadrupole: bool = True
    # full tree build every this many force evaluations, refits in between (skin-checked); > 1 is faster,
    # but a run resumed from a checkpoint rebuilds at once and then differs from the straight run at
    # round-off level (README)
    rebuild_interval: PositiveInt = 1
    # arithmetic of the tree walk's interactions (lists and local expansions): "f32" sums them in single
    # precision (10-25 % faster walks, round-off ~1e-7 of the largest force, far below the tree's
    # 1e-4 ... 1e-3 error; pair forces then opposite only to that round-off; see README)
    interaction_precision: Literal["f64", "f32"] = "f64"
    G: PositiveFloat = 6.674e-11
    softening: Literal["kernel", "plummer"] = "kernel"
    eps: float = Field(0.0, ge=0.0)


class BodyConfig(_Strict):
    name: str | None = None
    material: str
    shape: dict[str, Any]
    spacing: PositiveFloat | None = None       # m; default setup.spacing × spacing_factor
    spacing_factor: PositiveFloat = 1.0
    n_particles: PositiveInt | None = None     # alternative to spacing
    lattice: Literal["cubic", "hcp"] = "cubic"
    center: list[float] | None = None          # m
    velocity: list[float] | None = None        # m/s
    spin: list[float] | float | None = None    # rad/s (vector in 3D, scalar in 2D)
    velocity_gradient: list[list[float]] | None = None  # 1/s, dim x dim: v += G (x - x_com) (a strain rate)
    rotation: list[float] | None = None        # Euler angles, degrees
    rho: PositiveFloat | None = None           # kg/m^3, default the material's rho0
    u: float = 0.0                             # J/kg
    pressure: float | None = None              # Pa, ideal gas only: sets u = p/((γ−1)ρ)
    sml_factor: PositiveFloat | None = None    # h = sml_factor × spacing; default sph.sml_factor
    layers: list[dict[str, Any]] | None = None
    flaws: bool = True                         # draw Weibull flaws (materials with strength and k, m > 0)
    weibull_k: PositiveFloat | None = None     # m^-dim, overrides the material's Weibull k for this body
    weibull_m: PositiveFloat | None = None     # overrides the material's Weibull m for this body
    n_flaws: PositiveInt | None = None         # minimum number of flaws (default N ln N)
    density_exponent: float | None = None      # sphere: radial stretch to rho ∝ r^a (Evrard: -1)
    hydrostatic: bool = False                  # sphere, 3D, gravity: on the hydrostatic profile of its EOS
    water_tracer: float | None = Field(None, ge=0.0, lt=1.0)  # mass fraction of sub-resolution water (tracer)


class EnergyDepositConfig(_Strict):
    energy: PositiveFloat                      # J (per unit length in 2D, per unit area in 1D)
    center: list[float]
    radius: PositiveFloat | None = None        # m; default: the kernel support of the nearest particle


class PointMassConfig(_Strict):
    """``[[point_masses]]``: a gravitating point mass (3D, needs ``gravity.enabled``)."""

    name: str | None = None
    mass: PositiveFloat                       # kg
    position: list[float]                     # m
    velocity: list[float] | None = None       # m/s
    softening: float = Field(0.0, ge=0.0)     # Plummer length, m


class SetupConfig(_Strict):
    spacing: PositiveFloat | None = None       # m, default particle spacing of every body
    allow_overlap: bool = False


class ImpactConfig(_Strict):
    """``[impact]``: place ``projectile`` and ``target`` (body names) on a collision course, in the
    centre-of-mass frame (see :func:`taisph.setup.impact.impact_geometry`).  The relative velocity points
    along +x; the projectile starts on the -x side, offset along +y by the impact parameter."""

    projectile: str
    target: str
    speed: float = Field(ge=0.0)                           # m/s, relative speed at contact
    angle_deg: float | None = None                         # degrees in [0, 90) from the line of centres
    impact_parameter: float | None = Field(None, ge=0.0)   # m, alternative to angle_deg
    separation: float = Field(0.0, ge=0.0)                 # m, surface gap along the line of flight

    @field_validator("angle_deg")
    @classmethod
    def _angle(cls, a: float | None) -> float | None:
        if a is not None and not 0.0 <= a < 90.0:
            raise ValueError(f"@impact.angle_deg@{a}@must be in [0, 90) degrees (0 = head-on)")
        return a


class RelaxConfig(_Strict):
    """``[relax]``: damped relaxation before t = 0 (:func:`taisph.setup.relax.relax`): v <- v (1 - damping)
    after every step until settled (max |v| < v_tol v_ref, E_kin < ekin_tol ½ M v_ref²) or max_steps."""

    enabled: bool = True
    damping: float = Field(0.05, gt=0.0, lt=1.0)   # fraction of the velocity removed per step
    max_steps: PositiveInt = 2000
    max_time: PositiveFloat | None = None        # s, simulated relaxation time limit
    v_tol: PositiveFloat = 0.05                  # of v_ref = min(c, |W|/(M c)), c the mean sound speed
    ekin_tol: PositiveFloat = 1e-3               # of ½ M v_ref²
    min_steps: PositiveInt = 20
    window: PositiveFloat = 1.0                  # settled over the last window x 2R/c of time
    per_body: bool = False                       # relax each body alone in its own frame, before [impact] places it


class MaterialOverride(BaseModel):
    """``[materials.NAME]``: ``library = "basalt"`` picks a library entry; any other key overrides it."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)
    library: str | None = None


class Scenario(_Strict):
    simulation: SimulationConfig
    runtime: RuntimeConfig = RuntimeConfig()
    sph: SphConfig = SphConfig()
    integrator: IntegratorConfig = IntegratorConfig()
    gravity: GravityConfig = GravityConfig()
    setup: SetupConfig = SetupConfig()
    materials: dict[str, MaterialOverride] = {}
    bodies: list[BodyConfig] = Field(min_length=1)
    energy_deposits: list[EnergyDepositConfig] = []
    point_masses: list[PointMassConfig] = []
    impact: ImpactConfig | None = None
    relax: RelaxConfig | None = None
    pipeline: PipelineConfig | None = None

    @field_validator("bodies")
    @classmethod
    def _names(cls, bodies: list[BodyConfig]) -> list[BodyConfig]:
        for i, b in enumerate(bodies):
            if b.name is None:
                b.name = f"body{i}"
        return bodies

    @model_validator(mode="after")
    def _vectors(self) -> Scenario:
        d = self.simulation.dim
        for i, b in enumerate(self.bodies):
            for key in ("center", "velocity"):
                val = getattr(b, key)
                if val is not None and len(val) != d:
                    raise ValueError(f"@bodies.{i}.{key}@{val}@must have {d} components (simulation.dim)")
            g = b.velocity_gradient
            if g is not None and (len(g) != d or any(len(row) != d for row in g)):
                raise ValueError(f"@bodies.{i}.velocity_gradient@{g}@must be a {d} x {d} matrix "
                                 "(simulation.dim)")
            planet_m = b.shape.get("type") == "planet" and "particle_mass" in b.shape   # sets the count
            if b.spacing is None and b.n_particles is None and self.setup.spacing is None and not planet_m:
                raise ValueError(f"@bodies.{i}.spacing@None@give bodies.{i}.spacing, "
                                 "bodies.{i}.n_particles or setup.spacing")
        for i, e in enumerate(self.energy_deposits):
            if len(e.center) != d:
                raise ValueError(f"@energy_deposits.{i}.center@{e.center}@must have {d} components")
        if self.impact is not None:
            self._check_impact()
        return self

    def _check_impact(self) -> None:
        imp = self.impact
        names = [b.name for b in self.bodies]
        for key in ("projectile", "target"):
            name = getattr(imp, key)
            if name not in names:
                raise ValueError(f"@impact.{key}@{name}@no body of that name; bodies are {names}")
            b = self.bodies[names.index(name)]
            for k in ("center", "velocity"):
                if getattr(b, k) is not None:
                    raise ValueError(f"@bodies.{names.index(name)}.{k}@{getattr(b, k)}@is set by [impact] "
                                     f"for the {key}; remove it (spin is kept)")
        if imp.projectile == imp.target:
            raise ValueError(f"@impact.target@{imp.target}@must differ from impact.projectile")
        if imp.angle_deg is not None and imp.impact_parameter is not None:
            raise ValueError(f"@impact.impact_parameter@{imp.impact_parameter}@give angle_deg or "
                             "impact_parameter, not both")
        oblique = (imp.angle_deg or 0.0) != 0.0 or (imp.impact_parameter or 0.0) != 0.0
        if self.simulation.dim == 1 and oblique:
            raise ValueError(f"@impact.angle_deg@{imp.angle_deg}@only head-on impacts exist in 1D")
