"""Figures (PNG, matplotlib with the Agg backend: no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
