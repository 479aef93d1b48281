"""Water delivery report of an N-body run: where the water ends, and in the habitable zone, over time.

A body is in the habitable zone (HZ) when it is bound to the star (e < 1) and its heliocentric
osculating semi-major axis lies within ``hz`` (au; default 0.95-1.37 au, the conservative limits of
Kasting et al. 1993 for a 1 M_sun star; configurable, also in the system file). "Delivered to the HZ" is
the water on HZ bodies at the end minus that at the start. The same numbers are given for the
perfect-merging assumption (the colliding pair stays one body with all its mass and water), and the
difference (resolved - perfect) shows what resolving the collision changes.

Masses in kg; 1 Earth ocean (EO) = 1.4e21 kg (mass of Earth's oceans, rounded).
"""

from __future__ import annotations

import io

from rich.console import Console
from rich.table import Table

from taisph.nbody.records import NBodyResult, RunRecord
from taisph.nbody.units import AU, GM_SUN, M_SUN, T_UNIT, YR

EARTH_OCEAN = 1.4e21  # kg


def _in_hz(b: dict, hz: tuple[float, float]) -> bool:
    return b["e"] < 1.0 and hz[0] <= b["a_au"] <= hz[1]


def _hz_water(sample: dict, hz: tuple[float, float]) -> float:
    return sum(b["water_kg"] for b in sample["bodies"].values() if _in_hz(b, hz))


def _case(rec: RunRecord, hz: tuple[float, float]) -> dict:
    first, last = rec.samples[0], rec.samples[-1]
    names = list(dict.fromkeys(n for s in rec.samples for n in s["bodies"]))
    history = {
        "t_yr": [s["t_yr"] for s in rec.samples],
        "water_in_hz_kg": [_hz_water(s, hz) for s in rec.samples],
        "water_star_kg": [s["water_star_kg"] for s in rec.samples],
        "water_ejected_kg": [s["water_ejected_kg"] for s in rec.samples],
        "bodies_water_kg": {n: [s["bodies"][n]["water_kg"] if n in s["bodies"] else None for s in rec.samples]
                            for n in names},
    }
    counts = {t: sum(1 for e in rec.events if e["type"] == t) for t in ("merger", "star", "ejection")}
    w_hz0, w_hz = _hz_water(first, hz), _hz_water(last, hz)
    return {
        "water_initial_kg": rec.water_initial,
        "water_on_bodies_kg": rec.water_on_bodies,
        "water_in_hz_kg": w_hz,
        "water_in_hz_initial_kg": w_hz0,
        "water_delivered_to_hz_kg": w_hz - w_hz0,
        "water_accreted_by_star_kg": rec.water_star,
        "water_ejected_kg": rec.water_ejected,
        "water_in_debris_kg": rec.water_debris,
        "water_conservation_error_kg": rec.water_final_total - rec.water_initial,
        "mass_ejected_kg": rec.mass_ejected,
        "mass_accreted_by_star_kg": rec.mass_accreted_by_star,
        "bodies_in_hz": [n for n, b in last["bodies"].items() if _in_hz(b, hz)],
        "n_bodies_start": len(first["bodies"]),
        "n_bodies_end": len(last["bodies"]),
        "n_mergers": counts["merger"],
        "n_accreted_by_star": counts["star"],
        "n_ejected": counts["ejection"],
        "final_bodies": {n: {**b, "kind": rec.kinds.get(n, "")} for n, b in last["bodies"].items()},
        "history": history,
        "events": rec.events,
        "archive": str(rec.archive) if rec.archive else None,
        "wall_s": rec.wall_s,
    }


def water_report(result: NBodyResult, hz: tuple[float, float] | None = None) -> dict:
    """The report as a JSON-able dict (see module doc). ``hz`` (au) defaults to the run's."""
    hz = tuple(hz) if hz is not None else tuple(result.hz)
    if not (len(hz) == 2 and 0 < hz[0] < hz[1]):
        raise ValueError(f"hz must be (inner, outer) au with 0 < inner < outer, got {hz}")
    s = result.setup
    d = s.debris
    report = {
        "hz_au": list(hz),
        "t_end_yr": result.t_end_yr,
        "integrator": result.integrator,
        "units": {"length": "au", "au_m": AU, "mass": "M_sun", "M_sun_kg": M_SUN, "GM_sun_m3s2": GM_SUN,
                  "G": 1.0, "time_unit_s": T_UNIT, "year_in_time_units": YR, "water": "kg"},
        "system": {"name": s.system.name, "source": s.system.source, "presets": s.system.presets,
                   "seed": s.system.seed},
        "collision": {
            "elements": s.collision_elements, "replaced_body": s.replaced_body,
            "sph_mass_kg": s.sph_mass, "sph_water_kg": s.sph_water, "mass_cut_kg": s.mass_cut,
            "n_fragments_handed_off": len(s.fragment_names),
            "debris": {"mass_kg": d.mass, "water_kg": d.water, "momentum_kgms": d.momentum.tolist(),
                       "n_groups_below_cut": d.n_groups, "n_particles": d.n_particles,
                       "excluded_mass_kg": d.excluded_mass, "excluded_water_kg": d.excluded_water,
                       "material_mass_kg": d.material_mass},
        },
        "resolved": _case(result.resolved, hz),
        "perfect_merging": _case(result.perfect, hz) if result.perfect is not None else None,
    }
    if result.perfect is not None:
        r, p = report["resolved"], report["perfect_merging"]
        report["difference_resolved_minus_perfect"] = {
            k: r[k] - p[k] for k in ("water_in_hz_kg", "water_delivered_to_hz_kg", "water_on_bodies_kg",
                                     "water_accreted_by_star_kg", "water_ejected_kg", "water_in_debris_kg")
        }
    return report


ROWS = (
    ("water at start", "water_initial_kg"),
    ("in the habitable zone (end)", "water_in_hz_kg"),
    ("delivered to the HZ", "water_delivered_to_hz_kg"),
    ("on bodies (end)", "water_on_bodies_kg"),
    ("accreted by the star", "water_accreted_by_star_kg"),
    ("ejected", "water_ejected_kg"),
    ("in debris (not integrated)", "water_in_debris_kg"),
    ("conservation error", "water_conservation_error_kg"),
)


def _fmt(w: float | None) -> str:
    if w is None:
        return "-"
    return f"{w:.4e} kg ({w / EARTH_OCEAN:.3g} EO)"


def report_table(report: dict) -> Table:
    """A rich Table of the water budget: resolved collision, perfect merging and their difference."""
    hz = report["hz_au"]
    table = Table(title=f"Water after {report['t_end_yr']:g} yr ({report['integrator']}); "
                        f"HZ {hz[0]:g}-{hz[1]:g} au; 1 EO = {EARTH_OCEAN:.1e} kg")
    table.add_column("water")
    table.add_column("resolved collision", justify="right")
    perfect = report.get("perfect_merging")
    if perfect is not None:
        table.add_column("perfect merging", justify="right")
        table.add_column("difference", justify="right")
    r = report["resolved"]
    for label, key in ROWS:
        row = [label, _fmt(r[key])]
        if perfect is not None:
            diff = r[key] - perfect[key]
            if abs(diff) <= 1e-12 * max(abs(r[key]), abs(perfect[key])):
                diff = 0.0  # round-off of sums taken in a different order
            row += [_fmt(perfect[key]), _fmt(diff)]
        table.add_row(*row)
    counts = ["bodies start/end, mergers, into star, ejected",
              f"{r['n_bodies_start']}/{r['n_bodies_end']}, {r['n_mergers']}, {r['n_accreted_by_star']}, "
              f"{r['n_ejected']}"]
    if perfect is not None:
        p = perfect
        counts += [f"{p['n_bodies_start']}/{p['n_bodies_end']}, {p['n_mergers']}, {p['n_accreted_by_star']}, "
                   f"{p['n_ejected']}", ""]
    table.add_row(*counts)
    return table


def report_text(report: dict, width: int = 120) -> str:
    """The table rendered as plain text (for logs and the CLI)."""
    console = Console(record=True, width=width, file=io.StringIO())
    console.print(report_table(report))
    return console.export_text()
