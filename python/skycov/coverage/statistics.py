"""Coverage statistics of a fields table: the coverage curve with its Wilson interval, percentiles,
the coverage versus the best star's magnitude (seed Fig. 11), weighted for stratified runs; and the
coverage against a science metric (Strehl or ensquared energy in a band: the fraction of fields
whose metric is at least the threshold, :meth:`CoverageResult.metric_curve`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from .. import starfield
from .._validate import bad

#: the coverage metrics: the jitter (≤ threshold, mas) and the science metrics (≥ threshold)
METRICS = ("jitter", "strehl", "ee")
#: the thresholds a summary reports per metric: jitter in mas; Strehl and ensquared energy as
#: fractions (HARMONI's on-axis K Strehl without jitter is 0.84, its energy in a 10 mas spaxel 0.33)
SUMMARY_THRESHOLDS = {"jitter": (1.0, 2.0, 3.0, 5.0, 10.0), "strehl": (0.1, 0.2, 0.3, 0.5, 0.7),
                      "ee": (0.05, 0.1, 0.15, 0.2, 0.3)}


def wilson_interval(k, n, z: float = 1.959963984540054):
    """Wilson score interval of a binomial proportion (95 % by default) [Wilson 1927]."""
    k, n = np.asarray(k, dtype=float), np.asarray(n, dtype=float)
    p = np.where(n > 0, k / np.maximum(n, 1), np.nan)
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # the interval holds p: at k = 0 (or n) the closed form's rounding would put a bound 1e-19 past it
    return np.minimum(c - h, p), np.maximum(c + h, p)


@dataclass
class CoverageResult:
    """Fields table, coverage curve and run configuration of a coverage run."""

    fields: pa.Table
    config: dict
    out_dir: Path | None = None
    #: stars dropped for lacking a sensed band's magnitude, per band
    dropped: dict | None = None
    #: the per-asterism detail table of the run's ``detail_fields`` (None without)
    details: pa.Table | None = None

    def _weights(self) -> np.ndarray:
        """Per-field weights summing to 1: uniform, or the stratified run's Poisson weights."""
        if "weight" in self.fields.column_names:
            w = self.fields["weight"].to_numpy()
        else:
            w = np.ones(self.fields.num_rows)
        return w / w.sum() if w.size else w

    def _effective_n(self) -> float:
        w = self._weights()
        return float(1.0 / np.sum(w * w)) if w.size else 0.0

    def _fraction(self, mask: np.ndarray) -> float:
        return float(np.sum(self._weights()[mask])) if mask.size else float("nan")

    @property
    def curve(self) -> pa.Table:
        """Coverage (fraction of fields with jitter ≤ threshold) with its 95 % Wilson interval
        (on the effective number of fields Σw²⁻¹ when the run is stratified)."""
        j = self.fields["jitter_mas"].to_numpy()
        w = self._weights()
        order = np.argsort(j)
        cw = np.concatenate([[0.0], np.cumsum(w[order])])
        t = np.round(np.arange(0.0, 20.0001, 0.1), 10)
        cov = cw[np.searchsorted(j[order], t, side="right")]
        ne = self._effective_n()
        lo, hi = wilson_interval(cov * ne, ne)
        return pa.table({"threshold_mas": t, "coverage": cov, "coverage_lo": lo, "coverage_hi": hi})

    def coverage_at(self, threshold_mas: float) -> float:
        return self._fraction(self.fields["jitter_mas"].to_numpy() <= threshold_mas)

    def summary(self) -> dict:
        f = self.fields
        j = f["jitter_mas"].to_numpy()
        n = j.size
        w = self._weights()
        order = np.argsort(j)
        cw = np.cumsum(w[order])

        def pct(p):
            return float(j[order][min(np.searchsorted(cw, p / 100.0), n - 1)])

        ne = self._effective_n()
        out = {"n_fields": n, "effective_n_fields": ne,
               "fraction_valid": self._fraction(f["valid"].to_numpy()),
               "median_jitter_mas": pct(50) if n else float("nan"),
               "percentiles_mas": {p: pct(p) for p in (10, 25, 50, 75, 90)} if n else {},
               "coverage": {}}
        for t in (1.0, 2.0, 3.0, 5.0, 10.0):
            c = self._fraction(j <= t)
            lo, hi = wilson_interval(c * ne, ne)
            out["coverage"][t] = (c, float(lo), float(hi))
        ngs = f["best_n_ngs"].to_numpy()
        out["by_n_ngs"] = {int(k): self._fraction(ngs == k) for k in np.unique(ngs)}
        return out

    def coverage_vs_magnitude(self, mags=None) -> pa.Table:
        """Seed Fig. 11: fraction of fields whose best asterism's brightest star has H ≤ m (the
        coverage a limiting magnitude m allows), beside the Poisson probability of at least one
        star with H ≤ m in the field (the count tables)."""
        m = np.arange(10.0, 22.01, 0.5) if mags is None else np.asarray(mags, dtype=float)
        best = self.fields["best_mag_H"].to_numpy()
        best = np.where(np.isfinite(best), best, np.inf)
        frac = np.array([self._fraction(best <= x) for x in m])
        p = starfield.probability_at_least_one(m, self.config["latitude_deg"], self.config["radius_arcsec"]) \
            if "catalogue" not in self.config else np.full(m.size, np.nan)
        return pa.table({"mag_H": m, "coverage": frac, "p_at_least_one_star": p})

    # -- coverage against a science metric ---------------------------------------------------
    def metric_values(self, metric: str = "jitter", band: str | None = None) -> np.ndarray:
        """Per-field values of ``metric``: ``jitter_mas``, or the column ``strehl_<band>`` /
        ``ee_<band>`` (``band`` among the run's science bands, default the last, e.g. K)."""
        if metric not in METRICS:
            raise bad("metric", metric, f"one of {', '.join(METRICS)}")
        if metric == "jitter":
            return self.fields["jitter_mas"].to_numpy()
        return self.fields[f"{metric}_{self.science_band(band)}"].to_numpy()

    def science_band(self, band: str | None = None) -> str:
        """``band`` checked against the run's science bands (default: the last, e.g. K)."""
        bands = [c[len("strehl_"):] for c in self.fields.column_names if c.startswith("strehl_")]
        band = bands[-1] if band is None and bands else band
        if band not in bands:
            raise bad("band", band, f"a science band of this run: {', '.join(bands) or 'none'}")
        return band

    def coverage_at_metric(self, metric: str, threshold: float, band: str | None = None) -> float:
        """Fraction of fields with jitter ≤ ``threshold`` (metric "jitter") or with the science
        metric ≥ ``threshold`` ("strehl", "ee")."""
        v = self.metric_values(metric, band)
        return self._fraction(v <= threshold if metric == "jitter" else v >= threshold)

    def metric_curve(self, metric: str = "strehl", band: str | None = None) -> pa.Table:
        """Coverage against a science metric's threshold: fraction of fields with metric ≥ t for
        t = 0, 0.005, …, 1 with the 95 % Wilson interval (the jitter's :attr:`curve` for
        "jitter")."""
        if metric == "jitter":
            return self.curve
        v = self.metric_values(metric, band)
        w = self._weights()
        order = np.argsort(v)
        cw = np.concatenate([[0.0], np.cumsum(w[order])])
        t = np.round(np.arange(0.0, 1.00001, 0.005), 10)
        cov = cw[-1] - cw[np.searchsorted(v[order], t, side="left")]
        ne = self._effective_n()
        lo, hi = wilson_interval(cov * ne, ne)
        return pa.table({"threshold": t, "coverage": cov, "coverage_lo": lo, "coverage_hi": hi})

    def metric_summary(self, metric: str = "strehl", band: str | None = None, thresholds=None) -> dict:
        """{metric, band, median, coverage: {threshold: (fraction, lo, hi)}} with the thresholds of
        :data:`SUMMARY_THRESHOLDS` by default; the median is weighted like the percentiles."""
        v = self.metric_values(metric, band)
        band = None if metric == "jitter" else self.science_band(band)
        ne = self._effective_n()
        out = {"metric": metric, "band": band, "coverage": {}}
        w = self._weights()
        order = np.argsort(v)
        cw = np.cumsum(w[order])
        out["median"] = float(v[order][min(np.searchsorted(cw, 0.5), v.size - 1)]) if v.size else float("nan")
        for t in SUMMARY_THRESHOLDS[metric] if thresholds is None else thresholds:
            c = self.coverage_at_metric(metric, float(t), band)
            lo, hi = wilson_interval(c * ne, ne)
            out["coverage"][float(t)] = (c, float(lo), float(hi))
        return out

    def plot(self, path, metric: str = "jitter", band: str | None = None) -> Path:
        """coverage.png: coverage against the jitter (or, with ``metric``, against the Strehl or
        the ensquared energy in ``band``) and against the limiting magnitude (seed Fig. 11)."""
        from .. import plots

        return plots.coverage_curve(self, path, metric, band)

