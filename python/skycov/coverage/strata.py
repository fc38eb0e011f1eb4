"""Stratified sampling by number of stars: every count k = 0 … k_max (Poisson tail < 1e-7) gets
the same number of fields of exactly k stars, weighted by P(k)/fields_per_stratum."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa

from .. import starfield


def strata(per: int, latitude_deg: float, radius_arcsec: float, inner_radius_arcsec: float,
           mag_limit: float) -> dict:
    """{fields_per_stratum, probabilities P(k) for k = 0 … k_max, poisson_mean} of the run."""
    lam = starfield.poisson_mean(latitude_deg, radius_arcsec, inner_radius_arcsec, mag_limit)
    probs = []
    k = 0
    while True:
        probs.append(math.exp(-lam + k * math.log(lam) - math.lgamma(k + 1)) if lam > 0 else float(k == 0))
        if k >= lam and 1.0 - sum(probs) < 1e-7:
            break
        k += 1
    return {"fields_per_stratum": per, "probabilities": probs, "poisson_mean": lam}


def stratified_stars(cfg: dict, first: int, n: int) -> pa.Table:
    """Stars of fields first … first + n − 1: stratum = the field's number of stars; field ids
    stay global and per-stratum blocks keep the fields of a stratum contiguous."""
    per = cfg["stratified"]["fields_per_stratum"]
    parts = []
    ks = np.arange(first, first + n) // per
    for k in np.unique(ks):
        sel = np.arange(first, first + n)[ks == k]
        parts.append(starfield.random_fields(sel.size, cfg["seed"], cfg["latitude_deg"], cfg["radius_arcsec"],
                                             cfg["inner_radius_arcsec"], mag_limit=cfg["mag_limit"],
                                             first_field=int(sel[0]), stars_per_field=int(k)))
    return pa.concat_tables(parts)


def weights(cfg: dict, first: int, n: int) -> np.ndarray:
    """The fields' weights P(k)/fields_per_stratum."""
    st = cfg["stratified"]
    k = np.arange(first, first + n) // st["fields_per_stratum"]
    return np.array(st["probabilities"])[k] / st["fields_per_stratum"]
