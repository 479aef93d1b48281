"""PNG plots of a run directory (``taisph plot RUN_DIR``), drawn with matplotlib's Agg canvas.

Written to ``RUN_DIR/plots/``:

* ``slice_NNNNN.png`` for the first and the last snapshot: particles coloured by material, damage,
  density and pressure. 3D: the slab |z - z_cm| < 2 h_i about the centre of mass (the impact plane of
  ``[impact]`` is z = 0); 2D: all particles; 1D: the four quantities against x. The frame holds the
  central 99 % of the particles in each direction (the title says how many lie outside).
* ``fragment_masses.png`` if ``fragments/`` holds tables: the cumulative mass distribution N(>= m) of
  fragments and bound aggregates (log-log), with the hand-off mass cut if the N-body stage ran.
* ``orbits_ae.png`` and ``water_history.png`` if ``nbody/`` holds a run: the semi-major axis -
  eccentricity diagram at the start and the end of the resolved-collision run (size ~ m^(1/3), colour
  = water mass fraction, habitable zone shaded), and the water in the habitable zone, accreted by the
  star and ejected, over time, for the resolved collision and for perfect merging.

No pyplot: figures are ``matplotlib.figure.Figure`` objects on an Agg canvas, so plotting never touches
a GUI backend or global state.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize, SymLogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from taisph.errors import RunDirError
from taisph.io.figure import save_figure
from taisph.io.snapshots import list_snapshots, read_snapshot, snapshot_index

EARTH_OCEAN = 1.4e21  # kg, as in taisph.nbody.report
WATER_COLOURS = ["#1f77b4", "#17becf", "#aec7e8"]
ROCK_COLOURS = ["#8c564b", "#bcbd22", "#7f7f7f", "#d62728", "#9467bd", "#e377c2"]



def _length_unit(extent: float) -> tuple[float, str]:
    if extent >= 2e4:
        return 1e3, "km"
    if extent < 0.2:
        return 1e-3, "mm"
    return 1.0, "m"


def _material_colours(names: list[str], is_water: np.ndarray) -> list[str]:
    """Water materials in blues, the others in earth tones, in the order of the snapshot's table."""
    out, iw, ir = [], 0, 0
    for k in range(len(names)):
        if k < len(is_water) and is_water[k]:
            out.append(WATER_COLOURS[iw % len(WATER_COLOURS)])
            iw += 1
        else:
            out.append(ROCK_COLOURS[ir % len(ROCK_COLOURS)])
            ir += 1
    return out


def _frame(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner holding the central 99 % of the points in each direction, padded 5 %."""
    lo = np.quantile(x, 0.005, axis=0)
    hi = np.quantile(x, 0.995, axis=0)
    full_lo, full_hi = x.min(axis=0), x.max(axis=0)
    # keep everything when the outliers are not far out (no empty frame edges for a compact body)
    span = np.maximum(hi - lo, 1e-300)
    lo = np.where(full_lo > lo - 0.25 * span, full_lo, lo)
    hi = np.where(full_hi < hi + 0.25 * span, full_hi, hi)
    pad = 0.05 * np.maximum(hi - lo, 1e-300)
    return lo - pad, hi + pad


def _marker_size(ax, width_data: float, size_data: np.ndarray, fig: Figure) -> np.ndarray:
    """Scatter sizes (points^2) for markers ``size_data`` wide in data units on an axis of data width
    ``width_data``; at least 1 point^2."""
    bbox = ax.get_position()
    axis_points = bbox.width * fig.get_figwidth() * 72.0
    d = size_data / width_data * axis_points
    return np.maximum(d * d, 1.0)


def slab_mask(x: np.ndarray, h: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Particles drawn in a slice: in 3D those with |z_i - z_cm| < 2 h_i (z_cm the centre of mass, the
    kernel support 2h as the slab half-width), in 1D and 2D all of them."""
    x = np.atleast_2d(x)
    if x.shape[1] != 3:
        return np.ones(x.shape[0], bool)
    zc = float((m * x[:, 2]).sum() / m.sum()) if m.sum() > 0 else 0.0
    return np.abs(x[:, 2] - zc) < 2.0 * h


def plot_slices(snapshot: Path | str, out: Path | str) -> Path:
    """Four panels (material, damage, density, pressure) of one snapshot; see the module doc."""
    snapshot, out = Path(snapshot), Path(out)
    data, attrs = read_snapshot(snapshot)
    if "x" not in data:
        raise RunDirError(f"snapshot {snapshot} has no positions 'x'")
    x = np.asarray(data["x"], float)
    x = x[:, None] if x.ndim == 1 else x
    n, dim = x.shape
    h = np.asarray(data.get("sml", np.full(n, np.nan)), float)
    m = np.asarray(data.get("m", np.ones(n)), float)
    names = [str(s) for s in np.atleast_1d(attrs.get("material_names", ["material0"]))]
    is_water = np.atleast_1d(np.asarray(attrs.get("material_is_water", np.zeros(len(names), bool)), bool))
    mat = np.asarray(data.get("material_type", np.zeros(n, np.int32))).astype(int)
    t = float(attrs.get("time", 0.0))
    quantities = [
        ("material", mat),
        ("damage D", data.get("damage_total", np.zeros(n))),
        ("density ρ [kg/m³]", data.get("rho", np.full(n, np.nan))),
        ("pressure p [Pa]", data.get("p", np.full(n, np.nan))),
    ]
    sel = slab_mask(x, h, m)
    if not sel.any():
        sel = np.ones(n, bool)
    where = f"slab |z − z_cm| < 2h ({int(sel.sum()):,} of {n:,} particles)" if dim == 3 else f"{n:,} particles"
    name = attrs.get("scenario_name", "")
    title = f"{name + ': ' if name else ''}{snapshot.name}, t = {t:.6g} s — {where}"
    colours = _material_colours(names, is_water)

    if dim == 1:
        fig = Figure(figsize=(11.0, 7.5), layout="constrained")
        axes = fig.subplots(2, 2, sharex=True)
        fig.suptitle(title)
        unit, uname = _length_unit(float(np.ptp(x[:, 0])) if n else 1.0)
        order = np.argsort(x[:, 0])
        for ax, (label, q) in zip(axes.flat, quantities, strict=True):
            if label == "material":
                for k, nm in enumerate(names):
                    s = order[mat[order] == k]
                    ax.plot(x[s, 0] / unit, np.full(s.size, k), "|", color=colours[k], label=nm)
                ax.set_yticks(range(len(names)), names)
            else:
                ax.plot(x[order, 0] / unit, np.asarray(q)[order], ".-", ms=2, lw=0.6)
                ax.set_ylabel(label)
            ax.set_xlabel(f"x [{uname}]")
            ax.set_title(label)
        return save_figure(fig, out)

    xs = x[sel, :2]
    lo, hi = _frame(xs)
    outside = int((~np.all((xs >= lo) & (xs <= hi), axis=1)).sum())
    span = np.maximum(hi - lo, 1e-300)
    unit, uname = _length_unit(float(span.max()))
    # panel height from the frame's aspect ratio, so the equal-aspect axes fill their cells
    panel_w = 4.8
    panel_h = float(np.clip(panel_w * span[1] / span[0], 1.2, 6.5))
    fig = Figure(figsize=(2 * (panel_w + 1.6), 2 * (panel_h + 0.9) + 0.4), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    fig.suptitle(title + (f"; {outside} outside the frame" if outside else ""))
    for ax in axes.flat:
        ax.set_xlim(lo[0] / unit, hi[0] / unit)
        ax.set_ylim(lo[1] / unit, hi[1] / unit)
        ax.set_aspect("equal")
    for ax in axes[1]:
        ax.set_xlabel(f"x [{uname}]")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"y [{uname}]")
    FigureCanvasAgg(fig)
    fig.draw_without_rendering()   # final axis positions, for marker sizes in data units
    # marker diameter: the particle spacing (h / 1.3) in 2D, a little less in a 3D slab 4h deep
    dx0 = float(np.nanmedian(h[sel])) / 1.3 if np.isfinite(h[sel]).any() else float(span.max()) / 100.0
    size = _marker_size(axes[0, 0], span[0] / unit, np.full(int(sel.sum()), dx0 * (1.0 if dim == 2 else 0.8) / unit),
                        fig)
    px, py = xs[:, 0] / unit, xs[:, 1] / unit
    for ax, (label, q) in zip(axes.flat, quantities, strict=True):
        q = np.asarray(q, float)[sel]
        ax.set_title(label)
        if label == "material":
            cmap = ListedColormap(colours)
            norm = BoundaryNorm(np.arange(len(names) + 1) - 0.5, len(names))
            ax.scatter(px, py, c=q, s=size, cmap=cmap, norm=norm, linewidths=0, rasterized=True)
            present = [k for k in range(len(names)) if (q == k).any()]
            handles = [Line2D([], [], ls="", marker="o", color=colours[k], label=names[k]) for k in present]
            ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.7)
            continue
        finite = np.isfinite(q)
        qq = q[finite]
        if label.startswith("damage"):
            norm, cmap = Normalize(0.0, 1.0), "magma"
        elif label.startswith("density"):
            lo_q, hi_q = np.quantile(qq, [0.01, 0.99]) if qq.size else (0.0, 1.0)
            if hi_q <= lo_q:
                hi_q = lo_q + max(abs(lo_q), 1.0) * 1e-3
            norm, cmap = Normalize(lo_q, hi_q), "viridis"
        else:   # pressure: symmetric log scale, tension blue, compression red
            top = float(np.quantile(np.abs(qq), 0.99)) if qq.size else 1.0
            top = top if top > 0 else 1.0
            norm, cmap = SymLogNorm(linthresh=top * 1e-3, vmin=-top, vmax=top, base=10), "coolwarm"
        sc = ax.scatter(px[finite], py[finite], c=qq, s=size[finite], cmap=cmap, norm=norm, linewidths=0,
                        rasterized=True)
        fig.colorbar(sc, ax=ax, shrink=0.9, pad=0.02).set_label(label)
    return save_figure(fig, out)


def plot_fragment_masses(fragments_h5: Path | str, out: Path | str, mass_cut: float | None = None) -> Path:
    """Cumulative number of fragments and aggregates with mass >= m, log-log."""
    fragments_h5, out = Path(fragments_h5), Path(out)
    with h5py.File(fragments_h5, "r") as f:
        mf = np.asarray(f["fragments/mass"][()], float)
        ma = np.asarray(f["aggregates/mass"][()], float)
        total = float(f["totals/mass"][()][0])
        summary = json.loads(f.attrs["summary_json"])
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    for masses, label, style in ((mf, "fragments (friends-of-friends)", "-"),
                                 (ma, "bound aggregates", "--")):
        mm = np.sort(masses[masses > 0])[::-1]
        if mm.size:
            ax.step(mm, np.arange(1, mm.size + 1), where="post", ls=style, label=f"{label}: {mm.size}")
            ax.plot(mm, np.arange(1, mm.size + 1), ".", ms=3, color=ax.lines[-1].get_color())
    if mass_cut:
        ax.axvline(mass_cut, color="k", ls=":", lw=1, label=f"hand-off mass cut {mass_cut:.3g} kg")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("mass m [kg]")
    ax.set_ylabel("N(≥ m)")
    ax.grid(True, which="both", alpha=0.3)
    if total > 0:
        sec = ax.secondary_xaxis("top", functions=(lambda m: m / total, lambda f: f * total))
        sec.set_xlabel("m / M_total")
    ax.set_title(f"fragment masses at t = {summary.get('time', 0.0):.6g} s "
                 f"(b = {summary.get('linking_length', 1.0):g} h; largest remnant "
                 f"{100 * summary.get('largest_remnant_mass_fraction', 0.0):.1f} % of M_total)", fontsize=10)
    ax.legend(fontsize=9)
    return save_figure(fig, out)


def _read_history(path: Path) -> dict[float, list[dict]]:
    samples: dict[float, list[dict]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            t = float(row["t_yr"])
            samples.setdefault(t, []).append(
                {"name": row["name"], "kind": row["kind"], "m": float(row["m_kg"]), "a": float(row["a_au"]),
                 "e": float(row["e"]), "water": float(row["water_kg"])})
    return samples


_KIND_MARKERS = {"giant": "s", "embryo": "o", "fragment": "^", "merged_pair": "D", "planetesimal": "v", "body": "o"}


def plot_orbits(history_csv: Path | str, out: Path | str, hz: tuple[float, float] | None = None) -> Path:
    """Semi-major axis - eccentricity of the bodies at the first and last sample of an N-body run."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    history_csv, out = Path(history_csv), Path(out)
    samples = _read_history(history_csv)
    if not samples:
        raise RunDirError(f"{history_csv} holds no samples")
    times = sorted(samples)
    bound = {t: [b for b in samples[t] if 0 <= b["e"] < 1 and b["a"] > 0] for t in (times[0], times[-1])}
    bodies = bound[times[0]] + bound[times[-1]]
    if not bodies:
        raise RunDirError(f"{history_csv}: no bound orbits to plot")
    mmax = max(b["m"] for b in bodies)
    wf_all = np.array([b["water"] / b["m"] if b["m"] > 0 else 0.0 for b in bodies])
    wmin = max(float(wf_all[wf_all > 0].min()) if (wf_all > 0).any() else 1e-6, 1e-8)
    norm = LogNorm(vmin=wmin, vmax=max(float(wf_all.max()), wmin * 10))
    cmap = "viridis_r"
    a_all = np.array([b["a"] for b in bodies])
    fig = Figure(figsize=(12.5, 5.5), layout="constrained")
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    kinds_seen: dict[str, str] = {}
    sc = None
    for ax, t in zip(axes, (times[0], times[-1]), strict=True):
        if hz is not None:
            ax.axvspan(hz[0], hz[1], color="tab:green", alpha=0.12, lw=0)
        for kind, marker in _KIND_MARKERS.items():
            bs = [b for b in bound[t] if b["kind"] == kind]
            if not bs:
                continue
            kinds_seen[kind] = marker
            a = np.array([b["a"] for b in bs])
            e = np.array([b["e"] for b in bs])
            m = np.array([b["m"] for b in bs])
            wf = np.array([b["water"] / b["m"] if b["m"] > 0 else 0.0 for b in bs])
            size = 20.0 + 300.0 * (m / mmax) ** (1.0 / 3.0)
            dry = wf <= 0
            if dry.any():   # no water followed (giants) or none left: grey
                ax.scatter(a[dry], e[dry], s=size[dry], color="0.8", marker=marker, edgecolors="k", linewidths=0.5)
            if (~dry).any():
                sc = ax.scatter(a[~dry], e[~dry], s=size[~dry], c=wf[~dry], norm=norm, cmap=cmap, marker=marker,
                                edgecolors="k", linewidths=0.5)
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.set_xlabel("semi-major axis a [au]")
        n_frag = sum(1 for b in bound[t] if b["kind"] == "fragment")
        ax.set_title(f"t = {t:.4g} yr: {len(bound[t])} bodies on bound orbits ({n_frag} fragments)")
        ax.grid(True, which="major", alpha=0.3)
    handles = [Line2D([], [], ls="", marker=mk, color="0.5", markeredgecolor="k", ms=7, label=k)
               for k, mk in kinds_seen.items()]
    if hz is not None:
        from matplotlib.patches import Patch

        handles.append(Patch(color="tab:green", alpha=0.25, label=f"habitable zone {hz[0]:g}–{hz[1]:g} au"))
    handles.append(Line2D([], [], ls="", marker="o", color="0.8", markeredgecolor="k", ms=7, label="no water"))
    axes[0].legend(handles=handles, fontsize=8, loc="upper left")
    axes[0].set_ylabel("eccentricity e")
    axes[0].set_xlim(a_all.min() / 1.3, a_all.max() * 1.3)
    axes[0].set_ylim(0.0, max(0.05, 1.1 * max(b["e"] for b in bodies)))
    if sc is not None:
        fig.colorbar(sc, ax=list(axes), shrink=0.9, pad=0.01).set_label("water mass fraction")
    fig.suptitle(f"orbits, resolved-collision run ({history_csv.name}); marker size grows as m^(1/3); star not shown")
    return save_figure(fig, out)


def _kind_water(history_csv: Path, kinds: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    samples = _read_history(history_csv)
    t = np.array(sorted(samples))
    w = np.array([sum(b["water"] for b in samples[s] if b["kind"] in kinds) for s in t])
    return t, w


def plot_water_history(report: dict, out: Path | str, nbody_dir: Path | str | None = None) -> Path:
    """Left: water delivered to the habitable zone (on HZ bodies, minus at the start) over time; right: the
    water still on the collision's bodies (fragments; the merged pair for perfect merging), on the star
    and ejected. Earth oceans; resolved collision solid, perfect merging dashed."""
    out = Path(out)
    fig = Figure(figsize=(13.0, 5.0), layout="constrained")
    left, right = fig.subplots(1, 2, sharex=True)
    cases = [("resolved collision", report.get("resolved"), "-", "history_resolved.csv", ("fragment",)),
             ("perfect merging", report.get("perfect_merging"), "--", "history_perfect.csv", ("merged_pair",))]
    delivered_any = False
    for label, case, ls, hist_name, kinds in cases:
        if not case:
            continue
        h = case["history"]
        t = np.asarray(h["t_yr"], float)
        hz = np.asarray(h["water_in_hz_kg"], float)
        delivered_any |= bool(np.any(hz != hz[0]))
        left.plot(t, (hz - hz[0]) / EARTH_OCEAN, ls=ls, color="tab:green", label=label)
        hist = Path(nbody_dir) / hist_name if nbody_dir is not None else None
        if hist is not None and hist.is_file():
            tk, wk = _kind_water(hist, kinds)
            right.plot(tk, wk / EARTH_OCEAN, ls=ls, color="tab:blue",
                       label=f"on {'fragments' if kinds == ('fragment',) else 'the merged pair'}, {label}")
        right.plot(t, np.asarray(h["water_star_kg"], float) / EARTH_OCEAN, ls=ls, color="tab:orange",
                   label=f"accreted by the star, {label}")
        right.plot(t, np.asarray(h["water_ejected_kg"], float) / EARTH_OCEAN, ls=ls, color="tab:purple",
                   label=f"ejected, {label}")
    hzr = report.get("hz_au", [0.95, 1.37])
    left.set_title(f"water delivered to the habitable zone ({hzr[0]:g}–{hzr[1]:g} au)")
    if not delivered_any:
        left.text(0.5, 0.7, "no change of the water in the HZ in this run", transform=left.transAxes,
                  ha="center", va="center", color="0.4")
    right.set_title("where the water goes")
    debris = report.get("collision", {}).get("debris", {}).get("water_kg", 0.0)
    if debris:
        right.axhline(debris / EARTH_OCEAN, color="0.5", ls=":", label="in debris below the mass cut (not integrated)")
    for ax in (left, right):
        ax.set_xlabel("time after the collision [yr]")
        ax.set_ylabel(f"water [Earth oceans; 1 EO = {EARTH_OCEAN:.2g} kg]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3), useMathText=True)
    fig.suptitle(f"water after the collision ({report.get('integrator', '')}, {report.get('t_end_yr', 0):g} yr)")
    return save_figure(fig, out)


def plot_run(run_dir: Path | str) -> list[Path]:
    """Every plot the run directory has data for (see the module doc); returns the PNG paths."""
    run_dir = Path(run_dir)
    snaps = list_snapshots(run_dir)   # RunDirError if run_dir does not exist
    if not snaps:
        raise RunDirError(f"run directory {run_dir} holds no snapshots (looked for "
                          f"{run_dir / 'snapshots'}/snap_NNNNN.h5)")
    out = run_dir / "plots"
    files = []
    for snap in dict.fromkeys([snaps[0], snaps[-1]]):
        files.append(plot_slices(snap, out / f"slice_{snapshot_index(snap):05d}.png"))
    report = None
    nb = run_dir / "nbody" / "report.json"
    if nb.is_file():
        report = json.loads(nb.read_text())
    frag = sorted((run_dir / "fragments").glob("fragments_*.h5"))
    if frag:
        cut = report["collision"]["mass_cut_kg"] if report else None
        files.append(plot_fragment_masses(frag[-1], out / "fragment_masses.png", cut))
    if report is not None:
        hist = run_dir / "nbody" / "history_resolved.csv"
        if hist.is_file():
            files.append(plot_orbits(hist, out / "orbits_ae.png", tuple(report.get("hz_au", (0.95, 1.37)))))
        files.append(plot_water_history(report, out / "water_history.png", run_dir / "nbody"))
    return files


__all__ = ["plot_fragment_masses", "plot_orbits", "plot_run", "plot_slices", "plot_water_history", "slab_mask"]

