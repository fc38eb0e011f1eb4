"""Closed-loop tip/tilt jitter of asterisms (seed §4.3, §5): one asterism from Python, or
batches through the same Rust kernel (``crates/skycov-core/src/budget.rs``).

    import skycov
    system = skycov.System.harmoni_ltao()
    stars = [(30.0, 0.0, {"H": 17.0, "J": 17.6}), (-20.0, 40.0, {"H": 18.5})]  # arcsec, mags
    r = skycov.evaluate_asterism(system, stars, science=(0.0, 0.0))
    r.jitter_mas, r.terms, r.frame_rate_hz, r.stars, r.science["K"]["strehl"]

Jitter convention (docs/conventions.md): per-axis rms ``jitter_x_mas`` (tip), ``jitter_y_mas``
(tilt) and the one-axis rms ``jitter_mas = √((σx² + σy²)/2)``; budget terms are variances in
mas², ``terms`` the mean of the two axes (so that Σ terms = jitter_mas²).

Science metrics (``[science]``, skycov.system.science): ``AsterismResult.science`` is
{band: {strehl, ee, fwhm_mas}} of the science PSF in the science direction (the HO residual PSD
there, tilt kept) convolved with the asterism's jitter ellipse (σx, σy), by a direct long
exposure; the batch's table gets ``strehl_<band>``, ``ee_<band>`` columns interpolated in the
system's jitter table of that direction (cached per direction).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from . import photometry
from ._validate import indices as row_indices
from ._validate import pair
from .control import _from_core
from .system.physics import star_arrays
from .units import RAD_TO_ARCSEC, one_axis_rms

TERMS = ("tomography", "noise", "temporal", "windshake", "vibration", "telescope_jitter")
_KERNEL = {"tomography": "tomography", "noise": "noise", "temporal": "temporal", "windshake": "windshake",
           "vibration": "vibration", "telescope_jitter": "telescope_jitter"}


@dataclass(frozen=True)
class StarInfo:
    """One guide star at the chosen frame rate."""

    x_arcsec: float
    y_arcsec: float
    photons_per_frame: float  # photo-electrons per sub-aperture per frame (the seed's PDE)
    snr: float
    sigma_mas: float  # slope noise rms per axis per sub-aperture
    usable: bool


@dataclass(frozen=True)
class AsterismResult:
    jitter_mas: float
    jitter_x_mas: float
    jitter_y_mas: float
    terms: dict
    terms_x: dict
    terms_y: dict
    frame_rate_hz: float
    controller: dict  # {"x": controller, "y": controller} (None when invalid)
    stars: list
    n_used: int
    valid: bool
    #: loop horizon per axis {"x", "y"} (ms): the pure delay best fitting the chosen
    #: controller's correction, at which the tomography is assessed (and, with
    #: reconstruction.prediction, predicted); docs/system.md §Loop horizon
    horizon_ms: dict | None = None
    #: the science metrics, computed on first use (a direction's PSD takes ~1 s): see
    #: :attr:`science`
    _science: object = field(default=None, repr=False, compare=False)

    @property
    def science(self) -> dict | None:
        """Science metrics per band {band: {"strehl", "ee", "fwhm_mas"}} with this jitter ellipse
        (ee: energy in the science.spaxel_mas square; see the module docstring), computed on first
        use and kept."""
        if callable(self._science):
            object.__setattr__(self, "_science", self._science())
        return self._science

    def __getstate__(self):
        # pickled with its metrics computed (the pending call holds the whole system)
        state = dict(self.__dict__)
        state["_science"] = self.science
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    def __str__(self) -> str:
        t = ", ".join(f"{k} {v:.3g}" for k, v in self.terms.items())
        state = f"{self.frame_rate_hz:g} Hz, {self.n_used} star(s) used" if self.valid else "no usable star"
        return f"jitter {self.jitter_mas:.2f} mas (x {self.jitter_x_mas:.2f}, y {self.jitter_y_mas:.2f}); {state}; {t}"


def _star_number(key: str, v) -> float:
    """A position or magnitude of one star: a number (NaN allowed, checked later), never a
    bool or a string (True would be read as 1)."""
    if isinstance(v, bool | np.bool_ | str | bytes) or v is None:
        raise ValueError(f"invalid {key} = {v!r}: a number")
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ValueError(f"invalid {key} = {v!r}: a number") from None


def _numeric_column(name: str, v) -> np.ndarray:
    """A star-table column as floats; a boolean or text column is refused by name (a boolean
    magnitude column would otherwise read as magnitude 1)."""
    v = np.asarray(v)
    if v.dtype.kind not in "iuf" and not (v.dtype.kind == "O" and all(
            isinstance(e, int | float) and not isinstance(e, bool) or e is None for e in v.tolist())):
        raise ValueError(f"invalid star table column {name!r} (dtype {v.dtype}): numbers are needed")
    return np.array([np.nan if e is None else e for e in v.tolist()], dtype=float) if v.dtype.kind == "O" else \
        np.asarray(v, dtype=float)


def stars_from(stars) -> tuple[np.ndarray, np.ndarray, dict]:
    """(x, y, {band: mags}) from a list of (x, y, {band: mag}), a pyarrow Table or an astropy
    Table with columns x_arcsec, y_arcsec, mag_<band>."""
    if isinstance(stars, pa.Table) or hasattr(stars, "colnames"):
        cols = stars.column_names if isinstance(stars, pa.Table) else list(stars.colnames)
        for c in ("x_arcsec", "y_arcsec"):
            if c not in cols:
                raise ValueError(f"invalid star table: missing column {c!r} (columns: {', '.join(cols)})")

        def col(c):
            v = stars[c]
            v = v.to_numpy(zero_copy_only=False) if isinstance(stars, pa.Table) else np.asarray(v)
            return _numeric_column(c, v)

        mags = {}
        for c in cols:
            if c.startswith("mag_"):
                mags[photometry.band_name(c[4:])] = col(c)
        return col("x_arcsec"), col("y_arcsec"), mags
    rows = list(stars)
    xs, ys, bands = [], [], set()
    for i, row in enumerate(rows):
        try:
            x, y, m = row
        except (TypeError, ValueError):
            raise ValueError(f"invalid stars[{i}] = {row!r}: (x_arcsec, y_arcsec, {{band: magnitude}})") from None
        if not isinstance(m, Mapping):
            raise ValueError(f"invalid stars[{i}] magnitudes = {m!r}: a {{band: magnitude}} dict")
        xs.append(_star_number(f"stars[{i}] x_arcsec", x))
        ys.append(_star_number(f"stars[{i}] y_arcsec", y))
        bands.update(photometry.band_name(b) for b in m)
    mags = {b: np.full(len(rows), np.nan) for b in bands}
    for i, (_, _, m) in enumerate(rows):
        for b, v in m.items():
            mags[photometry.band_name(b)][i] = _star_number(f"stars[{i}] mag_{b}", v)
    return np.array(xs), np.array(ys), mags


def kernel_stars(system, x, y, mags):
    """Arrays for the kernel (radians, e⁻/s, spot), with the checks that must never reach it."""
    n = x.size
    if n == 0:
        raise ValueError("invalid stars: at least one guide star")
    bad = ~(np.isfinite(x) & np.isfinite(y))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"invalid stars[{i}] position = ({x[i]}, {y[i]}): must be finite arcsec")
    r = np.hypot(x, y)
    out = r > system.field_radius_arcsec * (1 + 1e-12)
    if out.any():
        i = int(np.argmax(out))
        raise ValueError(f"invalid stars[{i}] position = ({x[i]:g}, {y[i]:g}) arcsec: {r[i]:.1f}'' off axis is "
                         f"outside the technical field (radius {system.field_radius_arcsec:g}'')")
    needed = system.lowfs.sensed_bands
    for b in needed:
        if b not in mags:
            raise ValueError(f"invalid stars: the sensor works in {system.lowfs.band}; give mag_{b} for every star")
        m = mags[b]
        nan = ~np.isfinite(m)
        if nan.any():
            i = int(np.argmax(nan))
            raise ValueError(f"invalid stars[{i}] mag_{b} = {m[i]}: a finite magnitude (drop the star or give it)")
    return star_arrays(system, x, y, system.star_flux(mags), mags)


def _check_duplicates(x, y, idx, where="stars"):
    pts = list(zip(np.round(x[idx], 9), np.round(y[idx], 9), strict=True))
    seen = {}
    for k, p in zip(idx, pts, strict=True):
        if p in seen:
            raise ValueError(f"invalid {where}: stars {seen[p]} and {k} are at the same position {p} arcsec; "
                             "merge or drop one")
        seen[p] = k


def _check_pickoff(system, x, y) -> None:
    """The pick-off arms' limits ([pickoff]): at most ``max_ngs`` stars, none inside the field's
    inner radius, no two closer than ``min_separation_arcsec`` (docs/system.md "Hardware limits")."""
    p = system.pickoff
    if x.size > p.max_ngs:
        raise ValueError(f"invalid stars: {x.size} guide stars; the system's pick-off arms track at most "
                         f"pickoff.max_ngs = {p.max_ngs}")
    inner = p.field_inner_radius_arcsec
    for i in range(x.size):
        if math.hypot(x[i], y[i]) < inner:
            raise ValueError(f"invalid stars[{i}] position = ({x[i]:g}, {y[i]:g}) arcsec: inside the technical "
                             f"field's inner radius pickoff.field_inner_radius_arcsec = {inner:g}''")
        for j in range(i + 1, x.size):
            d = math.hypot(x[i] - x[j], y[i] - y[j])
            if d < p.min_separation_arcsec:
                raise ValueError(f"invalid stars: stars {i} and {j} are {d:.3g}'' apart; two pick-off arms cannot "
                                 f"come closer than pickoff.min_separation_arcsec = {p.min_separation_arcsec:g}''")


def _science(science) -> tuple[float, float]:
    return pair("science", science, "an (x, y) direction in finite arcsec")


def _controller(prep, axis: int, node: int):
    """The controller of a table node, decoded with the table's template (which keeps what the
    core does not carry, e.g. an LQG's ``identified_from``)."""
    c = prep.core.node_controller(axis, int(node))
    return None if c is None else _from_core(c, prep.tables["xy"[axis]]._template)


def evaluate_asterism(system, stars, science=(0.0, 0.0)):
    """Closed-loop jitter of one asterism seen from ``science`` (arcsec; a list of directions
    gives a list of results). ``stars``: a list of (x_arcsec, y_arcsec, {band: magnitude}), or
    a pyarrow/astropy table with x_arcsec, y_arcsec, mag_<band>. Stars with a NaN magnitude in
    a sensed band, outside the technical field or at the same position raise ValueError, and so
    does an asterism the pick-off arms cannot make ([pickoff]: more than ``max_ngs`` stars, a star
    inside the inner radius, two closer than ``min_separation_arcsec``); stars below the SNR
    threshold are reported unusable and left out."""
    x, y, mags = stars_from(stars)
    _check_duplicates(x, y, np.arange(x.size))
    _check_pickoff(system, x, y)  # before the preparation: refused in no time
    prep = system.prepared()
    arrays = kernel_stars(system, x, y, mags)
    sci = np.asarray(science, dtype=float) if not isinstance(science, str) else None
    if sci is not None and sci.ndim == 2:
        return [_evaluate_one(system, prep, x, y, arrays, d) for d in sci]
    return _evaluate_one(system, prep, x, y, arrays, science)


def _evaluate_one(system, prep, x, y, arrays, science) -> AsterismResult:
    from .system import science as sci
    sx, sy = _science(science)
    b, (nph, snr, sig, usable) = prep.core.evaluate(arrays, (sx / RAD_TO_ARCSEC, sy / RAD_TO_ARCSEC))
    valid = bool(b["valid"][0])
    tx = {k: float(b[f"{_KERNEL[k]}_x"][0]) for k in TERMS}
    ty = {k: float(b[f"{_KERNEL[k]}_y"][0]) for k in TERMS}
    vx, vy = sum(tx.values()), sum(ty.values())
    ri = int(b["rate_index"][0])
    rate = float(prep.frame_rates_hz[ri]) if valid else float("nan")
    ctl = ({"x": _controller(prep, 0, b["node_x"][0]), "y": _controller(prep, 1, b["node_y"][0])} if valid
           else {"x": None, "y": None})
    infos = [StarInfo(float(x[i]), float(y[i]), float(nph[i]), float(snr[i]), float(sig[i]) * RAD_TO_ARCSEC * 1e3,
                      bool(usable[i])) for i in range(x.size)]
    return AsterismResult(
        jitter_mas=one_axis_rms(vx, vy), jitter_x_mas=math.sqrt(vx), jitter_y_mas=math.sqrt(vy),
        terms={k: 0.5 * (tx[k] + ty[k]) for k in TERMS}, terms_x=tx, terms_y=ty, frame_rate_hz=rate,
        controller=ctl, stars=infos, n_used=int(b["n_used"][0]), valid=valid,
        horizon_ms={a: float(b[f"horizon_s_{a}"][0]) * 1e3 if valid else float("nan") for a in ("x", "y")},
        _science=functools.partial(sci.direct, system, math.sqrt(vx), math.sqrt(vy), (sx, sy)))


def evaluate_asterisms(system, star_table, asterisms: Sequence[Sequence[int]], science=(0.0, 0.0)) -> pa.Table:
    """Batch evaluation (Rust, parallel, GIL released): ``asterisms`` lists row indices into
    ``star_table`` (pyarrow/astropy table or list as for :func:`evaluate_asterism`). Returns a
    pyarrow Table, one row per asterism: asterism_id, n_stars, n_used, valid, jitter_mas,
    jitter_x_mas, jitter_y_mas, var_<term> (mean of the axes, mas²) and var_<term>_x/_y,
    frame_rate_hz, horizon_ms_x/_y (the loop horizon of each axis's controller), and the science
    metrics strehl_<band>, ee_<band> (skycov.system.science, interpolated)."""
    prep = system.prepared()
    x, y, mags = stars_from(star_table)
    arrays = kernel_stars(system, x, y, mags)
    offsets = [0]
    indices = []
    for a, ast in enumerate(asterisms):
        idx = row_indices(f"asterisms[{a}]", ast, x.size)
        if not idx:
            raise ValueError(f"invalid asterisms[{a}]: at least one star index")
        _check_duplicates(x, y, np.array(idx), where=f"asterisms[{a}]")
        indices.extend(idx)
        offsets.append(len(indices))
    sx, sy = _science(science)
    b = prep.core.evaluate_batch(arrays, np.array(offsets, dtype=np.int64), np.array(indices, dtype=np.int64),
                                 np.array([sx / RAD_TO_ARCSEC]), np.array([sy / RAD_TO_ARCSEC]))
    vx = sum(b[f"{_KERNEL[k]}_x"] for k in TERMS)
    vy = sum(b[f"{_KERNEL[k]}_y"] for k in TERMS)
    valid = b["valid"]
    rate = np.where(valid, prep.frame_rates_hz[b["rate_index"]], np.nan)
    cols = {
        "asterism_id": pa.array(np.arange(len(offsets) - 1, dtype=np.uint32)),
        "n_stars": pa.array(np.diff(offsets).astype(np.uint32)),
        "n_used": pa.array(b["n_used"].astype(np.uint32)),
        "valid": pa.array(valid),
        "jitter_mas": pa.array(one_axis_rms(vx, vy)),
        "jitter_x_mas": pa.array(np.sqrt(vx)),
        "jitter_y_mas": pa.array(np.sqrt(vy)),
    }
    for k in TERMS:
        cols[f"var_{k}"] = pa.array(0.5 * (b[f"{_KERNEL[k]}_x"] + b[f"{_KERNEL[k]}_y"]))
    for k in TERMS:
        cols[f"var_{k}_x"] = pa.array(b[f"{_KERNEL[k]}_x"])
        cols[f"var_{k}_y"] = pa.array(b[f"{_KERNEL[k]}_y"])
    cols["frame_rate_hz"] = pa.array(rate)
    for a in ("x", "y"):
        cols[f"horizon_ms_{a}"] = pa.array(np.where(valid, b[f"horizon_s_{a}"] * 1e3, np.nan))
    from .coverage.evaluate import with_science

    return with_science(system, pa.table(cols), (sx, sy))
