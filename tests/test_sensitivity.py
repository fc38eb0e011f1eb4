"""The sensitivity study (skycov.sensitivity): an identity step changes nothing exactly, the star
density scaling is Poisson thinning / superposition (closed forms), the paired error of a Δ on
common random numbers, the directions of the physical steps, bad inputs."""

import dataclasses
import math

import numpy as np
import pytest

import skycov
from skycov import sensitivity as sens
from skycov import starfield
from skycov.sensitivity import Step, Variant


def lean_system():
    """The HARMONI preset with 3 candidate frame rates and a coarser controller noise grid: a
    third of the preparation time, the same physics (tests prepare several systems)."""
    s = skycov.System.harmoni_ltao()
    return s.with_(lowfs=dataclasses.replace(s.lowfs, frame_rates_hz=(100.0, 200.0, 500.0)),
                   loop=dataclasses.replace(s.loop, n_noise=24))


@pytest.fixture(scope="module")
def system():
    return lean_system()


def test_identity_steps_give_exactly_zero(system):
    # The same system object, a run option set to its baseline value and the star transform of
    # factor 1 (through run_with_stars, the chunk-by-chunk path of the star-count steps) must
    # reproduce the baseline field by field: every Δ and its paired σ exactly 0 (common random
    # numbers; the unpaired σ, that of two independent runs, is not 0)
    steps = [Step("identity", "no change", (Variant("same system", system=lambda s: s),
                                            Variant("same keep-out", run={"keepout_arcsec": 2.0}),
                                            Variant("stars ×1", stars=sens.scale_star_density(1.0))))]
    res = sens.run(system, steps, n_fields=1200, seed=5, thresholds=(1.0, 2.0, 5.0))
    for r in res.table.to_pylist():
        for k, v in r.items():
            if k.startswith("delta_") and not k.endswith("_unpaired"):
                assert v == 0.0, (r["variant"], k)
    assert res.table.num_rows == 4


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_star_density_scaling_is_poisson_with_the_scaled_mean(factor):
    # Thinning (f < 1) and superposition with an independent thinned field (f > 1) keep the field
    # counts Poisson with mean f·λ, λ = N(≤ 22)·area at b = 90 (Kingman 1993 §2.2, §5.1): mean
    # and variance of 20 000 fields within 4σ of f·λ (σ_mean = √(fλ/N), σ_var ≈ fλ√(2/N) + ...)
    n = 20_000
    cfg = {"seed": 11, "latitude_deg": 90.0, "radius_arcsec": 60.0, "inner_radius_arcsec": 0.0, "mag_limit": 22.0}
    stars = starfield.random_fields(n, 11, 90.0, 60.0)
    out = sens.scale_star_density(factor)(stars, cfg, 0, n)
    counts = np.bincount(out["field_id"].to_numpy().astype(np.int64), minlength=n)
    lam = factor * starfield.poisson_mean(90.0, 60.0)
    assert counts.mean() == pytest.approx(lam, abs=4 * math.sqrt(lam / n))
    # Poisson: variance = mean (σ of the sample variance ≈ √((2λ² + λ)/n))
    assert counts.var(ddof=1) == pytest.approx(lam, abs=4 * math.sqrt((2 * lam * lam + lam) / n))
    # sorted by field, star ids unique within a field (the search's contract)
    fid = out["field_id"].to_numpy()
    assert np.all(np.diff(fid.astype(np.int64)) >= 0)
    keys = fid.astype(np.uint64) * np.uint64(1 << 32) + out["star_id"].to_numpy().astype(np.uint64)
    assert np.unique(keys).size == keys.size
    # the magnitude law is unchanged: two-sample KS against the baseline's H magnitudes
    from scipy import stats

    assert stats.ks_2samp(out["mag_H"].to_numpy(), stars["mag_H"].to_numpy()).pvalue > 1e-3


def test_paired_error_closed_form():
    # d = b − a on 10 fields: 2 gained, 1 lost → Δ = 0.1, ⟨d²⟩ = 0.3, σ = √((0.3 − 0.01)/10);
    # unpaired √((0.5·0.5 + 0.6·0.4)/10)
    a = np.array([1, 1, 1, 1, 1, 0, 0, 0, 0, 0], bool)
    b = np.array([1, 1, 1, 1, 0, 1, 1, 0, 0, 0], bool)
    d, se, se_u = sens.paired_delta(a, b)
    assert d == pytest.approx(0.1, abs=1e-15)
    assert se == pytest.approx(math.sqrt(0.029), abs=1e-15)
    assert se_u == pytest.approx(math.sqrt((0.25 + 0.24) / 10), abs=1e-15)


@pytest.fixture(scope="module")
def photon_steps(system):
    steps = [s for s in sens.default_steps(system) if s.name in ("throughput", "read_noise")]
    return sens.run(system, steps, n_fields=1500, seed=2, thresholds=(1.0, 2.0, 5.0))


def test_more_photons_or_less_read_noise_never_lose_coverage(photon_steps):
    # Physics: with the same fields, ×1.2 throughput raises every star's SNR and 2× read noise lowers
    # it; the best asterism of a field can only get better (worse): Δ ≥ 0 (≤ 0) at every threshold
    # and the reverse for the median jitter (tolerance 0: common random numbers)
    res = photon_steps
    up, down = res.row("throughput", "×1.2"), res.row("throughput", "×0.8")
    rn_lo, rn_hi = res.row("read_noise", "0.5 e⁻"), res.row("read_noise", "2 e⁻")
    for t in (1.0, 2.0, 5.0):
        assert up[f"delta_{t:g}mas"] >= 0.0 >= down[f"delta_{t:g}mas"]
        assert rn_lo[f"delta_{t:g}mas"] >= 0.0 >= rn_hi[f"delta_{t:g}mas"]
        # the paired error is never above the unpaired one (the fields are shared)
        for r in (up, down, rn_lo, rn_hi):
            assert r[f"delta_{t:g}mas_se"] <= r[f"delta_{t:g}mas_se_unpaired"] + 1e-15
    assert up["delta_median_jitter_mas"] <= 0.0 <= down["delta_median_jitter_mas"]


def test_pinned_numbers_of_the_photon_steps(photon_steps):
    # Pinned from this run (1500 fields at the pole, seed 2, the lean preset with the residual floor
    # of issue #13 and the corrected centroid noise of issue #12; re-pinned 2026-12-21 after the
    # common-mode wind-shake prior and the continuous-residual M4/M5 noise of issue #12 item 4,
    # baseline 0.5213 → 0.506): the
    # baseline coverage and the throughput Δ at 2 mas, ±0.004 (6 fields)
    res = photon_steps
    assert res.row("baseline", "baseline")["coverage_2mas"] == pytest.approx(PINNED_BASE_2MAS, abs=0.004)
    assert res.row("throughput", "×0.8")["delta_2mas"] == pytest.approx(PINNED_DOWN_2MAS, abs=0.004)


PINNED_BASE_2MAS = 0.506000
PINNED_DOWN_2MAS = -0.036667


def test_default_steps_cover_the_issue_list(system):
    names = [s.name for s in sens.default_steps(system)]
    assert names == ["throughput", "qe", "read_noise", "excess_noise", "spot_model", "snr_threshold", "keepout",
                     "L0", "delay", "controller", "windshake", "star_counts", "floor", "max_ngs"]
    # the wind shake's own rms: the bundled ELT PSD holds 173 mas on tilt (skycov.psd.windshake_elt)
    assert sens.windshake_rms_mas(system) == pytest.approx(173.0, abs=0.5)


def test_bad_inputs(system):
    with pytest.raises(ValueError, match=r"invalid steps = 'nope': unknown step; the steps are throughput, qe"):
        sens.run(system, only=["nope"], n_fields=10)
    with pytest.raises(ValueError, match=r"invalid factor = 3.0: must be ≤ 2.0"):
        sens.scale_star_density(3.0)
    with pytest.raises(ValueError, match=r"invalid factor = 0.0: must be > 0.0"):
        sens.scale_star_density(0.0)
    with pytest.raises(ValueError, match=r"invalid thresholds\[0\] = -1.0"):
        sens.run(system, thresholds=(-1.0,), n_fields=10)
