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
    # Pinned from this run (1500 fields at the pole, seed 2, the lean preset), ±0.004 (6 fields):
    # the baseline coverage and the throughput Δ at 2 mas. Re-pinned 2026-12-22 for the physical
    # centroid noise, the preset's default since 3545ab6 (docs/system.md "Centroid noise from the
    # physical-optics images"): 0.506 → 0.293333, Δ −0.036667 → −0.020. Why they moved: the budget's
    # noise is now the window response measured on the Fourier spot's short exposures (the Airy
    # rings and the speckle floor inside the 30 mas window), which the photon-drawing simulation
    # validates (docs/validation.md) — the coverage at 2 mas falls by the 20 points docs/coverage.md
    # measures at 10⁵ fields (50.6 → 30.9 %), and the throughput matters less because the floor,
    # photon-independent, carries part of the jitter. The old pins are the analytic model's: the
    # same run with lowfs.noise_model = "analytic" gives 0.506000 and −0.036667 exactly (checked
    # 2026-12-22); the regression history: 0.5213 → 0.506 after the common-mode wind-shake prior
    # and the continuous-residual M4/M5 noise (issue #12 item 4). Re-pinned 2026-12-22 for the
    # budget's disturbance rejection made the continuous residual's (the intersample ripple of M4,
    # docs/controllers.md "The disturbances"): 0.293333 → 0.283333, Δ −0.020 → −0.017333 — every
    # disturbance term gains the ripple Σ_{m≠0}|A_m|² ≥ 0 (M4's staircase), so the baseline falls, by
    # 15 fields of 1500, the size of the default's move at 10⁵ fields (30.4 → 30.0 %, −0.4 points
    # there against −1.0 here: within this small run's ±1.2-point binomial spread).
    # Re-pinned 2026-12-22 for the preset's LO window 6 → 4 px (TIPTOP HarmoniLTAO_3.ini's
    # WindowRadiusWCoG = 2, docs/system.md): 0.283333 → 0.424, Δ −0.017333 → −0.034667. Why: the
    # 20 mas window's speckle floor is 1.22 against 3.37 mas per frame at 30″ and its 16 pixels
    # carry less read noise and sky than 36, so the baseline rises by the size of the default's
    # move at 10⁵ fields (30.0 → 43.7 %: +14.1 points here against +13.7 there), and with less
    # photon-independent floor the photons matter more again (throughput ×0.8: −3.5 points, as
    # the analytic default's −3.7 of 2026-12-21 above). Check of the move: the same run with
    # lowfs.window_px = 6 gives the old pins exactly (0.283333, −0.017333).
    res = photon_steps
    assert res.row("baseline", "baseline")["coverage_2mas"] == pytest.approx(PINNED_BASE_2MAS, abs=0.004)
    assert res.row("throughput", "×0.8")["delta_2mas"] == pytest.approx(PINNED_DOWN_2MAS, abs=0.004)


PINNED_BASE_2MAS = 0.428667  # LO window 6 → 4 px (2026-12-22): was 0.283333; 0.424 → 0.428667
# with the per-axis window response (same day: each axis's own gain, the 2×2 block per star)
PINNED_DOWN_2MAS = -0.034667  # LO window 6 → 4 px (2026-12-22): was -0.017333


def _toml_diff(a, b) -> set:
    la, lb = a.to_toml().splitlines(), b.to_toml().splitlines()
    return set(la) ^ set(lb)


@pytest.mark.parametrize(("step", "key", "values"), [("window", "window_px", (3, 6)),
                                                     ("pixel_scale", "pixel_scale_mas", (3.5, 8.0))])
def test_window_and_pixel_steps_change_exactly_that_field(system, step, key, values):
    # Each variant's system differs from the base in exactly [lowfs] <key> (its TOML, every section
    # written out, differs in that one line each way), with the values of the task: window 4 → 3 /
    # 6 px (−1 / +2 px around TIPTOP's 4 px, since the preset's switch of 2026-12-22), pixel 5 →
    # 3.5 / 8 mas (×0.7 / ×1.6, exact in binary to 1e-12)
    (st,) = [s for s in sens.default_steps(system) if s.name == step]
    assert len(st.variants) == 2
    for v, want in zip(st.variants, values, strict=True):
        s2 = v.system(system)
        assert getattr(s2.lowfs, key) == pytest.approx(want, abs=1e-12)
        assert dataclasses.replace(s2.lowfs, **{key: getattr(system.lowfs, key)}) == system.lowfs
        diff = _toml_diff(system, s2)
        assert len(diff) == 2 and all(line.startswith(f"{key} =") for line in diff), diff


def test_a_narrower_window_lowers_the_speckle_floor_at_30_arcsec(system):
    # Physics: the floor of the measured window response, Var(c/g − t) per frame (docs/system.md),
    # is the centroid motion of the short-exposure speckle inside the window that is not the
    # Z-tilt t. At 30″ the H-band spot has Strehl 0.05: most of the light in the window is the
    # LTAO residual's speckle halo, each speckle entering the CoG with its lever arm, so a window
    # cut closer to the core (3 px = 15 mas ≈ 1.7 λ/D) admits less of it and a wider one (6 px =
    # 30 mas) more: floor(3 px) < floor(4 px) < floor(6 px), the preset's 4 px (TIPTOP's window)
    # between its two steps. The window does not truncate a core that moves (the tilt is removed):
    # it is the halo it lets in that sets the floor.
    # Measured through physics.window_response_at on the lean preset (64 noise-free frames per
    # node, fixed seeds: standard error ≈ 18 % on the floor's variance, 9 % on its rms), pinned
    # ±30 % (> 3σ); the order is asserted with the margin of a factor 1.3 between neighbours.
    # The steps were 4 / 10 px around the former 6 px default until the window switch of
    # 2026-12-22: the 4 and 6 px pins are the same measurement as then (1.22, 3.37 mas), 3 px is
    # new (0.842 mas, measured 2026-12-22), the 10 px pin (5.09 mas) left with its step.
    from skycov.system import physics
    from skycov.units import RAD_TO_MAS

    (st,) = [s for s in sens.default_steps(system) if s.name == "window"]
    # the floor per axis since the per-axis response (2026-12-22); the pins are the mean of the
    # radial and tangential floors, which is what the isotropic response booked (its floor was
    # exactly the axes' mean) — with the 128-screen calibration 1.15 / 2.98 mas at 4 / 6 px
    jr, jt = (physics.WINDOW_RESPONSE_FIELDS.index(k) for k in ("floor_r", "floor_t"))

    def floor_mas(s):
        row = physics.window_response_at(s, [30.0])[0]
        return math.sqrt(0.5 * (row[jr] + row[jt])) * RAD_TO_MAS

    assert system.lowfs.window_px == 4
    # the two steps' systems on a 30″ technical field: their spot tables end at the 30″ node, the
    # same node as on the 60″ field (5″ steps: node 6, its PSD and its seed RESPONSE_SEED + 6),
    # so the same response bit for bit (checked 2026-12-22 on the 3 px step: all nine fields
    # equal), without the 35–60″ nodes' frames (the most of the table's, ≈ 60 % of its cost)
    f3, f6 = (floor_mas(v.system(system).with_(field_radius_arcsec=30.0)) for v in st.variants)
    f4 = floor_mas(system)
    assert f3 == pytest.approx(PINNED_FLOOR_30_3PX_MAS, rel=0.3)
    assert f4 == pytest.approx(PINNED_FLOOR_30_4PX_MAS, rel=0.3)
    assert f6 == pytest.approx(PINNED_FLOOR_30_6PX_MAS, rel=0.3)
    assert 1.3 * f3 < f4 and 1.3 * f4 < f6


PINNED_FLOOR_30_3PX_MAS = 0.842  # new step of the window switch (2026-12-22): 4 → 3 px
PINNED_FLOOR_30_4PX_MAS = 1.22  # now the preset's window (was the −2 px step of 6 px)
PINNED_FLOOR_30_6PX_MAS = 3.37  # now the +2 px step (was the preset)


def test_default_steps_cover_the_issue_list(system):
    names = [s.name for s in sens.default_steps(system)]
    assert names == ["throughput", "qe", "read_noise", "excess_noise", "window", "pixel_scale", "spot_model",
                     "snr_threshold", "keepout", "L0", "delay", "controller", "windshake", "star_counts", "floor",
                     "max_ngs"]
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
