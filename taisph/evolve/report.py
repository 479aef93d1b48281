"""Report of an evolve run: per system and over the ensemble, per outcome model; plots.

A body is in the habitable zone when it is bound (e < 1) and its heliocentric osculating semi-major axis
lies within the system's ``hz`` — the definition of :mod:`taisph.nbody.report` (Kasting et al. 1993,
0.95-1.37 au for the present Sun, or the system file's ``hz``). "Water in the HZ" at a snapshot is the
water on such bodies; water mass fraction = water / mass of a body. 1 EO = 1.4e21 kg.

Plots (matplotlib Agg canvas, no pyplot, as in :mod:`taisph.plot`), into ``RUN_DIR/plots/``:

* ``ae_<model>.png``: a-e of realisation 0 at four times, colour = water mass fraction, size ~ m^(1/3);
* ``water_hz.png``: water in the HZ vs time for every model (thin: realisations, thick: their mean);
* ``retention.png``: water retained by the remnants per collision vs v_imp / v_esc, colour = angle.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from rich.console import Console
from rich.table import Table

from taisph.evolve.loop import SystemRun
from taisph.io.atomic import atomic_write_text
from taisph.io.figure import save_figure
from taisph.nbody.report import EARTH_OCEAN

MARKERS = {"sph": "o", "scaling": "s", "merge": "^"}
COLOURS = {"sph": "#d62728", "scaling": "#1f77b4", "merge": "#7f7f7f"}


def _in_hz(b: dict, hz: tuple[float, float]) -> bool:
    return b["e"] < 1.0 and hz[0] <= b["a_au"] <= hz[1]


def system_report(run: SystemRun, hz: tuple[float, float]) -> dict:
    """One system's numbers: final planets, HZ water history, collision list, budget."""
    hist = run.history()
    last = hist[-1]
    t = [h["t_yr"] for h in hist]
    w_hz = [sum(b["water_kg"] for b in h["orbits"].values() if _in_hz(b, hz)) for h in hist]
    planets = {n: {"mass_kg": b["m_kg"], "a_au": b["a_au"], "e": b["e"], "inc_deg": b["inc_deg"],
                   "water_kg": b["water_kg"], "water_fraction": b["water_kg"] / b["m_kg"] if b["m_kg"] > 0 else 0.0,
                   "in_hz": _in_hz(b, hz)}
               for n, b in sorted(last["orbits"].items(), key=lambda kv: -kv[1]["m_kg"])}
    collisions = []
    for e in run.ledger:
        c, o = e["collision"], e["outcome"]
        collisions.append({
            "id": c["id"], "time_yr": c["time_yr"], "target": c["target"]["name"],
            "projectile": c["projectile"]["name"], "v_imp_ms": c["v_imp"], "v_esc_ms": c["v_esc"],
            "v_over_vesc": e["v_over_vesc"], "angle_deg": c["angle_deg"], "mass_ratio": e["mass_ratio"],
            "regime": o.get("regime"), "model": o.get("model"), "n_remnants": len(o["remnants"]),
            "debris_mass_kg": o["debris_mass"], "water_before_kg": e["water_before_kg"],
            "water_lost_kg": e["water_lost_kg"], "water_retention": e["water_retention"],
            "run_dir": o.get("run_dir"), "particles": o.get("particles"), "wall_s": o.get("wall_s"),
        })
    water_bodies = sum(b["water"] for b in run.bodies.values())
    bud = run.budget
    first = hist[0]
    water0 = sum(b["water_kg"] for b in first["orbits"].values())
    return {
        "model": run.model, "realisation": run.realisation, "state": run.state, "error": run.error,
        "t_yr": run.t_yr, "n_collisions": len(run.ledger), "planets": planets,
        "water_initial_kg": water0, "water_on_bodies_kg": water_bodies, "water_in_hz_kg": w_hz[-1],
        "water_in_hz_initial_kg": w_hz[0], "water_in_debris_kg": bud["debris"]["water"],
        "water_accreted_by_star_kg": bud["star"]["water"], "water_ejected_kg": bud["ejected"]["water"],
        "water_conservation_error_kg": water_bodies + bud["debris"]["water"] + bud["star"]["water"]
        + bud["ejected"]["water"] - water0,
        "budget": bud, "history": {"t_yr": t, "water_in_hz_kg": w_hz}, "collisions": collisions,
        "integration_wall_s": run.wall_s,
    }


def ensemble_report(runs: list[SystemRun], hz: tuple[float, float], meta: dict) -> dict:
    systems = [system_report(r, hz) for r in runs]
    models = list(dict.fromkeys(r.model for r in runs))
    summary = {}
    for m in models:
        s = [x for x in systems if x["model"] == m]
        hzw = np.array([x["water_in_hz_kg"] for x in s])
        summary[m] = {"realisations": len(s), "collisions": int(sum(x["n_collisions"] for x in s)),
                      "water_in_hz_mean_kg": float(hzw.mean()), "water_in_hz_min_kg": float(hzw.min()),
                      "water_in_hz_max_kg": float(hzw.max()),
                      "water_in_debris_mean_kg": float(np.mean([x["water_in_debris_kg"] for x in s])),
                      "water_on_bodies_mean_kg": float(np.mean([x["water_on_bodies_kg"] for x in s]))}
    if "merge" in summary:
        for m in models:
            if m != "merge" and summary["merge"]["water_in_hz_mean_kg"] > 0:
                summary[m]["water_in_hz_vs_merge"] = (summary[m]["water_in_hz_mean_kg"]
                                                      / summary["merge"]["water_in_hz_mean_kg"] - 1.0)
    return {**meta, "hz_au": list(hz), "summary": summary, "systems": systems}


def _fmt(w: float) -> str:
    return f"{w:.3e} kg ({w / EARTH_OCEAN:.3g} EO)"


def report_text(report: dict, width: int = 130) -> str:
    """Tables: the ensemble summary per model, then each system's collision list and planets."""
    console = Console(record=True, width=width, file=io.StringIO())
    hz = report["hz_au"]
    t = Table(title=f"taisph evolve: {report.get('system', '')} — {report.get('years', 0):g} yr, "
                    f"HZ {hz[0]:g}-{hz[1]:g} au, 1 EO = {EARTH_OCEAN:.1e} kg")
    for col in ("model", "realisations", "collisions", "water in HZ (mean)", "min", "max", "in debris (mean)",
                "HZ vs merge"):
        t.add_column(col, justify="right")
    for m, s in report["summary"].items():
        vs = s.get("water_in_hz_vs_merge")
        t.add_row(m, str(s["realisations"]), str(s["collisions"]), _fmt(s["water_in_hz_mean_kg"]),
                  f"{s['water_in_hz_min_kg']:.3e}", f"{s['water_in_hz_max_kg']:.3e}",
                  _fmt(s["water_in_debris_mean_kg"]), f"{vs:+.1%}" if vs is not None else "-")
    console.print(t)
    for s in report["systems"]:
        ct = Table(title=f"{s['model']}/r{s['realisation']}: {s['n_collisions']} collisions to "
                         f"t = {s['t_yr']:.6g} yr ({s['state']}{': ' + s['error'] if s['error'] else ''}); "
                         f"water in HZ {_fmt(s['water_in_hz_kg'])}")
        for col in ("t [yr]", "target", "projectile", "v [km/s]", "v/v_esc", "angle", "m_p/m_t", "regime",
                    "remnants", "water lost [kg]", "retained"):
            ct.add_column(col, justify="right")
        for c in s["collisions"]:
            ret = c["water_retention"]
            ct.add_row(f"{c['time_yr']:.1f}", c["target"], c["projectile"], f"{c['v_imp_ms'] / 1e3:.2f}",
                       f"{c['v_over_vesc']:.2f}", f"{c['angle_deg']:.0f}°", f"{c['mass_ratio']:.2f}",
                       str(c["regime"]), str(c["n_remnants"]), f"{c['water_lost_kg']:.3e}",
                       f"{ret:.3f}" if ret is not None else "-")
        console.print(ct)
        pt = Table(title=f"{s['model']}/r{s['realisation']}: final planets")
        for col in ("name", "mass [M_E]", "a [au]", "e", "water fraction", "in HZ"):
            pt.add_column(col, justify="right")
        for n, p in s["planets"].items():
            pt.add_row(n, f"{p['mass_kg'] / 5.9722e24:.4f}", f"{p['a_au']:.4f}", f"{p['e']:.4f}",
                       f"{p['water_fraction']:.4g}", "yes" if p["in_hz"] else "")
        console.print(pt)
    return console.export_text()


def write_report(out: Path, report: dict) -> tuple[Path, Path]:
    atomic_write_text(out / "report.json", json.dumps(report, indent=1))
    text = report_text(report)
    atomic_write_text(out / "report.txt", text)
    return out / "report.json", out / "report.txt"


# ----------------------------------------------------------------------------------------------------
# plots



def plot_ae(run: SystemRun, hz: tuple[float, float], path: Path) -> Path:
    hist = run.history()
    picks = sorted({0, len(hist) // 3, 2 * len(hist) // 3, len(hist) - 1})
    fig = Figure(figsize=(4.0 * len(picks), 3.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(picks), sharey=True))
    norm = LogNorm(1e-5, 0.5)
    sc = None
    a_all = [b["a_au"] for h in hist for b in h["orbits"].values() if b["e"] < 1]
    lo, hi = (min(a_all) * 0.9, max(a_all) * 1.1) if a_all else (0.5, 2.0)
    for ax, k in zip(axes, picks, strict=True):
        h = hist[k]
        bs = [b for b in h["orbits"].values() if b["e"] < 1]
        a = np.array([b["a_au"] for b in bs])
        e = np.array([b["e"] for b in bs])
        wf = np.clip(np.array([b["water_kg"] / b["m_kg"] for b in bs]), 1e-5, 0.5)
        m = np.array([b["m_kg"] for b in bs])
        ax.axvspan(hz[0], hz[1], color="#2ca02c", alpha=0.12, label="HZ")
        sc = ax.scatter(a, e, c=wf, s=30 * (m / m.max()) ** (2 / 3) * 4 + 4, norm=norm, cmap="viridis_r",
                        edgecolors="k", linewidths=0.4)
        ax.set_xlim(lo, hi)
        ax.set_xlabel("a [au]")
        ax.set_title(f"t = {h['t_yr']:.4g} yr, N = {len(bs)}")
    axes[0].set_ylabel("e")
    if sc is not None:
        fig.colorbar(sc, ax=list(axes), label="water mass fraction")
    fig.suptitle(f"{run.label}: a–e, colour = water mass fraction, size ~ m^(1/3)")
    return save_figure(fig, path)


def plot_water_hz(report: dict, path: Path) -> Path:
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.subplots()
    for m in report["summary"]:
        series = [s["history"] for s in report["systems"] if s["model"] == m]
        for h in series:
            ax.plot(h["t_yr"], np.array(h["water_in_hz_kg"]) / EARTH_OCEAN, color=COLOURS.get(m), lw=0.6,
                    alpha=0.5)
        n = min(len(h["t_yr"]) for h in series)
        t = np.array(series[0]["t_yr"][:n])
        if all(len(h["t_yr"]) == n for h in series):
            mean = np.mean([np.array(h["water_in_hz_kg"][:n]) for h in series], axis=0)
            ax.plot(t, mean / EARTH_OCEAN, color=COLOURS.get(m), lw=2.0, label=f"{m} (mean of {len(series)})")
    ax.set_xlabel("t [yr]")
    ax.set_ylabel("water in the HZ [EO = 1.4e21 kg]")
    if ax.get_legend_handles_labels()[1]:
        ax.legend()
    ax.set_title("water in the habitable zone")
    return save_figure(fig, path)


def plot_retention(report: dict, path: Path) -> Path:
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.subplots()
    sc = None
    for m in report["summary"]:
        cs = [c for s in report["systems"] if s["model"] == m for c in s["collisions"]
              if c["water_retention"] is not None]
        if not cs:
            continue
        sc = ax.scatter([c["v_over_vesc"] for c in cs], [c["water_retention"] for c in cs],
                        c=[c["angle_deg"] for c in cs], norm=Normalize(0, 90), cmap="plasma",
                        marker=MARKERS.get(m, "o"), edgecolors="k", linewidths=0.4, label=m)
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="impact angle [deg] (0 = head-on)")
        ax.legend()
    ax.set_xlabel("v_imp / v_esc")
    ax.set_ylabel("water retained by the remnants")
    ax.set_ylim(-0.02, 1.05)
    ax.set_title("water retention per collision")
    return save_figure(fig, path)


def plot_all(runs: list[SystemRun], report: dict, out: Path) -> list[Path]:
    hz = tuple(report["hz_au"])
    files = []
    for m in report["summary"]:
        r0 = next(r for r in runs if r.model == m and r.realisation == 0)
        files.append(plot_ae(r0, hz, out / "plots" / f"ae_{m}.png"))
    files.append(plot_water_hz(report, out / "plots" / "water_hz.png"))
    files.append(plot_retention(report, out / "plots" / "retention.png"))
    return files
