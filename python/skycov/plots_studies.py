"""Figures of the studies of issue #13 (PNG, Agg backend, the style of :mod:`skycov.plots`): coverage
versus zenith angle per profile and latitude, the sensitivity tornado, the jitter table."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .plots import _plt, _save


def _col(table, name) -> np.ndarray:
    return np.asarray(table[name].to_pylist())


def sweep_figure(result, path: str | Path) -> Path:
    """Coverage versus zenith angle, one line per profile (95 % Wilson bars), a column of panels
    per latitude and a row per threshold."""
    plt = _plt()
    path = Path(path)
    t = result.table
    cfg = result.config
    lats, ths, profs = cfg["latitudes_deg"], cfg["thresholds_mas"], cfg["profiles"]
    fig, axes = plt.subplots(len(ths), len(lats), figsize=(3.6 * len(lats), 2.9 * len(ths)), squeeze=False,
                             sharex=True, sharey="row", constrained_layout=True)
    prof, lat, zen = _col(t, "profile"), _col(t, "latitude_deg"), _col(t, "zenith_deg")
    for i, th in enumerate(ths):
        c, lo, hi = (_col(t, f"coverage_{th:g}mas{s}") for s in ("", "_lo", "_hi"))
        for k, b in enumerate(lats):
            ax = axes[i, k]
            for p in profs:
                m = (prof == p) & (lat == b)
                o = np.argsort(zen[m])
                ax.errorbar(zen[m][o], 100 * c[m][o], yerr=100 * np.vstack([c[m][o] - lo[m][o], hi[m][o] - c[m][o]]),
                            marker="o", ms=3, capsize=2, label=p)
            ax.set(title=f"b = {b:g}°, jitter ≤ {th:g} mas", xlabel="zenith angle [deg]" if i == len(ths) - 1 else "")
            if k == 0:
                ax.set_ylabel("coverage [%]")
            ax.grid(True, alpha=0.3)
            if not np.any(c[lat == b] > 0):
                # a threshold no cell reaches (e.g. below the residual floor): say so, else the
                # panel shows only the Wilson upper bounds of zero
                ax.text(0.5, 0.5, f"no field ≤ {th:g} mas in any cell\n(95 % upper bound "
                        f"{100 * float(np.max(hi[lat == b])):.2g} %)", transform=ax.transAxes, ha="center",
                        va="center", fontsize=8, bbox={"facecolor": "white", "edgecolor": "none"})
    axes[-1, 0].legend(fontsize=7, loc="lower left")  # the lines fall to the right: this corner is free
    fig.suptitle(f"Sky coverage vs conditions (L0 = {cfg['L0_m']:g} m, {cfg['n_fields']:,} fields per cell)")
    return _save(plt, fig, path)


def tornado(result, path: str | Path) -> Path:
    """Tornado chart: Δ coverage (points of %) per step and direction at each threshold, and Δ
    median jitter, steps sorted by their largest |Δ| at the first threshold (±1σ paired bars)."""
    plt = _plt()
    path = Path(path)
    rows = [r for r in result.table.to_pylist() if r["step"] != "baseline"]
    ths = result.config["thresholds_mas"]
    steps = list(dict.fromkeys(r["step"] for r in rows))
    key = f"delta_{ths[0]:g}mas"
    steps.sort(key=lambda s: max(abs(r[key]) for r in rows if r["step"] == s))
    panels = [(f"delta_{t:g}mas", f"Δ coverage at ≤ {t:g} mas [points]", 100.0) for t in ths]
    panels.append(("delta_median_jitter_mas", "Δ median jitter [mas]", 1.0))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.7 * len(panels) + 1.5, 0.42 * len(steps) + 1.6),
                             sharey=True, constrained_layout=True, squeeze=False)
    ypos = {s: i for i, s in enumerate(steps)}
    for ax, (k, title, scale) in zip(axes[0], panels, strict=True):
        se_key = f"{k}_se" if k != "delta_median_jitter_mas" else "delta_median_jitter_se"
        for r in rows:
            y = ypos[r["step"]]
            v = r[k] * scale if np.isfinite(r[k]) else 0.0
            first = r["variant"] == next(x["variant"] for x in rows if x["step"] == r["step"])
            ax.barh(y + (-0.18 if first else 0.18), v, height=0.34, color="C0" if first else "C3",
                    xerr=r[se_key] * scale if np.isfinite(r[se_key]) else None, capsize=2)
            ax.annotate(r["variant"], (v, y + (-0.18 if first else 0.18)), fontsize=6, va="center",
                        ha="left" if v >= 0 else "right", xytext=(3 if v >= 0 else -3, 0), textcoords="offset points")
        ax.axvline(0.0, color="k", lw=0.7)
        ax.set(title=title)
        ax.grid(True, axis="x", alpha=0.3)
    axes[0, 0].set_yticks(range(len(steps)), steps)
    base = next(r for r in result.table.to_pylist() if r["step"] == "baseline")
    fig.suptitle(f"Sensitivity of the coverage (baseline: {100 * base[f'coverage_{ths[0]:g}mas']:.1f} % at ≤ "
                 f"{ths[0]:g} mas, median {base['median_jitter_mas']:.2f} mas; {base['n_fields']:,} common fields)",
                 fontsize=9)
    return _save(plt, fig, path)


def jitter_table_figure(result, path: str | Path) -> Path:
    """Jitter versus H magnitude, a line per distance (solid: 1 star, dashed: 2 stars at ±d), a
    panel per condition."""
    plt = _plt()
    path = Path(path)
    t = result.table
    prof, zen = _col(t, "profile"), _col(t, "zenith_deg")
    conds = list(dict.fromkeys(zip(prof.tolist(), zen.tolist(), strict=True)))
    n = len(conds)
    ncol = min(n, 3)
    nrow = -(-n // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.4 * ncol, 3.5 * nrow), squeeze=False, sharex=True, sharey=True,
                             constrained_layout=True)
    ns, mag, dist, j = _col(t, "n_stars"), _col(t, "mag_H"), _col(t, "distance_arcsec"), _col(t, "jitter_mas")
    dists = sorted(set(dist.tolist()))
    for a, (p, z) in enumerate(conds):
        ax = axes[a // ncol, a % ncol]
        for k, d in enumerate(dists):
            for s, ls in ((1, "-"), (2, "--")):
                m = (prof == p) & (zen == z) & (dist == d) & (ns == s)
                if m.any():
                    o = np.argsort(mag[m])
                    ax.semilogy(mag[m][o], j[m][o], ls=ls, color=f"C{k % 10}", label=f"{d:g}''" if s == 1 else None)
        ax.set(title=f"{p}, z = {z:g}°", xlabel="H magnitude", ylabel="jitter [mas, one axis]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7, title="distance (— 1 star, -- 2 at ±d)", title_fontsize=7)
    for a in range(n, nrow * ncol):
        axes[a // ncol, a % ncol].set_visible(False)
    return _save(plt, fig, path)
