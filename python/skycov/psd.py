"""Temporal disturbance PSDs for the tip/tilt loop (one-sided, Hz, tilt angle per axis in mas²/Hz).

- :func:`turbulence_tilt` — frozen-flow tip (x) and tilt (y) of a profile, each layer with its
  own wind speed and direction (Conan, Rousset & Madec 1995); Parseval gives the Z-tilt variance.
- :func:`windshake_elt` — the ELT telescope wind-shake PSD (M2 wind 8 m/s, TIPTOP/MORFEO 2022
  file, provenance in ``data/``), optionally scaled to a requested rms.
- :func:`load_psd` — a user PSD file (CSV: frequency, x, y; units in the header).
- :func:`vibration` — damped resonance peaks.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import _core
from ._data import data_path, read_table
from ._validate import frequencies, number, positive
from .atmosphere import Atmosphere
from .telescope import Telescope
from .units import tilt_mas_per_m

_WINDSHAKE_FILE = "elt_windshake_psd_morfeo_8ms_2022.csv"
#: Diameter used to convert the wind-shake file's Zernike nm to angle (its header: D = 38.5 m).
WINDSHAKE_FILE_DIAMETER_M = 38.5


def turbulence_tilt(atm: Atmosphere, tel: Telescope, f_hz) -> tuple[np.ndarray, np.ndarray]:
    """Tip (x) and tilt (y) PSDs of the turbulence on axis, mas²/Hz one-sided at ``f_hz``.

    The axes differ when the winds are not isotropic. Layers without wind add a static tilt
    that has no temporal spectrum (:func:`turbulence_static_variance`)."""
    (tip, tilt), _ = _core.turbulence_tilt(atm._core, tel._core, frequencies("f_hz", f_hz))
    return tip, tilt


def turbulence_static_variance(atm: Atmosphere, tel: Telescope) -> float:
    """Per-axis tilt variance (mas²) of the layers with zero wind speed."""
    return _core.turbulence_tilt(atm._core, tel._core, np.array([1.0]))[1]


def _interp_loglog(f, f0, p0):
    """Log-log interpolation of a tabulated PSD; 0 outside the table's frequency range."""
    out = np.zeros_like(f)
    inside = (f >= f0[0]) & (f <= f0[-1])
    pos = p0 > 0
    lp = np.log(np.where(pos, p0, 1e-300))
    out[inside] = np.exp(np.interp(np.log(f[inside]), np.log(f0), lp))
    return out


def windshake_elt(f_hz, rms_mas: float | None = None, axis: str = "max",
                  file: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """ELT wind-shake tip (x) and tilt (y) PSDs in mas²/Hz at ``f_hz``.

    The bundled table (0.25–250 Hz, 1000 bins) is zero outside that
    range (it holds 173 mas rms on tilt, 7.3 mas on tip); it is interpolated linearly, which
    preserves the table's trapezoid integrals. ``rms_mas`` rescales both axes by one
    factor so that the rms of ``axis`` ("x", "y", "max": the larger axis, or "total":
    √(σx² + σy²)) over the bundled band equals it — e.g. 270 mas to match the seed's figure.
    ``file``: a wind-shake PSD in the bundled file's convention instead
    (:func:`read_windshake_file`), zero outside its own range.
    """
    f = frequencies("f_hz", f_hz)
    if file is None:
        rows = read_table(data_path(_WINDSHAKE_FILE))
        f0 = np.array([float(r["freq_Hz"]) for r in rows])
        k = (tilt_mas_per_m(WINDSHAKE_FILE_DIAMETER_M) * 1e-9) ** 2  # nm² of Zernike → mas²
        px = np.array([float(r["psd_tip_nm2_per_Hz"]) for r in rows]) * k
        py = np.array([float(r["psd_tilt_nm2_per_Hz"]) for r in rows]) * k
    else:
        f0, px, py = read_windshake_file(file)
    # Linear interpolation keeps the table's own trapezoid integrals (the header's rms values).
    inside = (f >= f0[0]) & (f <= f0[-1])
    x = np.where(inside, np.interp(f, f0, px), 0.0)
    y = np.where(inside, np.interp(f, f0, py), 0.0)
    if rms_mas is not None:
        scale = _rms_scale(f0, px, py, rms_mas, axis)
        x, y = x * scale, y * scale
    return x, y


#: the columns of a wind-shake file, in the bundled file's convention (Zernike nm²/Hz) or in angle
WINDSHAKE_COLUMNS = {"nm2": ("freq_Hz", "psd_tip_nm2_per_Hz", "psd_tilt_nm2_per_Hz"),
                     "mas2": ("freq_Hz", "psd_tip_mas2_per_Hz", "psd_tilt_mas2_per_Hz")}


def read_windshake_file(path: str | Path, key: str = "loop.windshake_file") -> tuple[np.ndarray, ...]:
    """A wind-shake PSD file (f Hz, tip mas²/Hz, tilt mas²/Hz) in the bundled file's convention:
    ``#`` comment lines, then the header ``freq_Hz,psd_tip_nm2_per_Hz,psd_tilt_nm2_per_Hz`` (Zernike
    tip/tilt wavefront nm²/Hz, converted with the angle 4a/D at D = 38.5 m — the bundled file's —
    or at the D of a ``# diameter_m = …`` line) or the same with ``_mas2_per_Hz``; then at least two
    rows of finite values, frequencies > 0 and increasing, PSDs ≥ 0. A bad file raises ValueError
    naming ``key``, the file and the line."""
    p = Path(path)
    where = f"{key} = {str(path)!r}"
    if not p.is_file():
        raise ValueError(f"invalid {where}: no such file")
    diameter = WINDSHAKE_FILE_DIAMETER_M
    header, rows = None, []
    with open(p, encoding="utf-8") as fh:
        for line_no, line in enumerate(fh, 1):
            text = line.strip()
            if not text:
                continue
            if text.startswith("#"):
                if "diameter_m" in text and "=" in text:
                    try:
                        diameter = float(text.split("=", 1)[1])
                    except ValueError:
                        raise ValueError(f"invalid {where}: line {line_no}: diameter_m must be a number") from None
                continue
            cells = [c.strip() for c in text.split(",")]
            if header is None:
                header = tuple(cells)
                if header not in WINDSHAKE_COLUMNS.values():
                    raise ValueError(f"invalid {where}: line {line_no}: header {','.join(cells)!r}; expected "
                                     f"{','.join(WINDSHAKE_COLUMNS['nm2'])} (Zernike nm²/Hz, the bundled file's "
                                     f"units) or {','.join(WINDSHAKE_COLUMNS['mas2'])}")
                continue
            try:
                vals = [float(c) for c in cells]
            except ValueError:
                raise ValueError(f"invalid {where}: line {line_no}: {text!r} is not three numbers") from None
            if len(vals) != 3 or not all(np.isfinite(vals)):
                raise ValueError(f"invalid {where}: line {line_no}: {text!r}: three finite numbers needed")
            if vals[1] < 0 or vals[2] < 0:
                raise ValueError(f"invalid {where}: line {line_no}: negative PSD {text!r}; a PSD is ≥ 0")
            if vals[0] <= 0 or (rows and vals[0] <= rows[-1][1][0]):
                raise ValueError(f"invalid {where}: line {line_no}: frequency {vals[0]:g} Hz; frequencies must "
                                 "be > 0 and increasing")
            rows.append((line_no, vals))
    if header is None or len(rows) < 2:
        raise ValueError(f"invalid {where}: needs a header and at least two rows")
    if not (math.isfinite(diameter) and diameter > 0):
        raise ValueError(f"invalid {where}: diameter_m = {diameter:g}: must be > 0 (m)")
    k = (tilt_mas_per_m(diameter) * 1e-9) ** 2 if header == WINDSHAKE_COLUMNS["nm2"] else 1.0
    a = np.array([v for _, v in rows])
    return a[:, 0], a[:, 1] * k, a[:, 2] * k


def telescope_jitter_white(f_hz, var_mas2: float, band_hz: float) -> np.ndarray:
    """The "white" telescope jitter: a flat PSD (mas²/Hz) of variance ``var_mas2`` over
    (0, ``band_hz``], zero above; on a grid the PSD is scaled so that its trapezoid over
    ``f_hz`` is the variance exactly (the grid starts above 0 Hz)."""
    f = frequencies("f_hz", f_hz)
    flat = np.where(f <= band_hz, 1.0, 0.0)
    area = np.trapezoid(flat, f)
    if var_mas2 == 0.0:
        return np.zeros_like(f)
    if not area > 0:
        raise ValueError(f"invalid loop.telescope_jitter_band_hz = {band_hz:g}: below the grid's first frequency "
                         f"({f[0]:g} Hz)")
    return flat * (var_mas2 / area)


def _rms_scale(f0, px, py, rms_mas: float, axis: str) -> float:
    rms_mas = number("rms_mas", rms_mas, lo=0.0, unit="mas")
    vx, vy = np.trapezoid(px, f0), np.trapezoid(py, f0)
    ref = {"x": vx, "y": vy, "max": max(vx, vy), "total": vx + vy}.get(axis)
    if ref is None:
        raise ValueError(f"invalid axis = {axis!r}: 'x', 'y', 'max' or 'total'")
    return rms_mas**2 / ref


def load_psd(path: str | Path, f_hz=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A user tip/tilt PSD from CSV with header ``freq_Hz,<x>,<y>`` where the x/y column names
    end in their unit: ``_mas2_per_Hz`` or ``_nm2_per_Hz`` (Zernike nm; then a comment line
    ``# diameter_m = 39`` must give the D used for the angle). Returns (f, x, y) in Hz and
    mas²/Hz, or interpolated at ``f_hz`` when given."""
    path = Path(path)
    diameter = None
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            s = line.strip()
            if s.startswith("#") and "diameter_m" in s and "=" in s:
                diameter = float(s.split("=", 1)[1])
    rows = read_table(path)
    if not rows:
        raise ValueError(f"invalid PSD file {path}: no rows")
    cols = list(rows[0].keys())
    if len(cols) < 3 or not cols[0].lower().startswith("freq"):
        raise ValueError(f"invalid PSD file {path}: needs columns frequency, x, y; has {cols}")
    scale = []
    for c in cols[1:3]:
        if c.endswith("_mas2_per_Hz"):
            scale.append(1.0)
        elif c.endswith("_nm2_per_Hz"):
            if diameter is None:
                raise ValueError(f"invalid PSD file {path}: column {c} is in Zernike nm²/Hz; add '# diameter_m = …'")
            scale.append((tilt_mas_per_m(diameter) * 1e-9) ** 2)
        else:
            raise ValueError(f"invalid PSD file {path}: column {c!r} must end in _mas2_per_Hz or _nm2_per_Hz")
    f = np.array([float(r[cols[0]]) for r in rows])
    x = np.array([float(r[cols[1]]) for r in rows]) * scale[0]
    y = np.array([float(r[cols[2]]) for r in rows]) * scale[1]
    for name, v in (("x", x), ("y", y)):
        _core.check_psd(f"{path.name}:{name}", f, v)
    if f_hz is None:
        return f, x, y
    fq = frequencies("f_hz", f_hz)
    return fq, _interp_loglog(fq, f, x), _interp_loglog(fq, f, y)


def vibration(f_hz, f0_hz: float, rms_mas: float, damping: float = 0.05) -> np.ndarray:
    """PSD (mas²/Hz) of a damped vibration: ∝ 1/((f0² − f²)² + (2ξf0f)²), ∫_0^∞ = rms²."""
    return _core.vibration(frequencies("f_hz", f_hz), float(f0_hz), float(rms_mas), float(damping))


def rms(f_hz, psd) -> float:
    """√∫ PSD df (trapezoid) over the given grid."""
    f = np.asarray(f_hz, dtype=float)
    return float(np.sqrt(np.trapezoid(np.asarray(psd, dtype=float), f)))


def offload_transient(duration_s: float, frame_rate_hz: float, amplitude_mas: float = 400.0, rise_s: float = 0.5,
                      period_s: float = 300.0, start_s: float = 1.0) -> np.ndarray:
    """The M1-3 off-load transient seen by M4 (seed §3.1: ≈ 400 mas every ≈ 5 min; the seed gives
    no shape). Adopted shape: a step of ``amplitude_mas`` reached through a raised-cosine ramp
    of ``rise_s``, starting at ``start_s`` and repeated every ``period_s`` with alternating sign.
    Returns frame samples (mas) over ``duration_s``."""
    duration_s = positive("duration_s", duration_s, unit="s")
    n = int(round(duration_s * frame_rate_hz))
    return _core.offload_transient(n, float(frame_rate_hz), float(amplitude_mas), float(rise_s), float(period_s),
                                   float(start_s))


def timeseries(f_hz, psd, frame_rate_hz: float, n: int, seed: int = 0, frame_average: bool = True) -> np.ndarray:
    """n samples (n a power of two) of a Gaussian process with the one-sided PSD at
    ``frame_rate_hz`` by spectral synthesis (deterministic in ``seed``); variance ≈ ∫_0^{fs/2} PSD.
    With ``frame_average`` (default) the samples are frame averages, as a WFS integrating over
    each frame sees them (PSD × sinc²(πf/fs)); feed them to :meth:`skycov.control.Loop.simulate`."""
    f = np.ascontiguousarray(np.ravel(f_hz), dtype=float)
    p = np.ascontiguousarray(np.ravel(psd), dtype=float)
    seed = number("seed", seed, lo=0, integer=True)
    return _core.psd_timeseries(f, p, float(frame_rate_hz), int(n), int(seed), bool(frame_average))
