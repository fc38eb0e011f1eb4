"""The noise-curve figure in the form of the seed's Fig. 2 (Correia et al. 2016): slope-error rms
per axis [mas] against the PDE per sub-aperture per frame, log-log, one curve per sensor size,
the simulation solid (with its ±2 SE band) and the analytic model dashed beside it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .plots import _plt, _save


def noise_curves(rows: list[dict], path: str | Path, title: str | None = None) -> Path:
    """Figure of :func:`skycov.noise_curves.simulate`'s rows (one curve per ``n_sub``)."""
    plt = _plt()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7.5, 5.2), constrained_layout=True)
    sizes = sorted({r["n_sub"] for r in rows})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, n in enumerate(sizes):
        rs = sorted((r for r in rows if r["n_sub"] == n), key=lambda r: r["photons"])
        x = np.array([r["photons"] for r in rs])
        y = np.array([r["sim_rms_mas"] for r in rs])
        se = np.array([r["sim_rms_se_mas"] for r in rs])
        c = colours[i % len(colours)]
        ax.loglog(x, y, "-o", ms=3, color=c, label=f"{n}x{n} simulated")
        ax.fill_between(x, np.maximum(y - 2 * se, 1e-6), y + 2 * se, color=c, alpha=0.2, lw=0)
        ax.loglog(x, [r["analytic_rms_mas"] for r in rs], "--", color=c, lw=1.0, label=f"{n}x{n} analytic")
    ax.set(xlabel="PDE per sub-aperture per frame [e⁻]", ylabel="slope error rms per axis [mas]",
           title=title or "LO WFS noise curves (seed Fig. 2 form)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return _save(plt, fig, path)
