"""Coverage statistics of a fields table: the coverage curve with its Wilson interval, percentiles,
the coverage versus the best star's magnitude (seed Fig. 11), weighted for stratified runs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from .. import starfield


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

    def plot(self, path) -> Path:
        from .. import plots

        return plots.coverage_curve(self, path)
