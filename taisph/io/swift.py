"""SWIFT planetary interchange: initial conditions out, snapshots in (writer and reader of the format).

SWIFT (Schaller et al. 2024, MNRAS 530, 2378) with its planetary hydrodynamics and equations of state
(Kegerreis et al. 2019, MNRAS 487, 5029) reads GADGET-2-style HDF5 initial conditions and writes
snapshots of the same layout.  The facts below are taken from SWIFT's source (``src/single_io.c``
``read_ic_single``, ``src/common_io.c`` ``io_read_unit_system``/``io_write_unit_system``,
``src/hydro/Planetary/hydro_io.h``, ``src/equation_of_state/planetary/equation_of_state.h`` and
``tillotson.h``, ``src/kernel_hydro.h``) and from the IC writer its planetary examples use (WoMa's
``save_particle_data``).

Initial conditions (:func:`write_swift_ics`, :func:`scene_to_swift`; ``taisph export-swift``)
-------------------------------------------------------------------------------------------------

* ``Header`` attributes: ``BoxSize`` (3 values), ``NumPart_ThisFile``, ``NumPart_Total``,
  ``NumPart_Total_HighWord`` (6 particle types, gas = type 0), ``MassTable`` (zeros: every particle
  has its own mass), ``Flag_Entropy_ICs`` = 0 (the thermal variable is the specific internal energy),
  ``Dimension``, ``NumFilesPerSnapshot`` = 1, ``Time`` = 0; ``RuntimePars/PeriodicBoundariesOn`` = 0.
* ``Units`` attributes ``Unit mass in cgs (U_M)``, ``Unit length in cgs (U_L)``, ``Unit time in cgs
  (U_t)``, ``Unit current in cgs (U_I)``, ``Unit temperature in cgs (U_T)``: the file's unit system
  (SWIFT converts from it to its internal units on reading).  ``units``: ``"SI"`` (default: kg, m, s;
  values are stored unconverted, so a write -> read round trip is exact), ``"cgs"``, ``"planetary"``
  (10^24 kg, 10^6 m, 1 s, the units of SWIFT's planetary examples) or ``"earth"`` (M_E = 5.9724e24 kg,
  R_E = 6.371e6 m, 1 s).
* ``PartType0``: ``Coordinates``, ``Velocities`` (N x 3; a 1D or 2D scene is padded with zeros, as SWIFT
  always reads three components), ``Masses``, ``SmoothingLengths``, ``InternalEnergies``, ``Densities``,
  ``ParticleIDs`` (uint64), ``MaterialIDs`` (int32), all floats stored as float64 (SWIFT converts to
  its own precision on reading), plus the singular names SWIFT's reader asks for since July 2024
  (``SmoothingLength``, ``InternalEnergy``, ``Density``) as hard links to the same datasets.
* Positions are shifted by half the box, so the scene's origin sits at the box centre (SWIFT wants
  0 <= x < BoxSize); the reader subtracts the same shift.  Default box: 50 times the largest distance
  of a particle from the origin (SWIFT's DemoImpact uses 100 R_E for Earth-size bodies), or ``box_size``.
  Because of this shift positions come back to within one rounding of ``x + BoxSize/2`` (|Δx| <=
  2^-52 BoxSize); velocities, masses, internal energies, densities, ids and material ids come back
  bit for bit in SI units.
* Smoothing length: taisph's kernels have support 2h; SWIFT's h is the kernel's "standard" length
  with support γ h (γ from ``src/kernel_hydro.h``, e.g. 1.825742 for the cubic spline in 3D).  The IC
  holds h_SWIFT = 2 h / γ for the scenario's kernel, the same support radius (SWIFT then iterates h to
  its own neighbour number anyway) and records γ as ``HydroScheme/Kernel gamma``, where SWIFT's
  snapshots have it; the reader converts back with it (else with the cubic spline's γ for the file's
  dimension).

Material ids (SWIFT: ``material_ID = type_ID * 100 + unit_ID``)
---------------------------------------------------------------

======  =======================  ==========================================  =====
SWIFT   SWIFT name               taisph material                              water
======  =======================  ==========================================  =====
0       idg_def (ideal gas)      any ``ideal_gas`` material in SI units (1)
100     Til_iron                 ``iron`` (Tillotson, Melosh 1989)
101     Til_granite              ``granite`` (Tillotson, Melosh 1989)
102     Til_water                ``water`` (Tillotson, Melosh 1989) (2)       yes
103     Til_basalt               ``basalt`` (Tillotson, Benz & Asphaug 1999)
104     Til_ice                  none (ρ0 = 1293 kg/m^3 set; taisph ``ice``    yes
                                 is Benz & Asphaug's 917 kg/m^3 set)
190-199 Til_custom_0..9          written: any other SI Tillotson material (4);
                                 read: ``swift_Til_custom_K`` or as told
200     HM80_HHe                 none (read: ``swift_HM80_HHe``)
201     HM80_ice (H2O-CH4-NH3)   none (read: ``swift_HM80_ice``) (3)
202     HM80_rock                none (read: ``swift_HM80_rock``)
300     SESAME_iron (2140)       ``iron_sesame``
301     SESAME_basalt (7530)     ``basalt_sesame``
302     SESAME_water (7154)      ``water_sesame``                             yes
303     SS08_water               none (read: ``swift_SS08_water``)            yes
304     AQUA                     ``water_aqua``                               yes
305-307 CMS19_H, CMS19_He,       none (read: ``swift_CMS19_H`` ...)
        CD21_HHe
400     ANEOS_forsterite         ``forsterite_aneos``
401     ANEOS_iron               ``iron_aneos``
402     ANEOS_Fe85Si15           ``fe85si15_aneos``
900-909 custom_0..9              none (read: ``swift_custom_K``)
======  =======================  ==========================================  =====

A Tillotson material is mapped by its constants, not its name: ρ0, A, B, E0, E_iv, E_cv, a, b, α, β must
equal one of SWIFT's built-in sets (to SWIFT's float32 storage, relative 1e-6), whatever the scenario
calls the material (a ``[materials.X]`` alias of ``basalt`` maps to 103).  (4) Any other Tillotson
material (taisph's ``ice``, ``dunite``, ``nylon``, a changed constant) gets the next custom Tillotson id
(190, 191, ... up to 199) and the parameter file SWIFT's ``set_Til_custom`` reads, ``OUT_Til_custom_K.txt``
beside the IC file (:func:`write_til_custom`: η_min = η_zero = 0 as in taisph, P_min = taisph's p_min,
C_V from SWIFT's nearest built-in set: SWIFT uses C_V only for temperatures); the export prints the
``EoS:`` lines that load it, and ``read_swift(..., names={190: ("ice", True)})`` (``taisph fragments
--swift-material 190=ice``) names it again in a snapshot.  A tabulated material is mapped by its library
name (the WoMa/SWIFT tables).  Anything else — Murnaghan (e.g. ``rubber``), a porous material (SWIFT has
no p-α porosity), a dimensionless test material — is refused: one line naming the body (or layer) key
and the material, exit status 2.
(1) SWIFT's ideal gas takes γ from its configure option ``--with-adiabatic-index`` (default 5/3): the
export says which γ the material has.  (2) SWIFT adds a cut of the pressure of expanded water
(η_zero = 0.875, η_min = 0.925) that taisph's Tillotson lacks.  (3) a water-ice-ammonia-methane mix,
not counted as water.  Unknown ids read as ``swift_id_N``, not water.

What SWIFT's planetary hydrodynamics does not have, and the export says so: material strength, damage
and flaws (a solid becomes a fluid), and tension in Tillotson materials (SWIFT floors the pressure at
P_min = 0.01 Pa in its built-in Tillotson sets, taisph at the material's ``p_min``).

Checked with SWIFT itself (2026.04, git 8a8f0d79, ``--with-hydro=planetary
--with-equation-of-state=planetary``): ICs exported in SI and in ``planetary`` units, with built-in ids
(basalt 103, iron 100) and a custom one (ice 190), are read and run (self-gravity, 100-300 s); its
snapshots, in Earth units, read back with the IC's positions (3e-15), masses (float32, 2e-8) and
internal energies, and the run's mass and momentum (1.3e-7) — ``tests/data/swift`` holds one such run.

Snapshots (:func:`read_swift`; ``taisph fragments SNAPSHOT.hdf5``)
------------------------------------------------------------------

A SWIFT snapshot stores every dataset in the unit system of its ``Units`` group (``InternalCodeUnits``
holds the code's internal one; both have the attributes above), each dataset with its ``U_M exponent``
... ``U_T exponent`` attributes.  Such a file is read with swiftsimio (the optional extra
``pip install "taisph[swift]"``), which attaches these units; taisph checks that each dataset has the
dimension it assumes and scales it to SI with the exact base units of the ``Units`` group (swiftsimio
rounds each base unit to 5 significant figures of a nearby named unit, e.g. R_E 6371 km -> unyt's
Rearth 6371.008 km, a 1e-6 error taisph avoids).  Without swiftsimio such a file is refused in one line.
An initial-conditions file (taisph's, WoMa's) carries no per-dataset unit attributes, which swiftsimio
needs (it would read the values as dimensionless), so it is read with h5py:
the ``Units`` group and the known dimension of each of the few datasets needed.  Either way: positions
minus BoxSize/2 (the convention of SWIFT's planetary examples), the time from ``Header/Time``, G from
``PhysicalConstants/InternalUnits/newton_G`` (converted with ``InternalCodeUnits``; else SWIFT's
6.672e-11 m^3 kg^-1 s^-2).  Only non-cosmological files (``Scale-factor`` 1) are accepted.
"""

from __future__ import annotations

import importlib
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from taisph.errors import ConfigError, TaisphError
from taisph.io import hdf5
from taisph.io.atomic import atomic_write_text


class SwiftFormatError(TaisphError):
    """A file is not a SWIFT file taisph can read, or a SWIFT option is out of range."""


class SwiftsimioMissingError(SwiftFormatError):
    """Reading a SWIFT snapshot needs the optional extra ``swift`` (swiftsimio)."""


# --------------------------------------------------------------------------------------------------
# material ids


@dataclass(frozen=True)
class SwiftMaterial:
    """One SWIFT planetary material id: SWIFT's name, the taisph library name (or None), water or not."""

    id: int
    swift_name: str
    taisph_name: str | None
    is_water: bool


_MATERIAL_ROWS = (
    (0, "idg_def", None, False),
    (100, "Til_iron", "iron", False),
    (101, "Til_granite", "granite", False),
    (102, "Til_water", "water", True),
    (103, "Til_basalt", "basalt", False),
    (104, "Til_ice", None, True),
    *((190 + k, f"Til_custom_{k}", None, False) for k in range(10)),
    (200, "HM80_HHe", None, False),
    (201, "HM80_ice", None, False),
    (202, "HM80_rock", None, False),
    (300, "SESAME_iron", "iron_sesame", False),
    (301, "SESAME_basalt", "basalt_sesame", False),
    (302, "SESAME_water", "water_sesame", True),
    (303, "SS08_water", None, True),
    (304, "AQUA", "water_aqua", True),
    (305, "CMS19_H", None, False),
    (306, "CMS19_He", None, False),
    (307, "CD21_HHe", None, False),
    (400, "ANEOS_forsterite", "forsterite_aneos", False),
    (401, "ANEOS_iron", "iron_aneos", False),
    (402, "ANEOS_Fe85Si15", "fe85si15_aneos", False),
    *((900 + k, f"custom_{k}", None, False) for k in range(10)),
)

#: SWIFT material id -> :class:`SwiftMaterial` (the table of the module docstring)
SWIFT_MATERIALS: dict[int, SwiftMaterial] = {row[0]: SwiftMaterial(*row) for row in _MATERIAL_ROWS}

#: SWIFT's built-in Tillotson sets (``tillotson.h``, SI): rho0, A, B, E0 (u_0), E_iv, E_cv, a, b, alpha, beta
SWIFT_TILLOTSON: dict[int, tuple[float, ...]] = {
    100: (7800.0, 1.28e11, 1.05e11, 9.5e6, 2.4e6, 8.67e6, 0.5, 1.5, 5.0, 5.0),
    101: (2680.0, 1.8e10, 1.8e10, 1.6e7, 3.5e6, 1.8e7, 0.5, 1.3, 5.0, 5.0),
    102: (998.0, 2.18e9, 1.325e10, 7.0e6, 4.19e5, 2.69e6, 0.7, 0.15, 10.0, 5.0),
    103: (2700.0, 2.67e10, 2.67e10, 4.87e8, 4.72e6, 1.82e7, 0.5, 1.5, 5.0, 5.0),
    104: (1293.0, 1.07e10, 6.5e10, 1.0e7, 7.73e5, 3.04e6, 0.3, 0.1, 10.0, 5.0),
}
_TILLOTSON_KEYS = ("rho0", "till_A", "till_B", "till_E0", "till_Eiv", "till_Ecv", "till_a", "till_b",
                   "till_alpha", "till_beta")
#: SWIFT stores the constants as float32: equal within this relative tolerance
_TILLOTSON_RTOL = 1e-6

#: tabulated taisph library materials -> SWIFT id (the tables SWIFT and WoMa share)
SWIFT_TABLE_IDS: dict[str, int] = {m.taisph_name: m.id for m in SWIFT_MATERIALS.values()
                                   if m.taisph_name and m.id >= 300}


#: SWIFT's C_V (J kg^-1 K^-1) of its built-in Tillotson sets (``tillotson.h``); SWIFT uses C_V only for
#: temperatures, not in its planetary hydrodynamics
SWIFT_TILLOTSON_CV: dict[int, float] = {100: 449.0, 101: 790.0, 102: 4186.0, 103: 790.0, 104: 2093.0}
#: first of SWIFT's ten custom Tillotson ids (``eos_planetary_Til_custom_base_id``)
TIL_CUSTOM_BASE = 190


class TillotsonMismatch(ValueError):
    """A Tillotson material whose constants are none of SWIFT's built-in sets; ``nearest``: the SWIFT id of
    the set sharing most constants."""

    def __init__(self, message: str, nearest: int) -> None:
        super().__init__(message)
        self.nearest = nearest


def swift_material(material_id: int) -> SwiftMaterial:
    """The :class:`SwiftMaterial` of a SWIFT id (an unknown id gets the name ``swift_id_N``, not water)."""
    mat = SWIFT_MATERIALS.get(int(material_id))
    return mat if mat is not None else SwiftMaterial(int(material_id), f"id_{int(material_id)}", None, False)


def taisph_material_name(material_id: int) -> str:
    """The name a SWIFT id gets in taisph's analysis: the taisph library name, else ``swift_<SWIFT name>``."""
    mat = swift_material(material_id)
    return mat.taisph_name or f"swift_{mat.swift_name}"


def swift_material_id(material, library_name: str | None = None) -> int:
    """The SWIFT id of a taisph :class:`~taisph.materials.library.Material` (see the module table).

    ``library_name``: the library entry the material comes from when a scenario renamed it.  Raises
    :class:`ValueError` with the reason when SWIFT has no built-in equivalent (:class:`TillotsonMismatch`
    for a Tillotson material, which :func:`scene_to_swift` can still export as a custom Tillotson id).
    """
    lib = library_name or material.name
    eos = material.eos
    if eos not in ("tillotson", "tabulated", "ideal_gas"):
        raise ValueError(f"SWIFT's planetary EOS have no {eos} equation of state")
    if getattr(material, "units", "SI") != "SI":
        raise ValueError(f"a {material.units} test material (SWIFT needs SI material constants)")
    if getattr(material, "porous", False) or float(getattr(material, "alpha0", 1.0)) > 1.0:
        raise ValueError("SWIFT's planetary SPH has no porosity model (p-alpha)")
    if eos == "tillotson":
        mine = tuple(float(getattr(material, k)) for k in _TILLOTSON_KEYS)
        for sid, theirs in SWIFT_TILLOTSON.items():
            if all(math.isclose(a, b, rel_tol=_TILLOTSON_RTOL) for a, b in zip(mine, theirs, strict=True)):
                return sid
        same = lambda s: sum(math.isclose(a, b, rel_tol=_TILLOTSON_RTOL)  # noqa: E731
                             for a, b in zip(mine, SWIFT_TILLOTSON[s], strict=True))
        nearest = max(SWIFT_TILLOTSON, key=same)
        diff = [f"{k} {a:g} vs {b:g}" for k, a, b in zip(_TILLOTSON_KEYS, mine, SWIFT_TILLOTSON[nearest], strict=True)
                if not math.isclose(a, b, rel_tol=_TILLOTSON_RTOL)]
        raise TillotsonMismatch(f"its Tillotson constants match none of SWIFT's built-in sets (nearest "
                                f"{SWIFT_MATERIALS[nearest].swift_name}, id {nearest}: {', '.join(diff)})", nearest)
    if eos == "tabulated":
        if lib in SWIFT_TABLE_IDS:
            return SWIFT_TABLE_IDS[lib]
        raise ValueError(f"tabulated EOS '{lib}' is not one of the tables SWIFT ships "
                         f"({', '.join(sorted(SWIFT_TABLE_IDS))})")
    if eos == "ideal_gas":
        return 0
    raise AssertionError(eos)  # pragma: no cover - every other EOS is refused above


# --------------------------------------------------------------------------------------------------
# units

_G_PER_KG, _CM_PER_M = 1.0e3, 1.0e2
#: unit systems of the IC writer: (U_M in g, U_L in cm, U_t in s)
UNIT_SYSTEMS: dict[str, tuple[float, float, float]] = {
    "SI": (1.0e3, 1.0e2, 1.0),
    "cgs": (1.0, 1.0, 1.0),
    "planetary": (1.0e27, 1.0e8, 1.0),
    "earth": (5.9724e27, 6.371e8, 1.0),
}
_UNIT_ATTRS = ("Unit mass in cgs (U_M)", "Unit length in cgs (U_L)", "Unit time in cgs (U_t)",
               "Unit current in cgs (U_I)", "Unit temperature in cgs (U_T)")
#: (mass, length, time) exponents of the datasets taisph reads and writes
_DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "Coordinates": (0, 1, 0), "Velocities": (0, 1, -1), "Masses": (1, 0, 0), "SmoothingLengths": (0, 1, 0),
    "InternalEnergies": (0, 2, -2), "Densities": (1, -3, 0), "Pressures": (1, -1, -2),
}
#: SWIFT's G in cgs (``src/physical_constants_cgs.h``), used where a file does not say
SWIFT_G_CGS = 6.672e-8

#: SWIFT's kernel_gamma (support radius / h) by taisph kernel name and dimension (``src/kernel_hydro.h``)
SWIFT_KERNEL_GAMMA: dict[str, dict[int, float]] = {
    "cubic_spline": {1: 1.732051, 2: 1.778002, 3: 1.825742},
    "wendland_c2": {1: 1.620185, 2: 1.897367, 3: 1.936492},
    "wendland_c4": {2: 2.171239, 3: 2.207940},
    "wendland_c6": {2: 2.415230, 3: 2.449490},
}


#: the SI values a SWIFT unit of mass, length or time may take: wide enough for every unit system in use
#: (an electron mass is 9e-31 kg, a Hubble time 4e17 s, a Gpc 3e25 m, 1e10 M_sun 2e40 kg), narrow enough that
#: G's conversion (length^3) and the energies' (length^2 / time^2) stay finite in float64
UNIT_RANGE = (1e-60, 1e60)


def _si_factors(units_cgs: Sequence[float]) -> tuple[float, float, float]:
    """(kg, m, s) per file unit of mass, length and time; exactly 1.0 for SI."""
    u_m, u_l, u_t = (float(x) for x in units_cgs[:3])
    f = (u_m / _G_PER_KG, u_l / _CM_PER_M, u_t)
    lo, hi = UNIT_RANGE
    if not all(lo <= x <= hi for x in f):
        raise SwiftFormatError(f"SWIFT units must lie within [{lo:g}, {hi:g}] in SI, got U_M = {u_m} g, "
                               f"U_L = {u_l} cm, U_t = {u_t} s")
    return f


def _factor(dataset: str, si: tuple[float, float, float]) -> float:
    a, b, c = _DIMENSIONS[dataset]
    return si[0] ** a * si[1] ** b * si[2] ** c


def _to_si(values: np.ndarray, dataset: str, si) -> np.ndarray:
    out = np.asarray(values, dtype=np.float64)
    f = _factor(dataset, si)
    return out if f == 1.0 else out * f


def _from_si(values: np.ndarray, dataset: str, si) -> np.ndarray:
    out = np.asarray(values, dtype=np.float64)
    f = _factor(dataset, si)
    return out if f == 1.0 else out / f


# --------------------------------------------------------------------------------------------------
# writing initial conditions


def write_swift_ics(
    path: Path | str,
    x: np.ndarray,
    v: np.ndarray,
    m: np.ndarray,
    h: np.ndarray,
    rho: np.ndarray,
    u: np.ndarray,
    material_id: np.ndarray,
    ids: np.ndarray | None = None,
    *,
    units: str = "SI",
    box_size: float | None = None,
    kernel_gamma: float | None = None,
) -> float:
    """Write a SWIFT planetary initial-conditions file (atomically) and return the box size (m).

    All arrays in SI; ``h`` already in SWIFT's convention (support γ h); ``x`` (N, dim), dim 1-3, with
    the origin at the box centre.  ``kernel_gamma``: the γ ``h`` refers to, recorded as
    ``HydroScheme/Kernel gamma`` (SWIFT's reader ignores it; :func:`read_swift` uses it).  See the
    module docstring for the layout.
    """
    if units not in UNIT_SYSTEMS:
        raise SwiftFormatError(f"SWIFT units {units!r}: choose one of {', '.join(UNIT_SYSTEMS)}")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    n, dim = x.shape
    if dim not in (1, 2, 3):
        raise ValueError(f"positions must have 1-3 components, got {dim}")
    v = np.asarray(v, dtype=np.float64).reshape(n, dim)
    pad = lambda a: np.concatenate([a, np.zeros((n, 3 - dim))], axis=1) if dim < 3 else a  # noqa: E731
    ids = np.arange(1, n + 1, dtype=np.uint64) if ids is None else np.asarray(ids)
    if ids.size and (ids.min() < 0 or np.unique(ids).size != n):
        raise ValueError("particle ids must be unique and >= 0")
    r_max = float(np.abs(x).max()) if n else 0.0
    if box_size is None:
        box_size = 50.0 * r_max if r_max > 0 else 1.0
    if not (math.isfinite(box_size) and box_size > 2.0 * r_max):
        raise SwiftFormatError(f"--box-size {box_size:g} m: must exceed twice the largest distance of a particle "
                               f"from the origin ({2.0 * r_max:g} m): SWIFT needs 0 <= x < BoxSize")
    si = _si_factors(UNIT_SYSTEMS[units])
    box_file = float(_from_si(np.array(box_size), "Coordinates", si))
    pos = _from_si(pad(x), "Coordinates", si) + 0.5 * box_file
    data = {
        "Coordinates": pos,
        "Velocities": _from_si(pad(v), "Velocities", si),
        "Masses": _from_si(m, "Masses", si),
        "SmoothingLengths": _from_si(h, "SmoothingLengths", si),
        "InternalEnergies": _from_si(u, "InternalEnergies", si),
        "Densities": _from_si(rho, "Densities", si),
    }
    for name, arr in data.items():
        if arr.shape[0] != n or not np.all(np.isfinite(arr)):
            raise ValueError(f"SWIFT IC dataset {name}: needs {n} finite rows")
    types = lambda k: np.array([k] + [0] * 5)  # noqa: E731  (gas is particle type 0)
    with hdf5.write_file(path) as f:
        hdr = f.create_group("Header")
        hdr.attrs["BoxSize"] = np.full(3, box_file)
        hdr.attrs["NumPart_ThisFile"] = types(n).astype(np.int64)
        hdr.attrs["NumPart_Total"] = types(n & 0xFFFFFFFF).astype(np.uint32)
        hdr.attrs["NumPart_Total_HighWord"] = types(n >> 32).astype(np.uint32)
        hdr.attrs["MassTable"] = np.zeros(6)
        hdr.attrs["Flag_Entropy_ICs"] = np.zeros(1, np.int32)
        hdr.attrs["Dimension"] = np.array([dim], np.int32)
        hdr.attrs["NumFilesPerSnapshot"] = np.ones(1, np.int32)
        hdr.attrs["Time"] = np.zeros(1)
        hdr.attrs["Code"] = "taisph"
        f.create_group("RuntimePars").attrs["PeriodicBoundariesOn"] = np.zeros(1, np.int32)
        if kernel_gamma is not None:
            f.create_group("HydroScheme").attrs["Kernel gamma"] = np.array([kernel_gamma], np.float64)
        grp = f.create_group("Units")
        for key, value in zip(_UNIT_ATTRS, (*UNIT_SYSTEMS[units], 1.0, 1.0), strict=True):
            grp.attrs[key] = np.array([value], dtype=np.float64)
        part = f.create_group("PartType0")
        for name, arr in data.items():
            part.create_dataset(name, data=arr)
        part.create_dataset("ParticleIDs", data=ids.astype(np.uint64))
        part.create_dataset("MaterialIDs", data=np.asarray(material_id).astype(np.int32))
        # the names SWIFT's IC reader asks for (GADGET-2's), as hard links to the same data
        for alias, name in (("SmoothingLength", "SmoothingLengths"), ("InternalEnergy", "InternalEnergies"),
                            ("Density", "Densities")):
            part[alias] = part[name]
    return float(box_size)


def write_til_custom(path: Path | str, material, material_id: int, nearest: int) -> Path:
    """SWIFT's custom Tillotson parameter file (``set_Til_custom``: 5 header lines, then rho_0 a b A B /
    u_0 u_iv u_cv alpha beta / eta_min eta_zero P_min C_V / rho_cold_min rho_cold_max rho_min rho_max, SI)
    for a taisph Tillotson material.

    eta_min = eta_zero = 0 (no cut of the expanded-state pressure, as in taisph), P_min = the material's
    ``p_min`` (both codes set p <- max(p, P_min)), C_V = SWIFT's value for the built-in set ``nearest``
    (SWIFT uses it only for temperatures), and SWIFT's density limits of its built-in sets
    (100, 1e5, 1, 1e5 kg/m^3).
    """
    g = lambda key: repr(float(getattr(material, key)))  # noqa: E731
    k = material_id - TIL_CUSTOM_BASE
    text = "\n".join([
        f"# Tillotson constants of the taisph material '{material.name}' for SWIFT: material ID {material_id}, "
        f"EoS:planetary_Til_custom_{k}_param_file",
        "# written by taisph export-swift from the taisph material library (SI units)",
        "# eta_min = eta_zero = 0: no cut of the expanded-state pressure (as in taisph); P_min = taisph's p_min",
        f"# C_V = SWIFT's value for its {SWIFT_MATERIALS[nearest].swift_name} set "
        "(SWIFT uses C_V for temperatures only)",
        "# rho_0 a b A B / u_0 u_iv u_cv alpha beta / eta_min eta_zero P_min C_V / rho_cold_min rho_cold_max "
        "rho_min rho_max",
        " ".join(g(key) for key in ("rho0", "till_a", "till_b", "till_A", "till_B")),
        " ".join(g(key) for key in ("till_E0", "till_Eiv", "till_Ecv", "till_alpha", "till_beta")),
        f"0.0 0.0 {g('p_min')} {SWIFT_TILLOTSON_CV[nearest]!r}",
        "100.0 100000.0 1.0 100000.0",
        "",
    ])
    path = Path(path)
    atomic_write_text(path, text)
    return path


@dataclass
class SwiftExport:
    """What :func:`scene_to_swift` wrote: the file, box size, units, SWIFT ids and what SWIFT lacks."""

    path: Path
    n_particles: int
    box_size: float
    units: str
    material_ids: dict[str, int]
    notes: list[str] = field(default_factory=list)
    til_custom_files: dict[int, Path] = field(default_factory=dict)

    def eos_yaml(self) -> str:
        """The ``EoS:`` lines of a SWIFT parameter file that enable the materials of this file."""
        lines = ["EoS:"]
        for name, sid in self.material_ids.items():
            sm = SWIFT_MATERIALS[sid]
            lines.append(f"    planetary_use_{sm.swift_name}: 1    # {name}, material ID {sid}")
            if sid in self.til_custom_files:
                lines.append(f"    planetary_{sm.swift_name}_param_file: {self.til_custom_files[sid]}")
            elif sid >= 200:
                lines.append(f"    planetary_{sm.swift_name}_table_file: PATH    # the SWIFT/WoMa table of {name}")
        return "\n".join(lines)


def _material_uses(scenario) -> dict[str, str]:
    """Material name -> the scenario key that first uses it (``bodies.I.material`` or a layer's)."""
    uses: dict[str, str] = {}
    for i, b in enumerate(scenario.bodies):
        keys = [(f"bodies.{i}.material", b.material)]
        for il, layer in enumerate(b.layers or []):
            keys += [(f"bodies.{i}.layers.{il}.{k}", layer.get(k)) for k in ("material", "mix_material")]
        for key, name in keys:
            if isinstance(name, str):
                uses.setdefault(name, key)
    return uses


def scene_to_swift(
    path: Path | str,
    scene,
    materials: Sequence,
    scenario,
    source: str | None = None,
    *,
    units: str = "SI",
    box_size: float | None = None,
    custom_tillotson: bool = True,
) -> SwiftExport:
    """Write a built scene (``taisph.setup.scene.build_scene``) as SWIFT planetary initial conditions.

    ``materials``: the scenario's materials (``taisph.materials.scenario_materials``), indexed by
    ``scene.material``; ``scenario``: the validated scenario (for the names of the keys in errors, the
    library names of aliased materials and the kernel).  A Tillotson material without a built-in SWIFT
    set gets one of SWIFT's custom Tillotson ids (190, 191, ...) and its parameter file
    ``OUT_Til_custom_K.txt`` beside ``path`` (:func:`write_til_custom`), unless ``custom_tillotson`` is
    False.  A material without a SWIFT equivalent raises :class:`ConfigError` naming the body (or layer)
    key that uses it.
    """
    uses = _material_uses(scenario)
    overrides = getattr(scenario, "materials", {}) or {}
    used = np.unique(np.asarray(scene.material))
    ids: dict[str, int] = {}
    notes: list[str] = []
    custom: dict[str, int] = {}   # material name -> nearest built-in set
    for k in used:
        mat = materials[int(k)]
        ov = overrides.get(mat.name)
        lib = ov.library if ov is not None and getattr(ov, "library", None) else mat.name
        try:
            ids[mat.name] = swift_material_id(mat, lib)
        except TillotsonMismatch as exc:
            if not custom_tillotson or len(custom) == 10:
                why = "" if not custom_tillotson else "; SWIFT has only 10 custom Tillotson ids"
                raise ConfigError(source, uses.get(mat.name, "materials"), mat.name,
                                  f"no SWIFT planetary equivalent: {exc}{why}") from None
            ids[mat.name] = TIL_CUSTOM_BASE + len(custom)
            custom[mat.name] = exc.nearest
        except ValueError as exc:
            raise ConfigError(source, uses.get(mat.name, "materials"), mat.name,
                              f"no SWIFT planetary equivalent: {exc}") from None
        if ids[mat.name] == 0:
            notes.append(f"{mat.name}: SWIFT's ideal gas takes its adiabatic index from --with-adiabatic-index "
                         f"(default 5/3); this material has gamma = {float(mat.gamma):g}")
    by_name = {m.name: m for m in materials}
    strong = [n for n in ids if getattr(by_name[n], "has_strength", False)]
    if strong:
        notes.append(f"SWIFT's planetary SPH has no material strength, damage or flaws: {', '.join(strong)} "
                     "will be fluid(s) there")
    tension = [n for n in ids if ids[n] in SWIFT_TILLOTSON and float(by_name[n].p_min) < 0]
    if tension:
        notes.append(f"SWIFT's Tillotson EOS holds no tension (pressure floor 0.01 Pa): {', '.join(tension)} "
                     "allow(s) p >= p_min < 0 in taisph")
    if getattr(scenario, "relax", None) is not None:
        notes.append("the scenario's [relax] runs when taisph starts a run: these are the particles before "
                     "relaxation")
    kernel = scenario.sph.kernel
    dim = int(np.asarray(scene.x).shape[1]) if np.asarray(scene.x).ndim == 2 else 1
    gamma = SWIFT_KERNEL_GAMMA.get(kernel, {}).get(dim)
    if gamma is None:
        raise ConfigError(source, "sph.kernel", kernel, f"SWIFT has no {kernel} kernel in {dim}D")
    lookup = np.zeros(len(materials), np.int32)
    for k in used:
        lookup[int(k)] = ids[materials[int(k)].name]
    path = Path(path)
    h_swift = 2.0 * np.asarray(scene.h, dtype=np.float64) / gamma
    box = write_swift_ics(path, scene.x, scene.v, scene.m, h_swift, scene.rho, scene.u,
                          lookup[np.asarray(scene.material, dtype=np.int64)],
                          np.arange(len(scene.m), dtype=np.uint64), units=units, box_size=box_size,
                          kernel_gamma=gamma)
    # after the IC file, so that a refused box size leaves no parameter file behind
    files: dict[int, Path] = {}
    for name, nearest in custom.items():
        sid = ids[name]
        files[sid] = write_til_custom(path.with_name(f"{path.stem}_Til_custom_{sid - TIL_CUSTOM_BASE}.txt"),
                                      by_name[name], sid, nearest)
        notes.append(f"{name}: SWIFT custom Tillotson material ID {sid}, constants in {files[sid].name} "
                     f"(C_V {SWIFT_TILLOTSON_CV[nearest]:g} J/kg/K from SWIFT's {SWIFT_MATERIALS[nearest].swift_name}, "
                     "used by SWIFT for temperatures only); a SWIFT snapshot names it "
                     f"swift_Til_custom_{sid - TIL_CUSTOM_BASE} unless told (taisph fragments --swift-material "
                     f"{sid}={name})")
    return SwiftExport(path, len(scene.m), box, units, ids, notes, files)


# --------------------------------------------------------------------------------------------------
# reading snapshots


@dataclass
class SwiftParticles:
    """The particles of a SWIFT file in SI units, in taisph's frame (box centre at the origin).

    ``material``: index into ``material_names``/``material_is_water`` (taisph's analysis convention);
    ``material_id``: the SWIFT ids.  ``h`` in taisph's convention (support 2h).  ``reader``: "swiftsimio"
    or "h5py"; ``notes``: why the h5py path was taken, which γ converted h, and similar.
    """

    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    h: np.ndarray
    u: np.ndarray | None
    rho: np.ndarray | None
    material_id: np.ndarray
    material: np.ndarray
    material_names: list[str]
    material_is_water: np.ndarray
    ids: np.ndarray
    time: float
    dim: int
    G: float
    box_size: float
    units_cgs: tuple[float, float, float]
    reader: str
    notes: list[str] = field(default_factory=list)


def is_swift_file(path: Path | str) -> bool:
    """True if ``path`` is an HDF5 file with SWIFT's ``Header`` and ``PartType0`` groups."""
    try:
        with h5py.File(path, "r") as f:
            return isinstance(f.get("Header"), h5py.Group) and isinstance(f.get("PartType0"), h5py.Group)
    except (OSError, ValueError):
        return False


def _scalar(value, where: str) -> float:
    """The first number of an HDF5 attribute; SwiftFormatError naming ``where`` (file: group/key) if it is
    empty, not a number or not finite."""
    try:
        x = float(np.asarray(value).reshape(-1)[0])
    except (IndexError, TypeError, ValueError):
        raise SwiftFormatError(f"{where} = {value!r}: not a number") from None
    if not math.isfinite(x):
        raise SwiftFormatError(f"{where} = {x!r}: not finite")
    return x


def _units_of(f: h5py.File, group: str, path: Path) -> tuple[float, float, float] | None:
    g = f.get(group)
    if not isinstance(g, h5py.Group):
        return None
    try:
        return tuple(_scalar(g.attrs[k], f"{path}: {group}/{k}") for k in _UNIT_ATTRS[:3])  # type: ignore[return-value]
    except KeyError as exc:
        raise SwiftFormatError(f"{path}: the {group} group lacks the attribute {exc.args[0]!r}") from None


def _has_unit_attrs(f: h5py.File, names: Sequence[str]) -> bool:
    part = f["PartType0"]
    return all(n in part and "U_M exponent" in part[n].attrs for n in names)


_NEEDED = ("Coordinates", "Velocities", "Masses", "SmoothingLengths", "MaterialIDs")
_ALIASES = {"SmoothingLengths": "SmoothingLength", "InternalEnergies": "InternalEnergy", "Densities": "Density"}


def _dataset(part: h5py.Group, name: str) -> h5py.Dataset | None:
    for n in (name, _ALIASES.get(name)):
        if n and isinstance(part.get(n), h5py.Dataset):
            return part[n]
    return None


def _load_swiftsimio():
    """(swiftsimio, unyt) if the optional extra is installed, else None."""
    try:
        return importlib.import_module("swiftsimio"), importlib.import_module("unyt")
    except ImportError:
        return None


def _read_with_swiftsimio(modules, path: Path, si) -> dict[str, np.ndarray | None]:
    """The needed datasets through swiftsimio, in SI (float64).

    swiftsimio attaches to each dataset the units its exponent attributes declare, but with each base unit
    replaced by a nearby named one rounded to 5 significant figures (``find_nearest_base_unit``: SWIFT's
    R_E = 6371 km becomes unyt's Rearth = 6371.008 km).  So the values are scaled with the exact factors
    of the ``Units`` group, and swiftsimio's units serve as the check that each dataset has the dimension
    taisph assumes (to 1e-4).
    """
    sw, unyt = modules
    data = sw.load(str(path))
    gas = data.gas
    si_unit = {"Coordinates": "m", "Velocities": "m/s", "Masses": "kg", "SmoothingLengths": "m",
               "InternalEnergies": "J/kg", "Densities": "kg/m**3"}
    attr = {"Coordinates": "coordinates", "Velocities": "velocities", "Masses": "masses",
            "SmoothingLengths": "smoothing_lengths", "InternalEnergies": "internal_energies",
            "Densities": "densities"}
    out: dict[str, np.ndarray | None] = {}
    for name, a in attr.items():
        try:
            arr = getattr(gas, a)
        except (AttributeError, KeyError):
            out[name] = None
            continue
        try:
            theirs = float(unyt.unyt_quantity(1.0, arr.units).to_value(si_unit[name]))
        except unyt.exceptions.UnitConversionError:
            theirs = math.nan
        mine = _factor(name, si)
        if not math.isclose(theirs, mine, rel_tol=1e-4):
            raise SwiftFormatError(f"{path}: PartType0/{name} is stored in {arr.units}, not in the {si_unit[name]} "
                                   "dimension of the Units group")
        values = np.asarray(arr.value)
        _check_numeric(path, name, values)
        with np.errstate(over="ignore", invalid="ignore"):   # inf, which _checked_particles names
            out[name] = values if mine == 1.0 else values.astype(np.float64) * mine
    out["MaterialIDs"] = np.asarray(getattr(gas.material_ids, "value", gas.material_ids))
    out["ParticleIDs"] = np.asarray(getattr(gas.particle_ids, "value", gas.particle_ids))
    return out


def _check_numeric(path: Path, name: str, arr: np.ndarray) -> None:
    if arr.dtype.kind not in "iuf":
        raise SwiftFormatError(f"{path}: PartType0/{name} holds {arr.dtype} values, not real numbers")


#: the rows each PartType0 dataset must have (3: a vector), and the bound its values must keep
_ROWS = {"Coordinates": 3, "Velocities": 3, "Masses": 1, "SmoothingLengths": 1, "InternalEnergies": 1,
         "Densities": 1, "MaterialIDs": 1, "ParticleIDs": 1}
_POSITIVE = ("Masses", "SmoothingLengths", "Densities")   # the aggregates' volumes are m / rho
#: the largest magnitude a value (and G) may have in SI, and the smallest a positive one: the fragment
#: search forms (v^2 r)^2 and (2 G M)^2 in float64, finite for every pair within these bounds (a galaxy is
#: 1e42 kg, the observable universe 1e27 m, an electron 9e-31 kg)
MAGNITUDE = 1e50
_ID_MAX = 2.0 ** 63 - 1024   # the largest float64 below int64's limit


def _checked_particles(path: Path, data: dict, n: int) -> dict:
    """The particle arrays of a SWIFT file (SI, float64; ids int64), each checked: one row (or 3-vector)
    per particle, finite and within :data:`MAGNITUDE`, masses, smoothing lengths and densities > 0, ids
    integers >= 0.  SwiftFormatError naming the dataset and the first bad row otherwise."""
    out = {}
    for name, width in _ROWS.items():
        arr = data.get(name)
        if arr is None:
            out[name] = None
            continue
        arr = np.asarray(arr)
        _check_numeric(path, name, arr)
        want = (n, 3) if width == 3 else (n,)
        if arr.shape != want:
            raise SwiftFormatError(f"{path}: PartType0/{name} has shape {arr.shape}, expected {want} "
                                   f"(PartType0/Masses holds {n} particles)")
        values = arr.astype(np.float64)
        is_id = name in ("MaterialIDs", "ParticleIDs")
        with np.errstate(invalid="ignore"):
            size = np.abs(values)
            if is_id:
                bad, need = ~(size <= _ID_MAX) | (values < 0) | (values != np.round(values)), \
                    "an integer within [0, 2^63)"
            elif name in _POSITIVE:
                bad, need = ~((values >= 1 / MAGNITUDE) & (values <= MAGNITUDE)), \
                    f"within [{1 / MAGNITUDE:g}, {MAGNITUDE:g}] in SI"
            else:
                bad, need = ~(size <= MAGNITUDE), f"finite, of magnitude <= {MAGNITUDE:g} in SI"
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise SwiftFormatError(f"{path}: PartType0/{name} row {row} = {arr[row]!r}: must be {need}")
        out[name] = arr.astype(np.int64) if is_id else values
    return out


def read_swift(path: Path | str, names: Mapping[int, tuple[str, bool]] | None = None) -> SwiftParticles:
    """Read a SWIFT planetary snapshot or initial-conditions file into SI arrays (module docstring).

    ``names``: SWIFT id -> (material name, is water) for ids the table does not name as wanted (e.g. the
    custom Tillotson id 190 that ``taisph export-swift`` gave to ``ice``).

    Raises :class:`SwiftFormatError` (one line, naming the file and what is wrong in it) for a file that is
    not SWIFT's, lacks a dataset, has a header value that is not a finite number, units outside
    :data:`UNIT_RANGE`, particle data that fail :func:`_checked_particles`, or that swiftsimio cannot read;
    :class:`SwiftsimioMissingError` for a snapshot when swiftsimio is not installed.  Warnings swiftsimio
    gives while it reads become notes.
    """
    path = Path(path)
    if not path.is_file():
        raise SwiftFormatError(f"SWIFT file {path} does not exist")
    if not is_swift_file(path):
        raise SwiftFormatError(f"{path} is not a SWIFT file (an HDF5 file with the groups Header and PartType0)")
    notes: list[str] = []
    with h5py.File(path, "r") as f:
        hdr = f["Header"].attrs
        units = _units_of(f, "Units", path)
        internal = _units_of(f, "InternalCodeUnits", path)
        if units is None:
            if internal is None:
                raise SwiftFormatError(f"{path}: no Units group: the unit system of the file is unknown")
            units = internal
            notes.append("no Units group: values taken in InternalCodeUnits")
        try:
            si = _si_factors(units)
        except SwiftFormatError as exc:
            raise SwiftFormatError(f"{path}: {exc}") from None
        def header(key: str, default: float | None = None) -> float:
            if key not in hdr:
                if default is None:
                    raise SwiftFormatError(f"{path}: Header lacks {key}")
                return default
            return _scalar(hdr[key], f"{path}: Header/{key}")

        a = header("Scale-factor", 1.0)
        if a != 1.0:
            raise SwiftFormatError(f"{path}: Header/Scale-factor = {a:g}: a cosmological snapshot; taisph reads "
                                   "non-cosmological (planetary) runs only")
        dim = header("Dimension", 3)
        if dim not in (1, 2, 3):
            raise SwiftFormatError(f"{path}: Header/Dimension = {dim:g}: must be 1, 2 or 3")
        dim = int(dim)
        box_file = header("BoxSize")
        if box_file <= 0:
            raise SwiftFormatError(f"{path}: Header/BoxSize = {box_file:g}: must be > 0")
        time_file = header("Time", 0.0)
        part = f["PartType0"]
        for name in _NEEDED:
            if _dataset(part, name) is None:
                raise SwiftFormatError(f"{path}: PartType0 lacks the dataset {name!r} needed for fragment analysis")
        shape = _dataset(part, "Masses").shape
        if len(shape) != 1:
            raise SwiftFormatError(f"{path}: PartType0/Masses has shape {shape}: expected one mass per particle")
        n_file = shape[0]
        if "NumPart_Total" in hdr:
            high = header("NumPart_Total_HighWord", 0.0)
            n_total = int(header("NumPart_Total")) + (int(high) << 32)
            if n_total != n_file:
                raise SwiftFormatError(f"{path}: holds {n_file} of the {n_total} gas particles of Header/NumPart_Total "
                                       "(one piece of a snapshot split over files: give the virtual or combined file)")
        snapshot_like = _has_unit_attrs(f, ["Coordinates", "Velocities", "Masses"])
        kernel_gamma = None
        hs = f.get("HydroScheme")
        if isinstance(hs, h5py.Group) and "Kernel gamma" in hs.attrs:
            kernel_gamma = _scalar(hs.attrs["Kernel gamma"], f"{path}: HydroScheme/Kernel gamma")
            if not 1.0 <= kernel_gamma <= 4.0:   # H/h of every SWIFT kernel lies within 1.5-2.5
                raise SwiftFormatError(f"{path}: HydroScheme/Kernel gamma = {kernel_gamma:g}: must lie within "
                                       "[1, 4] (H/h of SWIFT's kernels: 1.5-2.5)")
        G = None
        pc = f.get("PhysicalConstants/InternalUnits")
        if isinstance(pc, h5py.Group) and "newton_G" in pc.attrs and internal is not None:
            try:
                fm, fl, ft = _si_factors(internal)
            except SwiftFormatError as exc:
                raise SwiftFormatError(f"{path}: InternalCodeUnits: {exc}") from None
            G = _scalar(pc.attrs["newton_G"], f"{path}: PhysicalConstants/InternalUnits/newton_G") \
                * fl ** 3 / (fm * ft ** 2)
            if not 1 / MAGNITUDE <= G <= MAGNITUDE:
                raise SwiftFormatError(f"{path}: PhysicalConstants/InternalUnits/newton_G gives G = {G:g} in SI: "
                                       f"must be within [{1 / MAGNITUDE:g}, {MAGNITUDE:g}]")
        if not snapshot_like:
            raw = {name: (None if _dataset(part, name) is None else np.asarray(_dataset(part, name)[()]))
                   for name in (*_NEEDED, "InternalEnergies", "Densities", "ParticleIDs")}
    if snapshot_like:
        modules = _load_swiftsimio()
        if modules is None:
            raise SwiftsimioMissingError(f"{path}: reading a SWIFT snapshot needs swiftsimio, the optional extra "
                                         "'swift': pip install \"taisph[swift]\"")
        try:
            with warnings.catch_warnings(record=True) as caught:   # notes, not lines of their own
                warnings.simplefilter("always")
                data = _read_with_swiftsimio(modules, path, si)
        except SwiftFormatError:
            raise
        except Exception as exc:   # swiftsimio's own reading of a malformed file: any of its errors
            raise SwiftFormatError(f"{path}: swiftsimio cannot read it ({type(exc).__name__}: "
                                   f"{' '.join(str(exc).split())})") from None
        notes.extend(f"swiftsimio: {' '.join(str(w.message).split())}" for w in caught)
        reader = "swiftsimio"
    else:
        notes.append("read with h5py: the datasets carry no unit attributes (an initial-conditions file), which "
                     "swiftsimio needs; units from the Units group")
        for name, arr in raw.items():
            if arr is not None:
                _check_numeric(path, name, arr)
        with np.errstate(over="ignore", invalid="ignore"):   # an overflow is inf, which the check below names
            data = {name: (None if raw[name] is None else _to_si(raw[name], name, si)) for name in _DIMENSIONS
                    if name in raw}
        data["MaterialIDs"] = raw["MaterialIDs"]
        data["ParticleIDs"] = raw["ParticleIDs"]
        reader = "h5py"
    data = _checked_particles(path, data, n_file)
    box = box_file * si[1]
    x = (data["Coordinates"] - 0.5 * box)[:, :dim]
    v = data["Velocities"][:, :dim]
    n = n_file
    if kernel_gamma is None:
        kernel_gamma = SWIFT_KERNEL_GAMMA["cubic_spline"][dim]
        notes.append(f"no HydroScheme/Kernel gamma: h converted with the cubic spline's gamma = {kernel_gamma}")
    h = 0.5 * kernel_gamma * np.asarray(data["SmoothingLengths"], dtype=np.float64)
    mat_id = np.asarray(data["MaterialIDs"], dtype=np.int64)
    uniq = np.unique(mat_id)
    material = np.searchsorted(uniq, mat_id).astype(np.int64)
    names_given = dict(names or {})
    names = [names_given[int(k)][0] if int(k) in names_given else taisph_material_name(int(k)) for k in uniq]
    water = np.array([names_given[int(k)][1] if int(k) in names_given else swift_material(int(k)).is_water
                      for k in uniq], dtype=bool)
    ids = data.get("ParticleIDs")
    return SwiftParticles(
        x=x, v=v, m=np.asarray(data["Masses"], dtype=np.float64), h=h, u=data.get("InternalEnergies"),
        rho=data.get("Densities"), material_id=mat_id, material=material, material_names=names,
        material_is_water=water, ids=np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids),
        time=time_file * si[2], dim=dim, G=SWIFT_G_CGS * 1e-3 if G is None else G, box_size=box,
        units_cgs=tuple(units), reader=reader, notes=notes,
    )


def material_masses(particles: SwiftParticles) -> Mapping[str, float]:
    """Mass of each material (kg) of a :class:`SwiftParticles`: a quick check of a file."""
    return {name: float(particles.m[particles.material == k].sum()) for k, name in enumerate(particles.material_names)}
