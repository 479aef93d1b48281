"""Gravity-regime disruption: the bound largest remnant, the universal law of Leinhardt & Stewart (2012) and
Q*_D of Benz & Asphaug (1999) from the same runs.

    python -m taisph.campaign.gravity SWEEP_DIR [--snapshot last] [--json OUT.json]

**Largest remnant**: the gravitationally bound mass of :func:`taisph.analysis.bound.largest_bound` (the
iterative bound set seeded by the largest friends-of-friends fragment), M_lr = its mass.

**Universal law** (Stewart & Leinhardt 2009, ApJ 691, L133; Leinhardt & Stewart 2012, ApJ 745, 79):
for 0 < Q_R/Q*_RD < 1.8,

    M_lr / M_tot = 1 − s Q_R / Q*_RD,   s = ½,

Q_R = ½ μ V² / M_tot the specific impact energy in the centre-of-mass frame (μ = m_p M_t / M_tot the
reduced mass, V the impact speed).  :func:`fit_universal_law` fits the straight line
M_lr/M_tot = ½ + s (1 − Q_R/Q*_RD) by least squares (two free parameters: the slope s and Q*_RD, the Q_R of
M_lr/M_tot = ½; s = ½ means the line passes through M_lr/M_tot = 1 at Q_R = 0), using only the points with
Q_R/Q*_RD < ``x_max`` (iterated: the selection depends on the fitted Q*_RD).  ``q_norm`` divides each
point's Q_R by its own reference threshold first (e.g. LS12's prediction for its mass ratio), so points of
different mass ratios are put on one axis; Q*_RD is then the ratio measured / reference.

**LS12 prediction** (:func:`ls12_qstar_rd`; the mass-ratio correction is their Eq. 23; head-on, so their
angle correction is 1): R_C1 = (3 M_tot / 4π ρ₁)^(1/3) the radius of the combined mass at ρ₁ = 1000 kg/m³,

    Q*_RD,γ=1 = c* (4/5) π ρ₁ G R_C1²,
    Q*_RD = Q*_RD,γ=1 [ (γ + 1)² / (4γ) ]^(2/(3 μ̄) − 1),   γ = m_p / M_t,

with c* = 1.9 ± 0.3 and μ̄ = 0.36 ± 0.01 for strengthless ("hydrodynamic") bodies and c* = 5 ± 2,
μ̄ = 0.37 ± 0.01 for small bodies (their Section 3.4; docs/validation.md says what was checked).

**BA99's Q*_D** from the same points: Q = ½ m_p v² / M_t against M_lr / M_t, crossing ½
(:func:`taisph.campaign.qstar.qstar_from_points`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from taisph.analysis.bound import largest_bound
from taisph.analysis.fragments import select_snapshot
from taisph.errors import RunDirError, TaisphError
from taisph.io.figure import save_figure
from taisph.io.snapshots import list_snapshots, read_snapshot, snapshot_index

RHO1 = 1000.0                      # kg/m^3, LS12's reference density
#: LS12 Section 3.4: (c*, mu-bar) for strengthless "hydrodynamic" bodies and for small bodies
LS12_CSTAR_MUBAR = {"hydrodynamic": (1.9, 0.36), "small_bodies": (5.0, 0.37)}


def ls12_qstar_rd(m_p: float, m_t: float, c_star: float = 1.9, mu_bar: float = 0.36, G: float = 6.674e-11,
                  rho1: float = RHO1) -> float:
    """LS12's Q*_RD (J/kg) of a head-on impact of masses m_p ≤ m_t (module doc)."""
    if not (0 < m_p and 0 < m_t):
        raise ValueError(f"masses must be > 0, got {m_p}, {m_t}")
    m_tot = m_p + m_t
    gamma = min(m_p, m_t) / max(m_p, m_t)
    r_c1 = (3.0 * m_tot / (4.0 * math.pi * rho1)) ** (1.0 / 3.0)
    q_eq = c_star * 0.8 * math.pi * rho1 * G * r_c1 ** 2
    return q_eq * ((gamma + 1.0) ** 2 / (4.0 * gamma)) ** (2.0 / (3.0 * mu_bar) - 1.0)


def q_reduced(m_p: float, m_t: float, speed: float) -> float:
    """Q_R = ½ μ V² / M_tot (J/kg), μ the reduced mass."""
    m_tot = m_p + m_t
    return 0.5 * (m_p * m_t / m_tot) * speed ** 2 / m_tot


@dataclass
class UniversalFit:
    """Least-squares line M_lr/M_tot = ½ + s (1 − x/x*) over the points with x/x* < x_max (module doc)."""

    s: float
    x_star: float
    n_used: int
    rms: float
    used: list[bool]

    def as_dict(self) -> dict:
        return asdict(self)


def fit_universal_law(x: Sequence[float], f: Sequence[float], x_max: float = 1.8, max_iter: int = 50) -> UniversalFit:
    """Fit f = A + B x by least squares on the points with x < x_max x*, x* = (½ − A)/B, iterated; then
    s = A − ½ (the slope in units of x*: f = ½ + s (1 − x/x*)).  Needs ≥ 2 points with distinct x and a
    falling line (B < 0)."""
    x = np.asarray(x, float)
    f = np.asarray(f, float)
    ok = np.isfinite(x) & np.isfinite(f) & (x > 0)
    use = ok.copy()
    a = b = math.nan
    for _ in range(max_iter):
        if use.sum() < 2 or np.ptp(x[use]) == 0:
            raise TaisphError(f"the universal-law fit needs >= 2 points with distinct Q_R, got {int(use.sum())}")
        b, a = np.polyfit(x[use], f[use], 1)
        if not b < 0:
            raise TaisphError(f"M_lr/M_tot does not fall with Q_R over the points used (slope {b:.3g})")
        x_star = (0.5 - a) / b
        new = ok & (x < x_max * x_star)
        if np.array_equal(new, use):
            break
        use = new
    x_star = (0.5 - a) / b
    rms = float(np.sqrt(np.mean((f[use] - (a + b * x[use])) ** 2)))
    return UniversalFit(s=float(a - 0.5), x_star=float(x_star), n_used=int(use.sum()), rms=rms,
                        used=[bool(u) for u in use])


def power_law_exponent(r1: float, q1: float, r2: float, q2: float) -> float:
    """The exponent b of Q ∝ R^b through two points."""
    return math.log(q2 / q1) / math.log(r2 / r1)


# ---- run directories ----------------------------------------------------------------------------------


def _bodies(attrs: dict, data: dict, path: Path) -> tuple[list[str], np.ndarray]:
    names = [str(s) for s in np.atleast_1d(attrs.get("body_names", []))]
    if "body" not in data or not names:
        raise RunDirError(f"snapshot {path} has no body datasets/names: cannot tell projectile from target")
    return names, data["body"]


def run_outcome(run_dir: str | Path, projectile: str, target: str, speed: float,
                snapshot: str | int = "last") -> dict:
    """Bound largest remnant of one run directory at ``snapshot`` and the impact energies (module doc)."""
    run_dir = Path(run_dir)
    first = list_snapshots(run_dir)[0]
    d0, a0 = read_snapshot(first)
    names, body0 = _bodies(a0, d0, first)
    m_p = float(d0["m"][body0 == names.index(projectile)].sum())
    m_t = float(d0["m"][body0 == names.index(target)].sum())
    path = select_snapshot(run_dir, snapshot)
    data, attrs = read_snapshot(path)
    G = float(attrs.get("G", 0.0) or 0.0)
    if not G > 0:
        raise RunDirError(f"snapshot {path}: G = {G}, the run had no self-gravity (no bound mass)")
    res = largest_bound(data["x"], data["v"], data["m"], data["sml"], G)
    names, body = _bodies(attrs, data, path)
    m_tot = m_p + m_t
    lr_target = float(data["m"][res.mask & (body == names.index(target))].sum())
    return {"run": str(run_dir), "snapshot": path.name, "time": float(attrs.get("time", math.nan)),
            "n_particles": int(data["m"].size), "n_target": int((body0 == names.index(target)).sum()),
            "n_projectile": int((body0 == names.index(projectile)).sum()),
            "m_p": m_p, "m_t": m_t, "gamma": m_p / m_t, "speed": speed,
            "Q": 0.5 * m_p * speed ** 2 / m_t, "Q_R": q_reduced(m_p, m_t, speed),
            "M_lr_over_M_tot": res.mass / m_tot, "M_lr_over_M_t": res.mass / m_t,
            "target_in_lr_over_M_t": lr_target / m_t, "bound_iterations": res.iterations,
            "bound_converged": res.converged}


def sweep_outcomes(sweep_dir: str | Path, snapshot: str | int = "last", previous: bool = True,
                   unfinished: bool = False) -> list[dict]:
    """:func:`run_outcome` for every finished point of a sweep directory (``points/*`` whose last snapshot is
    at ``simulation.end_time``; with ``unfinished`` also the points still running, at their last snapshot),
    plus M_lr/M_tot at the snapshot before (``previous``) to show that M_lr has stopped changing."""
    from taisph.config import load_scenario

    rows = []
    for run in sorted((Path(sweep_dir) / "points").iterdir()):
        if not (run / "scenario.toml").is_file() or len(list_snapshots(run)) < 2:
            continue
        sc = load_scenario(run / "scenario.toml")
        imp = sc.impact
        row = run_outcome(run, imp.projectile, imp.target, imp.speed, snapshot)
        row["finished"] = row["time"] >= sc.simulation.end_time * (1 - 1e-9)
        if not (row["finished"] or unfinished):
            continue
        if previous:
            snaps = list_snapshots(run)
            last = select_snapshot(run, snapshot)
            k = [p.name for p in snaps].index(last.name)
            if k > 0:
                prev = run_outcome(run, imp.projectile, imp.target, imp.speed, snapshot_index(snaps[k - 1]))
                row["prev_time"] = prev["time"]
                row["prev_M_lr_over_M_tot"] = prev["M_lr_over_M_tot"]
        for key, (c_star, mu_bar) in LS12_CSTAR_MUBAR.items():
            row[f"ls12_{key}_Q_RD"] = ls12_qstar_rd(row["m_p"], row["m_t"], c_star, mu_bar)
        rows.append(row)
    return rows


def history(run_dir: str | Path) -> list[tuple[float, float]]:
    """(time, M_lr/M_tot) at every snapshot after the first of one run directory (is M_lr still changing?)."""
    from taisph.config import load_scenario

    run_dir = Path(run_dir)
    imp = load_scenario(run_dir / "scenario.toml").impact
    return [(r["time"], r["M_lr_over_M_tot"]) for r in
            (run_outcome(run_dir, imp.projectile, imp.target, imp.speed, snapshot_index(p))
             for p in list_snapshots(run_dir)[1:])]


def summary(rows: list[dict]) -> dict:
    """The fits of the module doc over the rows of :func:`sweep_outcomes`."""
    from taisph.campaign.qstar import qstar_from_points

    out: dict = {"points": rows}
    q_r = [r["Q_R"] for r in rows]
    f = [r["M_lr_over_M_tot"] for r in rows]
    try:
        out["fit_Q_R"] = fit_universal_law(q_r, f).as_dict()
    except TaisphError as exc:
        out["fit_Q_R"] = {"error": str(exc)}
    for key in LS12_CSTAR_MUBAR:
        try:
            x = [r["Q_R"] / r[f"ls12_{key}_Q_RD"] for r in rows]
            out[f"fit_over_ls12_{key}"] = fit_universal_law(x, f).as_dict()
        except TaisphError as exc:
            out[f"fit_over_ls12_{key}"] = {"error": str(exc)}
    try:
        out["ba99_qstar"] = qstar_from_points([r["Q"] for r in rows], [r["M_lr_over_M_t"] for r in rows]).as_dict()
    except TaisphError as exc:
        out["ba99_qstar"] = {"error": str(exc)}
    return out


def summary_text(out: dict) -> str:
    lines = [f"{'point':<40} {'N':>5} {'gamma':>7} {'Q_R J/kg':>10} {'Q J/kg':>10} {'Mlr/Mtot':>8} "
             f"{'prev':>7} {'Mlr/Mt':>7} {'Q_R/LS(h)':>9}"]
    for r in out["points"]:
        lines.append(f"{Path(r['run']).name[:40]:<40} {r['n_particles']:>5d} {r['gamma']:>7.4f} {r['Q_R']:>10.4g} "
                     f"{r['Q']:>10.4g} {r['M_lr_over_M_tot']:>8.4f} {r.get('prev_M_lr_over_M_tot', math.nan):>7.4f} "
                     f"{r['M_lr_over_M_t']:>7.4f} {r['Q_R'] / r['ls12_hydrodynamic_Q_RD']:>9.3f}"
                     + ("" if r["bound_converged"] else "  (bound set not converged)")
                     + ("" if r.get("finished", True) else f"  (unfinished, t = {r['time']:g} s)"))
    for key in ("fit_Q_R", "fit_over_ls12_hydrodynamic", "fit_over_ls12_small_bodies"):
        fit = out[key]
        if "error" in fit:
            lines.append(f"{key}: {fit['error']}")
        else:
            lines.append(f"{key}: s = {fit['s']:.3f}, x* = {fit['x_star']:.4g} ({fit['n_used']} points, "
                         f"rms {fit['rms']:.3f})")
    q = out["ba99_qstar"]
    lines.append(f"BA99 Q*_D: {q['error']}" if "error" in q else
                 f"BA99 Q*_D = {q['q_star']:.4g} J/kg, bracket [{q['q_lo']:.4g}, {q['q_hi']:.4g}]")
    return "\n".join(lines)


def plot_universal(out: dict, path: str | Path, key: str = "hydrodynamic") -> None:
    """M_lr/M_tot against Q_R (left) and against Q_R / Q*_RD(LS12, ``key``) (right), with the fitted lines and
    LS12's law; written to ``path`` (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = out["points"]
    q_r = np.array([r["Q_R"] for r in rows])
    f = np.array([r["M_lr_over_M_tot"] for r in rows])
    x = q_r / np.array([r[f"ls12_{key}_Q_RD"] for r in rows])
    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 2)
    ax[0].plot(q_r, f, "o")
    fit = out["fit_Q_R"]
    if "error" not in fit:
        qq = np.linspace(0, 1.8 * fit["x_star"], 50)
        ax[0].plot(qq, 0.5 + fit["s"] * (1 - qq / fit["x_star"]), "-",
                   label=f"fit: s = {fit['s']:.2f}, Q*_RD = {fit['x_star']:.3g} J/kg")
        ax[0].legend()
    ax[0].set_xlabel("Q_R (J/kg)")
    ax[0].set_ylabel("M_lr / M_tot (bound)")
    ax[1].plot(x, f, "o", label="taisph")
    xx = np.linspace(0, 1.8, 20)
    ax[1].plot(xx, 1 - 0.5 * xx, "k--", label="LS12: 1 - Q_R/(2 Q*_RD)")
    xs = np.linspace(1.8, max(2.0, float(np.nanmax(x))), 50)
    ax[1].plot(xs, 0.1 * (xs / 1.8) ** -1.5, "k:", label="LS12 super-catastrophic")
    ax[1].set_xscale("log")
    ax[1].set_xlabel(f"Q_R / Q*_RD (LS12 {key}, each point's mass ratio)")
    ax[1].legend()
    for a in ax:
        a.set_ylim(0, 1)
        a.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m taisph.campaign.gravity", description=__doc__.split("\n\n")[0])
    p.add_argument("sweep_dir")
    p.add_argument("--snapshot", default="last", help="snapshot of each point (default last)")
    p.add_argument("--json", help="write the points and fits to this file")
    p.add_argument("--plot", help="write M_lr/M_tot vs Q_R and vs Q_R/Q*_RD(LS12) to this PNG")
    p.add_argument("--history", action="store_true", help="also M_lr/M_tot at every snapshot of every point")
    p.add_argument("--unfinished", action="store_true", help="include the points still running (last snapshot)")
    args = p.parse_args(argv)
    try:
        snap = int(args.snapshot) if args.snapshot.isdigit() else args.snapshot
        rows = sweep_outcomes(args.sweep_dir, snap, unfinished=args.unfinished)
        if not rows:
            raise RunDirError(f"{args.sweep_dir}: no finished points under points/")
        out = summary(rows)
    except TaisphError as exc:
        print(f"taisph: error: {exc}", file=sys.stderr)
        return 2
    print(summary_text(out))
    if args.history:
        for r in rows:
            h = history(r["run"])
            out.setdefault("history", {})[r["run"]] = h
            print(f"{Path(r['run']).name}: " + ", ".join(f"t={t:g} s: {f:.4f}" for t, f in h))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    if args.plot:
        plot_universal(out, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["LS12_CSTAR_MUBAR", "UniversalFit", "fit_universal_law", "history", "ls12_qstar_rd", "plot_universal",
           "power_law_exponent", "q_reduced", "run_outcome", "summary", "sweep_outcomes"]
