"""Figures (PNG, matplotlib with the Agg backend: no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path) -> Path:
    """Write the figure as PNG and release it (long runs make many figures)."""
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def rtf_ntf(loops: dict, path: str | Path, f_hz=None) -> Path:
    """|RTF|² and |NTF|² of several loops (name → Loop) on log axes."""
    plt = _plt()
    path = Path(path)
    fs = max(lp.frame_rate_hz for lp in loops.values())
    f = np.geomspace(1e-2, fs / 2, 2000) if f_hz is None else np.asarray(f_hz, dtype=float)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for name, lp in loops.items():
        a.loglog(f, np.abs(lp.rtf(f)) ** 2, label=name)
        b.loglog(f, np.abs(lp.ntf(f)) ** 2, label=f"{name} (NPC {lp.noise_propagation():.2f})")
    a.set(title="Rejection |RTF|²", xlabel="frequency [Hz]", ylabel="power gain")
    b.set(title="Noise transfer |NTF|²", xlabel="frequency [Hz]")
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
        ax.axhline(1.0, color="k", lw=0.6)
        ax.legend(fontsize=8)
    return _save(plt, fig, path)


def transient(series: dict, frame_rate_hz: float, path: str | Path, disturbance=None) -> Path:
    """Residual time series (name → array, mas) of a transient, with the input on a twin axis."""
    plt = _plt()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    for name, r in series.items():
        t = np.arange(len(r)) / frame_rate_hz
        ax.plot(t, r, label=f"{name} (peak {np.max(np.abs(r)):.1f} mas)")
    ax.set(xlabel="time [s]", ylabel="residual [mas]", title="M1-3 off-load transient: residual tilt")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    if disturbance is not None:
        tw = ax.twinx()
        tw.plot(np.arange(len(disturbance)) / frame_rate_hz, disturbance, color="0.6", lw=0.8, ls="--")
        tw.set_ylabel("input [mas] (dashed)")
    return _save(plt, fig, path)


def jitter_vs_pde(one: dict, two: dict | None, path: str | Path) -> Path:
    """Seed Fig. 10: jitter versus PDE per aperture per frame at each off-axis angle; LQG solid,
    double integrator + lead dashed; one star (left) and two stars (right)."""
    plt = _plt()
    path = Path(path)
    panels = [(one, "1 tip/tilt star at (θ, 0)")] + ([(two, "2 stars at (±θ, 0)")] if two else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), constrained_layout=True,
                             squeeze=False)
    for ax, (res, title) in zip(axes[0], panels, strict=True):
        for i, th in enumerate(res["angles"]):
            line, = ax.loglog(res["pde"], res["lqg"][i], label=f"LQG-AR2, {th:g}''")
            if res.get("lead") is not None:
                ax.loglog(res["pde"], res["lead"][i], ls="--", color=line.get_color(), label=f"DI + lead, {th:g}''")
        ax.set(title=title, xlabel="PDE per aperture per frame", ylabel="residual jitter [mas, one axis]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return _save(plt, fig, path)


def tomography_vs_modes(res: dict, path: str | Path) -> Path:
    """Seed Fig. 8: open-loop error versus number of Zernike modes estimated, per N×N sensor,
    one panel per off-axis distance."""
    plt = _plt()
    path = Path(path)
    na = len(res["off_axis_arcsec"])
    fig, axes = plt.subplots(1, na, figsize=(4.6 * na, 4.0), constrained_layout=True, squeeze=False)
    for a, ax in enumerate(axes[0]):
        for i, n in enumerate(res["n_subapertures"]):
            ax.semilogy(res["n_modes"], res["error_mas"][a, i], marker="o", label=f"{n}x{n}")
        ax.set(title=f"{res['off_axis_arcsec'][a]:g}'' off axis, {res['pde']:g} PDE/frame",
               xlabel="Zernike modes estimated (Noll 2 … n)", ylabel="open-loop error [mas, one axis]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return _save(plt, fig, path)


def reconstructors(res: dict, path: str | Path) -> Path:
    """MMSE / GLAO average / virtual DM error versus the science direction's distance."""
    plt = _plt()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6, 4.2), constrained_layout=True)
    for k, label in (("mmse", "MMSE (spatio-angular)"), ("glao", "GLAO average"), ("virtual_dm", "virtual DM")):
        ax.plot(res["distances"], res[k], marker="o", label=label)
    ax.set(xlabel="science direction off axis [arcsec]", ylabel="open-loop error [mas, one axis]",
           title=f"3 stars on a {np.hypot(*res['stars'][0]):.0f}'' circle, {res['pde']:g} PDE/frame each")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(plt, fig, path)


def jitter_map(res: dict, path: str | Path) -> Path:
    """Jitter of one star versus its position in the technical field."""
    plt = _plt()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.6, 4.6), constrained_layout=True)
    x, y = res["x_arcsec"], res["y_arcsec"]
    im = ax.pcolormesh(x, y, res["jitter_mas"], shading="nearest", cmap="viridis")
    fig.colorbar(im, ax=ax, label="jitter [mas, one axis]")
    ax.set(xlabel="x [arcsec]", ylabel="y [arcsec]", aspect="equal",
           title=f"one star, {res['band']} = {res['mag']:g}, science on axis")
    return _save(plt, fig, path)


_METRIC_LABELS = {"strehl": "Strehl ratio threshold", "ee": "ensquared-energy threshold (spaxel)"}


def coverage_curve(result, path: str | Path, metric: str = "jitter", band: str | None = None) -> Path:
    """Coverage versus jitter threshold — or, with ``metric`` "strehl"/"ee", versus the science
    metric's threshold in ``band`` (fields at or above it) — with the 95 % Wilson band, and versus
    limiting H magnitude (seed Fig. 11) beside the Poisson probability of a star in the field."""
    plt = _plt()
    path = Path(path)
    if metric == "jitter":
        c, key, xlabel, xlim = result.curve, "threshold_mas", "jitter threshold [mas, one axis]", None
    else:
        c, key, xlim = result.metric_curve(metric, band), "threshold", (0, 1)
        xlabel = f"{_METRIC_LABELS[metric]} in {result.science_band(band)} (≥)"
    m = result.coverage_vs_magnitude()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    t = c[key].to_numpy()
    a.plot(t, 100 * c["coverage"].to_numpy(), color="C0")
    a.fill_between(t, 100 * c["coverage_lo"].to_numpy(), 100 * c["coverage_hi"].to_numpy(), color="C0", alpha=0.25)
    cfg = result.config
    a.set(xlabel=xlabel, ylabel="sky coverage [%]", ylim=(0, 100), xlim=xlim,
          title=f"{result.fields.num_rows:,} fields, b = {cfg['latitude_deg']:g}°, r = {cfg['radius_arcsec']:g}''")
    a.grid(True, alpha=0.3)
    b.plot(m["mag_H"].to_numpy(), 100 * m["coverage"].to_numpy(), marker="o", label="best asterism's star H ≤ m")
    b.plot(m["mag_H"].to_numpy(), 100 * m["p_at_least_one_star"].to_numpy(), ls="--",
           label="P(≥ 1 star with H ≤ m), count tables")
    b.set(xlabel="limiting H magnitude", ylabel="fraction of fields [%]", ylim=(0, 100),
          title="coverage versus limiting magnitude (seed Fig. 11)")
    b.grid(True, alpha=0.3)
    b.legend(fontsize=8)
    return _save(plt, fig, path)


def psf_field(tab: dict, spots, path: str | Path) -> Path:
    """Residual terms (nm rms) and the science / NGS-spot Strehl versus off-axis distance."""
    plt = _plt()
    path = Path(path)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    d = np.asarray(tab["distances"])
    for name in tab["terms"][0]:
        a.plot(d, np.sqrt([t[name] for t in tab["terms"]]), label=name, lw=2 if name == "total" else 1)
    a.set(xlabel="off-axis distance [arcsec]", ylabel="residual wavefront [nm rms]", yscale="log",
          title="HO loop residual (Fourier model)")
    a.legend(fontsize=8)
    for band in dict.fromkeys(r["band"] for r in tab["science"]):
        rows = [r for r in tab["science"] if r["band"] == band]
        b.plot([r["distance_arcsec"] for r in rows], [r["strehl"] for r in rows], label=f"science {band}")
    for band in dict.fromkeys(r["band"] for r in spots or []):
        rows = [r for r in spots if r["band"] == band]
        b.plot([r["distance_arcsec"] for r in rows], [r["strehl"] for r in rows], "--", label=f"NGS spot {band}")
    b.set(xlabel="off-axis distance [arcsec]", ylabel="Strehl ratio", yscale="log", title="Strehl across the field")
    b.legend(fontsize=8)
    return _save(plt, fig, path)
