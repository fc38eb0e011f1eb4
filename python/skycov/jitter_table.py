"""The jitter table instrument simulators consume (issue #13): the closed-loop tip/tilt jitter (per
axis and one-axis total) and the science Strehl / ensquared-energy loss it causes, versus NGS
magnitude × off-axis distance × condition (profile, zenith angle), for 1 and 2 guide stars.

    import skycov.jitter_table as jt
    res = jt.build(skycov.System.harmoni_ltao())
    res.table      # one row per (condition, n_stars, mag_H, distance)
    res.write("runs/jitter_table")   # jitter_table.parquet/.csv (system TOML in the metadata) + .png

Geometry (science on axis): 1 star at (d, 0); 2 stars of equal magnitude at (+d, 0) and (−d, 0),
symmetric about the axis (no 2-star row at d = 0: two stars cannot share a position). Colours:
the median colours of the bundled star-colour table at that H (skycov.starfield, b = 90° table),
so systems sensing J, K or the wide I–K band get consistent magnitudes. The jitter comes from
:func:`skycov.evaluate_asterisms` (one Rust batch per condition), with the frame rate and
controller chosen per asterism as in a coverage run.

Science loss: the on-axis long-exposure PSF of the system's high-order residual (the Fourier
model of ``[ho]``: :meth:`skycov.System.high_order_loop`, :meth:`~skycov.System.psd_grid`),
convolved with the Gaussian jitter ellipse (σx, σy) (skycov.psf, ``LongExposure.jitter_grid``,
exact on the OTF grid): Strehl loss 1 − S(σ)/S(0), ensquared-energy loss 1 − E(σ)/E(0) in a
square spaxel.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from . import photometry, psf, starfield
from ._validate import bad, number, positive
from .asterism import evaluate_asterisms
from .conditions import check_profiles, check_zeniths, condition_system, write_table
from .progress import Progress

DEFAULT_MAGS = tuple(np.round(np.arange(10.0, 20.01, 0.5), 2))
DEFAULT_DISTANCES = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
DEFAULT_PROFILES = ("eso-q1", "eso-median", "eso-q4")
DEFAULT_ZENITHS = (0.0, 30.0)
SCIENCE_BANDS = ("J", "H", "K")
#: at most this many (magnitude × distance) points per condition (the batch holds 2 per point)
MAX_POINTS = 100_000


def star_table(mags, distances) -> tuple[pa.Table, list, list]:
    """Stars of the table's geometry and the asterisms: (stars, [(n_stars, mag, d, rows)…])."""
    h_list, x_list, pts = [], [], []
    for m in mags:
        for d in distances:
            a = len(h_list)
            h_list.append(m)
            x_list.append(d)
            pts.append((1, m, d, [a]))
            if d > 0:
                h_list.append(m)
                x_list.append(-d)
                pts.append((2, m, d, [a, a + 1]))
    h = np.array(h_list, dtype=float)
    col = starfield.StarCountModel(90.0).colours(h, np.full(h.size, 0.5))  # the median colours
    mags_b = {"H": h, "J": h + col["J-H"], "K": h - col["H-K"], "I": h + col["I-H"], "R": h + col["R-H"],
              "V": h + col["V-H"]}
    cols = {"x_arcsec": pa.array(np.array(x_list, dtype=float)), "y_arcsec": pa.array(np.zeros(h.size))}
    for b in starfield.BANDS_OUT:
        cols[f"mag_{b}"] = pa.array(mags_b[b])
    return pa.table(cols), pts


def science_psfs(system, bands) -> dict:
    """The on-axis long-exposure PSF (no jitter) per band, from the system's science table's PSD
    (:meth:`skycov.System.science_table`, computed once with the preparation)."""
    t = system.science_table()
    return {b: psf.LongExposure(t.psd, t.dk, photometry.band_wavelength_m(b), system.telescope) for b in bands}


def science_loss(exposure: psf.LongExposure, jx, jy, spaxel_mas: float) -> dict:
    """Strehl and spaxel energy with jitter (σx, σy) per row, and their losses against no jitter
    (one jitter_grid over the distinct σ values; NaN where the jitter is not finite)."""
    jx, jy = np.asarray(jx, dtype=float), np.asarray(jy, dtype=float)
    ok = np.isfinite(jx) & np.isfinite(jy)
    ux, ix = np.unique(jx[ok], return_inverse=True)
    uy, iy = np.unique(jy[ok], return_inverse=True)
    s0, e0 = exposure.strehl, exposure.encircled_energy(spaxel_mas, shape="square")
    s, e = np.full(jx.size, np.nan), np.full(jx.size, np.nan)
    if ok.any():
        gs, ge = exposure.jitter_grid(ux, uy, square_mas=spaxel_mas)  # len(σy) × len(σx)
        s[ok], e[ok] = gs[iy, ix], ge[iy, ix]
    return {"strehl": s, "strehl_loss": 1.0 - s / s0, "ee": e, "ee_loss": 1.0 - e / e0,
            "strehl_nojitter": s0, "ee_nojitter": e0}


@dataclass
class JitterTableResult:
    table: pa.Table
    config: dict = field(default_factory=dict)

    def write(self, out_dir, stem: str = "jitter_table") -> list:
        from . import plots_studies

        paths = write_table(self.table, self.config, out_dir, stem)
        paths.append(plots_studies.jitter_table_figure(self, Path(out_dir) / f"{stem}.png"))
        return paths


def condition_rows(system, mags, distances, bands, spaxel_mas: float) -> list[dict]:
    """The table's rows of one system (one condition)."""
    stars, pts = star_table(mags, distances)
    b = evaluate_asterisms(system, stars, [p[3] for p in pts])
    jx, jy = b["jitter_x_mas"].to_numpy(), b["jitter_y_mas"].to_numpy()
    valid = b["valid"].to_numpy()
    jx, jy = np.where(valid, jx, np.nan), np.where(valid, jy, np.nan)
    losses = {band: science_loss(e, jx, jy, spaxel_mas) for band, e in science_psfs(system, bands).items()}
    j = b["jitter_mas"].to_numpy()
    cols = {k: b[k].to_numpy() for k in ("frame_rate_hz", "n_used", "var_tomography", "var_noise", "var_temporal",
                                           "var_windshake", "var_vibration", "var_telescope_jitter")}
    rows = []
    for i, (n, m, d, _) in enumerate(pts):
        r = {"n_stars": n, "mag_H": float(m), "distance_arcsec": float(d), "valid": bool(valid[i]),
             "jitter_mas": float(j[i]) if valid[i] else float("nan"), "jitter_x_mas": float(jx[i]),
             "jitter_y_mas": float(jy[i])}
        r.update({k: float(v[i]) if valid[i] else float("nan") for k, v in cols.items() if k != "n_used"})
        r["n_used"] = int(cols["n_used"][i])
        for band, L in losses.items():
            for k in ("strehl", "strehl_loss", "ee", "ee_loss"):
                r[f"{k}_{band}"] = float(L[k][i])
            r[f"strehl_nojitter_{band}"] = float(L["strehl_nojitter"])
        rows.append(r)
    return rows


def build(system=None, *, mags=DEFAULT_MAGS, distances=DEFAULT_DISTANCES, profiles=DEFAULT_PROFILES,
          zeniths=DEFAULT_ZENITHS, L0_m: float | None = None, bands=None, spaxel_mas: float | None = None,
          progress: bool = False, command: str = "") -> JitterTableResult:  # noqa: N803
    """The jitter table of ``system`` (default: the HARMONI preset) for every condition
    (profile × zenith, outer scale ``L0_m``, default the system's); with ``profiles=None`` the
    system's own atmosphere at each zenith angle. ``bands`` and ``spaxel_mas`` default to the
    system's ``[science]`` section (the coverage run's metrics)."""
    from .conditions import check_L0
    from .system import System

    system = System.harmoni_ltao() if system is None else system
    mags = [number(f"mags[{i}]", m, lo=-5.0, hi=30.0, unit="(H magnitude)") for i, m in enumerate(mags)]
    distances = [number(f"distances[{i}]", d, lo=0.0, hi=system.field_radius_arcsec,
                        unit=f"arcsec (within the technical field, {system.field_radius_arcsec:g}'')")
                 for i, d in enumerate(distances)]
    if not mags or not distances:
        raise bad("mags" if not mags else "distances", [], "at least one value")
    if len(mags) * len(distances) > MAX_POINTS:
        raise bad("mags", f"{len(mags)} × {len(distances)} distances", f"at most {MAX_POINTS} points per condition")
    if len(set(distances)) != len(distances) or len(set(mags)) != len(mags):
        key = "distances" if len(set(distances)) != len(distances) else "mags"
        raise bad(key, "repeated values", "distinct values")
    bands = tuple(system.science.bands if bands is None else bands)
    for i, band in enumerate(bands):
        if band not in SCIENCE_BANDS:
            raise bad(f"bands[{i}]", band, f"one of {', '.join(SCIENCE_BANDS)}")
    spaxel_mas = positive("spaxel_mas", system.science.spaxel_mas if spaxel_mas is None else spaxel_mas, unit="mas")
    zeniths = check_zeniths(zeniths)
    own = profiles is None
    profiles = (system.atmosphere.name,) if own else check_profiles(profiles)
    L0 = check_L0(system.atmosphere.L0_m if L0_m is None else L0_m)  # noqa: N806
    bar = Progress(len(profiles) * len(zeniths), progress, unit="conditions")
    rows, t0 = [], time.perf_counter()
    for p in profiles:
        for z in zeniths:
            s = (system.with_(atmosphere=system.atmosphere.with_(zenith_deg=z, L0_m=L0)) if own
                 else condition_system(system, p, z, L0))
            seeing = s.atmosphere.seeing_arcsec()
            for r in condition_rows(s, mags, distances, bands, spaxel_mas):
                rows.append({"profile": p, "zenith_deg": z, "L0_m": L0, "seeing_los_arcsec": seeing, **r})
            bar.update(f"{p}, z = {z:g}°")
    cfg = {"study": "jitter table", "profiles": list(profiles), "zeniths_deg": list(zeniths), "L0_m": L0,
           "mags_H": list(mags), "distances_arcsec": list(distances), "bands": list(bands), "spaxel_mas": spaxel_mas,
           "geometry": "1 star at (d, 0); 2 stars of equal magnitude at (±d, 0); science on axis; median colours",
           "command": command, "wall_s": time.perf_counter() - t0, "system_toml": system.to_toml()}
    return JitterTableResult(pa.Table.from_pylist(rows), cfg)
