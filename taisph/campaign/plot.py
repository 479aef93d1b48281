"""PNG plots of a sweep directory (``taisph plot SWEEP_DIR``), from its ``outcomes.csv``.

For every varied key ``K``: ``plots/outcome_vs_<K>.png``, the largest and second remnant mass fractions,
the fully damaged mass fraction (left axis) and the number of fragments (right axis) against ``K``; with
more varied keys, one line per combination of the others' values.  If the table has a finite Q for two or
more points, ``plots/largest_vs_Q.png``: M_lr/M_t against Q (log), with the level ½ of Q*_D.
Matplotlib's Agg canvas, no pyplot (as :mod:`taisph.plot`).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from matplotlib.figure import Figure

from taisph.campaign.sweep import read_sweep_file
from taisph.campaign.table import read_table
from taisph.errors import RunDirError
from taisph.io.figure import save_figure

QUANTITIES = (("largest_mass_fraction", "largest remnant M_lr/M_t", "-o"),
              ("second_mass_fraction", "second remnant M_2/M_t", "--s"),
              ("damaged_mass_fraction", "fully damaged (D = 1)", ":^"))



def _number(v) -> float | None:
    return float(v) if isinstance(v, float) else None


def plot_sweep(sweep_dir: str | Path) -> list[Path]:
    sweep_dir = Path(sweep_dir)
    meta = read_sweep_file(sweep_dir)
    table = sweep_dir / "outcomes.csv"
    if not table.is_file():
        raise RunDirError(f"{sweep_dir}: no outcomes.csv (the sweep has not finished a pass)")
    rows = [r for r in read_table(table) if r.get("status") == "done"]
    if not rows:
        raise RunDirError(f"{table}: no finished point to plot")
    varied = list(meta["varied"])
    files = []
    for key in varied:
        others = [k for k in varied if k != key]
        groups: dict[tuple, list[dict]] = {}
        for r in rows:
            groups.setdefault(tuple(str(r[k]) for k in others), []).append(r)
        numeric = all(_number(r[key]) is not None for r in rows)
        labels = sorted({str(r[key]) for r in rows}) if not numeric else None
        fig = Figure(figsize=(7.5, 4.8))
        ax = fig.add_subplot(1, 1, 1)
        ax2 = ax.twinx()
        for gi, (gkey, grp) in enumerate(sorted(groups.items())):
            grp = sorted(grp, key=lambda r: r[key] if numeric else labels.index(str(r[key])))
            x = [r[key] if numeric else labels.index(str(r[key])) for r in grp]
            tag = ", ".join(f"{k}={v}" for k, v in zip(others, gkey, strict=True))
            colour = f"C{gi % 10}"
            for col, label, style in QUANTITIES:
                ax.plot(x, [r[col] for r in grp], style, color=colour,
                        label=f"{label}" + (f" ({tag})" if tag else ""))
            ax2.plot(x, [r["n_fragments"] for r in grp], "x", color=colour, alpha=0.6)
        if not numeric:
            ax.set_xticks(range(len(labels)), labels)
        ax.set_xlabel(key)
        ax.set_ylabel("mass fraction of the target")
        ax.set_ylim(-0.02, 1.02)
        ax2.set_ylabel("fragments (x)")
        ax.legend(fontsize=7, loc="best")
        ax.set_title(f"sweep {sweep_dir.name}: outcome vs {key}")
        fig.tight_layout()
        files.append(save_figure(fig, sweep_dir / "plots" / f"outcome_vs_{re.sub(r'[^A-Za-z0-9._-]', '_', key)}.png"))
    qs = [(r["Q"], r["largest_mass_fraction"]) for r in rows
          if _number(r.get("Q")) is not None and math.isfinite(r["Q"]) and r["Q"] > 0]
    if len(qs) >= 2:
        qs.sort()
        fig = Figure(figsize=(6.5, 4.5))
        ax = fig.add_subplot(1, 1, 1)
        ax.semilogx([q for q, _ in qs], [f for _, f in qs], "o-")
        ax.axhline(0.5, color="grey", ls="--", lw=0.8, label="M_lr/M_t = 1/2 (Q*_D)")
        ax.set_xlabel("Q = m_p v^2 / (2 M_t)  [J/kg]")
        ax.set_ylabel("M_lr / M_t")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=8)
        fig.tight_layout()
        files.append(save_figure(fig, sweep_dir / "plots" / "largest_vs_Q.png"))
    return files


__all__ = ["plot_sweep"]
