"""Which assumption matters: one-at-a-time steps of the preset's assumptions (issue #13).

    import skycov.sensitivity as sens
    res = sens.run(skycov.System.harmoni_ltao(), n_fields=20_000)
    res.table      # per step and direction: Δ coverage at the thresholds, Δ median jitter, their MC errors
    res.write("runs/sensitivity")   # sensitivity.parquet/.csv and the tornado chart sensitivity.png

The steps are data (:class:`Step`, :class:`Variant`): a name, a description with the source of
the baseline value, and per direction a function System → System, run options of
:func:`skycov.run_coverage` or a transform of the star fields. :func:`default_steps` lists the
preset's; add a step by appending one (the lead adds the residual-floor and max-NGS steps here).

**Common random numbers.** The baseline and every variant run the same seed on the same star
fields (field k of a seed is the same whatever the system: skycov.starfield), so a Δ is the
effect of the step, field by field, not the difference of two independent samples. Its Monte
Carlo error is the paired one: for coverage, d_k = 1[variant covers k] − 1[baseline covers k] and
σ_Δ = √((⟨d²⟩ − Δ²)/n) (only fields that change state contribute), beside the unpaired
√(p₁(1−p₁)/n + p₀(1−p₀)/n) of two independent runs; for the median jitter, a paired bootstrap
(fields resampled jointly).

**Star counts ±20 %.** The counts enter as the Poisson mean of stars per field (skycov.starfield:
N(≤ H)·area). Scaling the density by f < 1 thins each field's stars independently with
probability f; f > 1 adds the stars of an independent field of the same latitude thinned to
f − 1. A thinned Poisson process is Poisson with the mean scaled and the same magnitude and
position laws, and the union of independent ones adds their means [Kingman 1993, Poisson
Processes, §2.2 superposition, §5.1 colouring], so both are the star counts ×f — drawn from the
baseline's own fields (common random numbers), through the same search.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from . import psd, starfield
from ._validate import bad, number, whole
from .conditions import MAX_FIELDS_PER_CELL, check_run_options, check_thresholds, write_table
from .coverage import CoverageResult, evaluate_fields, run_coverage
from .progress import Progress

DEFAULT_THRESHOLDS = (1.0, 2.0, 5.0)
#: the draw number of the thinning uniforms (skycov.starfield uses draws 0–5 per star)
THIN_DRAW = 16
#: salt of the seed of the superposed fields (independent of the baseline's)
EXTRA_SEED_SALT = 0x5EED_5CA1_E000_0013
BOOTSTRAP = 200


@dataclass(frozen=True)
class Variant:
    """One direction of a step: ``system`` (System → System), ``run`` (keywords of
    :func:`skycov.run_coverage` replacing the baseline's), ``stars`` (stars table, run config,
    first field id, number of fields → stars table: a transform of the star fields)."""

    label: str
    system: Callable | None = None
    run: Mapping = field(default_factory=dict)
    stars: Callable | None = None


@dataclass(frozen=True)
class Step:
    name: str
    description: str
    variants: tuple


# -- the preset's steps ----------------------------------------------------------------------------
def _lowfs(**changes) -> Callable:
    return lambda s: s.with_(lowfs=dataclasses.replace(s.lowfs, **changes))


def _scaled_bands(attr: str, factor: float) -> Callable:
    """Scale a per-band lowfs value (qe, throughput) by ``factor`` (refused beyond 1)."""
    def f(s):
        v = getattr(s.lowfs, attr)
        return s.with_(lowfs=dataclasses.replace(s.lowfs, **{attr: {b: x * factor for b, x in v.items()}}))
    return f


def _loop(**changes) -> Callable:
    return lambda s: s.with_(loop=dataclasses.replace(s.loop, **changes))


def windshake_rms_mas(system) -> float:
    """The wind shake's rms on its larger axis (mas): the system's rescaling, or the bundled PSD's
    own (its trapezoid integral over 0.25–250 Hz, skycov.psd.windshake_elt)."""
    if system.loop.windshake_rms_mas is not None:
        return float(system.loop.windshake_rms_mas)
    f = np.linspace(0.25, 250.0, 400_001)
    x, y = psd.windshake_elt(f)
    return float(math.sqrt(max(np.trapezoid(x, f), np.trapezoid(y, f))))


#: the vibration of the floor step: one damped peak at 30 Hz (the dominant telescope vibration at
#: Keck, Neyman 2009 KAON 680), 1 mas rms per axis — an assumption (no public ELT spectrum)
VIBRATION_30HZ = {"axis": "both", "f0_hz": 30.0, "rms_mas": 1.0, "damping": 0.05}


def _pickoff(**changes) -> Callable:
    return lambda s: s.with_(pickoff=dataclasses.replace(s.pickoff, **changes))


def _windshake(factor: float) -> Callable:
    return lambda s: s.with_(loop=dataclasses.replace(s.loop, windshake_rms_mas=factor * windshake_rms_mas(s)))


def _atmosphere_L0(L0_m: float) -> Callable:  # noqa: N802, N803
    return lambda s: s.with_(atmosphere=s.atmosphere.with_(L0_m=L0_m))


def _spot(model: str) -> Callable:
    return lambda s: s.with_(spot=dataclasses.replace(s.spot, model=model))


def default_steps(system) -> list[Step]:
    """The preset's assumptions (values and sources: docs/system.md), one step each way."""
    w = system.lowfs
    other_spot = "ltao" if system.spot.model != "ltao" else "fourier"
    l0 = 50.0 if system.atmosphere.L0_m != 50.0 else 25.0
    ctl = [c for c in ("integrator", "di_lead", "lqg_ar2") if c != system.loop.controller][:2]
    d = w.delay_frames
    # the window and the pixel set the window response of the spot table (docs/system.md): these
    # variants compute their own spot table; the steps that leave its inputs alone share the
    # baseline's spot and science tables (skycov.system.table_cache), every System → System step
    # builds its own core preparation
    # window −1 / +2 px: 3 / 6 px around the preset's 4 (15 / 30 mas: the core of the H spot,
    # λ/D = 8.7 mas, and the window of the preset before issue #13's switch); −2 px would be 2 px,
    # a quad cell in all but name
    windows = [k for k in (w.window_px - 1, w.window_px + 2) if k >= 2]
    pixels = [round(f * w.pixel_scale_mas, 6) for f in (0.7, 1.6)]
    return [
        Step("throughput", "LO path throughput ×0.8 / ×1.2 (0.3 assumed: no public HARMONI LOWFS budget)",
             (Variant("×0.8", _scaled_bands("throughput", 0.8)), Variant("×1.2", _scaled_bands("throughput", 1.2)))),
        Step("qe", "detector QE ×0.9 / ×1.1 (0.8 assumed for a NIR array)",
             (Variant("×0.9", _scaled_bands("qe", 0.9)), Variant("×1.1", _scaled_bands("qe", 1.1)))),
        Step("read_noise", f"read noise ×0.5 / ×2 ({w.read_noise_e:g} e⁻, TIPTOP HarmoniLTAO)",
             (Variant(f"{0.5 * w.read_noise_e:g} e⁻", _lowfs(read_noise_e=0.5 * w.read_noise_e)),
              Variant(f"{2 * w.read_noise_e:g} e⁻", _lowfs(read_noise_e=2 * w.read_noise_e)))),
        Step("excess_noise", f"excess-noise factor F = 1 (none) / √2 (EMCCD at high gain) ({w.excess_noise:.3g}: "
             "√1.3, TIPTOP HarmoniLTAO's variance multiplier)",
             (Variant("1.0", _lowfs(excess_noise=1.0)), Variant("√2", _lowfs(excess_noise=math.sqrt(2.0))))),
        Step("window", f"CoG window {' / '.join(f'{k} px' for k in windows)} of {w.pixel_scale_mas:g} mas pixels "
             f"({w.window_px} px = {w.window_px * w.pixel_scale_mas:g} mas; the preset's 4 px is TIPTOP "
             "HarmoniLTAO's wcog window, WindowRadiusWCoG = 2 px, as a square)",
             tuple(Variant(f"{k} px", _lowfs(window_px=k)) for k in windows)),
        Step("pixel_scale", f"LO pixel scale ×0.7 / ×1.6 ({w.pixel_scale_mas:g} mas: TIPTOP HarmoniLTAO), the "
             f"window kept at {w.window_px} px ({' / '.join(f'{w.window_px * p:g}' for p in pixels)} mas)",
             tuple(Variant(f"{p:g} mas", _lowfs(pixel_scale_mas=p)) for p in pixels)),
        Step("spot_model", f"NGS spot: {other_spot} instead of {system.spot.model}",
             (Variant(other_spot, _spot(other_spot)),)),
        Step("snr_threshold", f"SNR threshold 2 / 5 ({w.snr_min:g})",
             (Variant("2", _lowfs(snr_min=2.0)), Variant("5", _lowfs(snr_min=5.0)))),
        Step("keepout", "keep-out 1'' / 4'' (2'': HARMONI pick-off probes)",
             (Variant("1''", run={"keepout_arcsec": 1.0}), Variant("4''", run={"keepout_arcsec": 4.0}))),
        Step("L0", f"outer scale {l0:g} m ({system.atmosphere.L0_m:g} m; the seed's Fig. 10 uses 50 m)",
             (Variant(f"{l0:g} m", _atmosphere_L0(l0)),)),
        Step("delay", f"loop delay {d - 1:g} / {d + 1:g} frames ({d:g})",
             (Variant(f"{d - 1:g} fr", _lowfs(delay_frames=d - 1)),
              Variant(f"{d + 1:g} fr", _lowfs(delay_frames=d + 1)))
             if d >= 2 else (Variant(f"{d + 1:g} fr", _lowfs(delay_frames=d + 1)),)),
        Step("controller", f"controller {' / '.join(ctl)} ({system.loop.controller})",
             tuple(Variant(c, _loop(controller=c)) for c in ctl)),
        Step("windshake", "wind-shake rms ×0.5 / ×2 (public ELT 8 m/s PSD, 173 mas on tilt)",
             (Variant("×0.5", _windshake(0.5)), Variant("×2", _windshake(2.0)))),
        Step("star_counts", "star counts ×0.8 / ×1.2 (Besançon model counts, ~20 % model spread)",
             (Variant("×0.8", stars=scale_star_density(0.8)), Variant("×1.2", stars=scale_star_density(1.2)))),
        Step("floor", "residual floor: none (wind shake only) / + a 30 Hz, 1 mas rms vibration per axis (default: "
             "TIPTOP's 2.53 mas FWHM telescope jitter, no vibrations: none public)",
             (Variant("none", lambda s: s.with_floor("none")),
              Variant("+30 Hz 1 mas", _loop(vibrations=[*system.loop.vibrations, VIBRATION_30HZ])))),
        Step("max_ngs", f"pick-off arms: 1 / 3 NGS ({system.pickoff.max_ngs}: HARMONI's LOWFS tracks two objects)",
             tuple(Variant(f"{k} NGS", _pickoff(max_ngs=k)) for k in (1, 3) if k != system.pickoff.max_ngs)),
    ]


# -- star density ----------------------------------------------------------------------------------
def scale_star_density(factor: float) -> Callable:
    """The stars transform multiplying the star counts by ``factor`` (0 < f ≤ 2): thinning for
    f < 1, superposition of an independent field thinned to f − 1 for f > 1 (module docstring)."""
    f = number("factor", factor, lo=0.0, lo_open=True, hi=2.0)

    def transform(stars: pa.Table, cfg: dict, first: int, n: int) -> pa.Table:
        if f == 1.0:
            return stars
        if f < 1.0:
            return _thin(stars, cfg["seed"], f)
        extra = starfield.random_fields(n, cfg["seed"] ^ EXTRA_SEED_SALT, cfg["latitude_deg"], cfg["radius_arcsec"],
                                        cfg["inner_radius_arcsec"], mag_limit=cfg["mag_limit"], first_field=first)
        extra = _thin(extra, cfg["seed"] ^ EXTRA_SEED_SALT, f - 1.0)
        # star ids of the added stars follow the field's own (ids stay unique within a field)
        offset = pa.array(extra["star_id"].to_numpy() + np.uint32(1 << 20), pa.uint32())
        extra = extra.set_column(extra.column_names.index("star_id"), "star_id", offset)
        both = pa.concat_tables([stars, extra.cast(stars.schema)])
        return both.sort_by([("field_id", "ascending"), ("star_id", "ascending")])

    return transform


def _thin(stars: pa.Table, seed: int, keep: float) -> pa.Table:
    u = starfield.uniforms(seed, stars["field_id"].to_numpy(), stars["star_id"].to_numpy().astype(np.uint64),
                           THIN_DRAW)
    return stars.filter(pa.array(np.asarray(u) < keep))


def run_with_stars(system, transform: Callable, **kw) -> CoverageResult:
    """:func:`skycov.run_coverage`'s random fields with ``transform`` applied to each chunk's stars
    (the configuration, sampling, band check and search are the coverage engine's own)."""
    from .coverage import chunks, dataset
    from .coverage.run import configure

    cfg = configure(system, **kw)
    if cfg.get("stratified") or "catalogue" in cfg:
        raise bad("stars", "a transform", "only with the random fields of the star counts")
    parts = []
    for c in range(math.ceil(cfg["n_fields"] / cfg["chunk_size"])):
        first, n = dataset.chunk_rows(cfg, c)
        stars = chunks.drop_without(system, transform(chunks.chunk_stars(cfg, None, first, n), cfg, first, n), {})
        parts.append(evaluate_fields(system, stars, np.arange(first, first + n, dtype=np.uint64),
                                     keepout_arcsec=cfg["keepout_arcsec"], max_stars=cfg["max_stars"],
                                     max_ngs=cfg["max_ngs"]))
    return CoverageResult(pa.concat_tables(parts), cfg)


def run_variant(system, variant: Variant, base_kw: dict) -> CoverageResult:
    s = variant.system(system) if variant.system is not None else system
    kw = {**base_kw, **dict(variant.run)}
    if variant.stars is None:
        return run_coverage(s, **kw)
    return run_with_stars(s, variant.stars, **kw)


# -- differences with their Monte Carlo errors -----------------------------------------------------
def paired_delta(covered_base: np.ndarray, covered_var: np.ndarray) -> tuple[float, float, float]:
    """(Δ, paired σ_Δ, unpaired σ_Δ) of two coverages on the same fields (module docstring)."""
    a, b = covered_base.astype(float), covered_var.astype(float)
    n = a.size
    d = b - a
    delta = float(d.mean())
    se = math.sqrt(max(float(np.mean(d * d)) - delta * delta, 0.0) / n)
    pa_, pb = a.mean(), b.mean()
    return delta, se, math.sqrt((pa_ * (1 - pa_) + pb * (1 - pb)) / n)


def median_delta(j_base: np.ndarray, j_var: np.ndarray, n_boot: int = BOOTSTRAP, seed: int = 0) -> tuple[float, float]:
    """(Δ median jitter, its paired-bootstrap σ)."""
    delta = float(np.median(j_var) - np.median(j_base))
    rng = np.random.default_rng(seed)
    boots = np.empty(n_boot)
    for i in range(n_boot):
        k = rng.integers(0, j_base.size, j_base.size)
        boots[i] = np.median(j_var[k]) - np.median(j_base[k])
    finite = boots[np.isfinite(boots)]
    return delta, float(np.std(finite, ddof=1)) if finite.size > 1 else float("nan")


def _jitter(res: CoverageResult) -> np.ndarray:
    return res.fields["jitter_mas"].to_numpy()


def compare(base: CoverageResult, var: CoverageResult, thresholds) -> dict:
    """Δ of ``var`` against ``base`` (same fields) at the thresholds and in the median jitter."""
    if not np.array_equal(base.fields["field_id"].to_numpy(), var.fields["field_id"].to_numpy()):
        raise ValueError("invalid comparison: the two runs do not hold the same fields")
    ja, jb = _jitter(base), _jitter(var)
    row = {"n_fields": int(ja.size), "usable_fraction": float(var.fields["valid"].to_numpy().mean()),
           "median_jitter_mas": float(np.median(jb))}
    row["delta_usable"] = row["usable_fraction"] - float(base.fields["valid"].to_numpy().mean())
    for t in thresholds:
        d, se, se_u = paired_delta(ja <= t, jb <= t)
        row[f"coverage_{t:g}mas"] = float(np.mean(jb <= t))
        row[f"delta_{t:g}mas"] = d
        row[f"delta_{t:g}mas_se"] = se
        row[f"delta_{t:g}mas_se_unpaired"] = se_u
    row["delta_median_jitter_mas"], row["delta_median_jitter_se"] = median_delta(ja, jb)
    return row


# -- the study -------------------------------------------------------------------------------------
@dataclass
class SensitivityResult:
    table: pa.Table
    config: dict = field(default_factory=dict)

    def row(self, step: str, variant: str) -> dict:
        for r in self.table.to_pylist():
            if r["step"] == step and r["variant"] == variant:
                return r
        raise KeyError(f"{step}/{variant}")

    def write(self, out_dir, stem: str = "sensitivity") -> list:
        from pathlib import Path

        from . import plots_studies

        paths = write_table(self.table, self.config, out_dir, stem)
        paths.append(plots_studies.tornado(self, Path(out_dir) / f"{stem}.png"))
        return paths


def run(system=None, steps=None, *, n_fields: int = 20_000, seed: int = 0, latitude_deg: float = 90.0,
        thresholds=DEFAULT_THRESHOLDS, progress: bool = False, command: str = "", only=None,
        **run_kw) -> SensitivityResult:
    """Baseline and every variant of ``steps`` (default: :func:`default_steps`) on the same
    ``n_fields`` fields (seed, latitude); ``only``: names of the steps to run."""
    from .coverage.run import configure
    from .system import System

    system = System.harmoni_ltao() if system is None else system
    steps = default_steps(system) if steps is None else list(steps)
    names = [s.name for s in steps]
    if only is not None:
        only = list(only)
        for o in only:
            if o not in names:
                raise bad("steps", o, f"unknown step; the steps are {', '.join(names)}")
        steps = [s for s in steps if s.name in only]
    thresholds = check_thresholds(thresholds)
    n_fields = whole("n_fields", n_fields, lo=1, hi=MAX_FIELDS_PER_CELL)
    check_run_options(run_kw)
    base_kw = dict(n_fields=n_fields, seed=seed, latitude_deg=latitude_deg, **run_kw)
    configure(system, **base_kw)  # every run option by name before the first preparation
    t0 = time.perf_counter()
    bar = Progress(1 + sum(len(s.variants) for s in steps), progress, unit="runs")
    base = run_coverage(system, **base_kw)
    bar.update("baseline")
    rows = [{"step": "baseline", "variant": "baseline", "description": "the preset as it is",
             **compare(base, base, thresholds), "wall_s": time.perf_counter() - t0}]
    for s in steps:
        for v in s.variants:
            t1 = time.perf_counter()
            res = run_variant(system, v, base_kw)
            rows.append({"step": s.name, "variant": v.label, "description": s.description,
                         **compare(base, res, thresholds), "wall_s": time.perf_counter() - t1})
            bar.update(f"{s.name} {v.label}")
    cfg = {"study": "sensitivity", "steps": [s.name for s in steps], "thresholds_mas": list(thresholds),
           "n_fields": n_fields, "seed": int(seed), "latitude_deg": float(latitude_deg),
           "run_options": dict(run_kw), "command": command, "wall_s": time.perf_counter() - t0,
           "common_random_numbers": "every run uses the baseline's seed and fields; σ are paired",
           "system_toml": system.to_toml()}
    return SensitivityResult(pa.Table.from_pylist(rows), cfg)
