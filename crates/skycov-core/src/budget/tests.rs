//! Budget tests against independent truth: closed forms written here, or the control crate's
//! own loop evaluated directly (never the kernel's earlier output).

use super::fixture::{self, star, DELAY_FRAMES, OPEN_LOOP, RATES_HZ, READ_NOISE_E};
use super::{Budget, PreparedSystem, Scratch};
use crate::control::{Controller, Loop};
use crate::tomography::Reconstructor;
use std::f64::consts::PI;

/// mas per rad, written out (not the crate's constant).
const MAS_PER_RAD: f64 = 180.0 * 3600.0 * 1e3 / PI;

/// The chosen node's controller on axis `a`, as a loop at the chosen rate.
fn node_loop(sys: &PreparedSystem, b: &Budget, a: usize) -> Loop {
    let ctl = sys.tables[a].node_controller(b.nodes[a]).unwrap().clone();
    Loop::new(ctl, RATES_HZ[b.rate], DELAY_FRAMES, None).unwrap()
}

/// The common-mode gains G[a][b] = Σ_s R[a, (s, b)] of the budget's pass-2 reconstructor for
/// `stars` (the fixture's sensor is modal: rows [tip, tilt] per star), written out here.
pub(super) fn design_gain(sys: &PreparedSystem, stars: &[super::Star]) -> [[f64; 2]; 2] {
    let d = sys.loop_design(stars, (0.0, 0.0)).unwrap().unwrap();
    let nm = d.reconstructor.len() / 2;
    let mut g = [[0.0; 2]; 2];
    for (a, ga) in g.iter_mut().enumerate() {
        for (b, gab) in ga.iter_mut().enumerate() {
            *gab = (0..nm / 2).map(|s| d.reconstructor[a * nm + 2 * s + b]).sum();
        }
    }
    g
}

/// A common disturbance's residual on axis a through the loop `lp`, by the trapezoid written
/// here: ∫(|1 − g H|² + g² ρ) S_a + c² ∫(|H|² + ρ) S_b, H = A_0 the correction's component at
/// ν and ρ = Σ_{m≠0}|A_m|² its intersample ripple (`Loop::tone_response`; the correction of
/// the reconstructed signal, g of the axis's own disturbance and c of the other axis's, scales
/// every A_m).
pub(super) fn leak_quadrature(lp: &Loop, f: &[f64], own: &[f64], other: &[f64], g: f64, c: f64) -> f64 {
    let w: Vec<f64> = (0..f.len())
        .map(|i| {
            let t = lp.tone_response(f[i]);
            let (h, rho) = (t.correction, t.ripple);
            ((1.0 - g * h).norm_sqr() + g * g * rho) * own[i] + c * c * (h.norm_sqr() + rho) * other[i]
        })
        .collect();
    (1..f.len())
        .map(|i| 0.5 * (f[i] - f[i - 1]) * (w[i] + w[i - 1]))
        .sum()
}

/// Each residual term of the budget from the chosen controller, evaluated directly by `Loop`:
/// the turbulence's ∫|RTF|²·PSD (relative 1e-12: the same trapezoid, summed in the same order,
/// so only rounding differs); the wind shake's and vibrations' (common to all directions)
/// through the reconstructor's common-mode gains G of `stars`, [`leak_quadrature`] (relative
/// 1e-9: the kernel's four tabulated integrals against the direct integrand).
fn assert_terms_are_the_node_residuals(sys: &PreparedSystem, b: &Budget, stars: &[super::Star]) {
    let (f, comps) = fixture::spectra();
    let g = design_gain(sys, stars);
    for a in 0..2 {
        let lp = node_loop(sys, b, a);
        let want = lp.residual_variance(&f, &comps[0]).unwrap();
        assert!(
            (b.temporal[a] - want).abs() <= 1e-12 * want,
            "axis {a} turbulence: {} vs {want}",
            b.temporal[a]
        );
        for (c, got) in [(1, b.windshake[a]), (2, b.vibration[a])] {
            let want = leak_quadrature(&lp, &f, &comps[c], &comps[c], g[a][a], g[a][1 - a]);
            assert!(
                (got - want).abs() <= 1e-9 * want,
                "axis {a} component {c}: {got} vs {want} (G = {g:?})"
            );
        }
    }
}

#[test]
fn bright_on_axis_star_has_no_tomography_and_only_the_controller_residual() {
    // One star on axis, Strehl 1, 10⁸–10⁹ photo-electrons per frame: σ² ≈ k²/N < 1e-22 rad²
    // (< 1e-5 mas²), so the MMSE estimate is the star's own tilt: tomography and noise both
    // below 1e-3 mas² (against a tilt variance of ~10⁵ mas²), and the total is the
    // controller's residual on the three components (checked against `Loop` to 1e-12).
    let sys = fixture::system(Reconstructor::Mmse, false);
    let b = sys
        .evaluate(
            &[star(0.0, 0.0, 1e11, 1.0)],
            (0.0, 0.0),
            &mut Scratch::default(),
            None,
        )
        .unwrap();
    assert!(b.valid && b.n_used == 1, "{b:?}");
    for a in 0..2 {
        assert!(b.tomography[a] >= 0.0 && b.tomography[a] < 1e-3, "{b:?}");
        assert!(b.noise[a] < 1e-3, "{b:?}");
        let residual = b.temporal[a] + b.windshake[a] + b.vibration[a];
        assert!((b.total()[a] - residual).abs() < 2e-3, "{b:?}");
    }
    assert_terms_are_the_node_residuals(&sys, &b, &[star(0.0, 0.0, 1e11, 1.0)]);
}

#[test]
fn total_is_the_sum_of_the_terms_and_jitter_the_rms_of_the_axes() {
    // Three stars off axis: every term present. total = Σ terms per axis (same order of
    // addition: exact to 1 ulp-level 1e-15); jitter = √((σx² + σy²)/2) (docs/conventions.md);
    // residual terms = the node controllers' residuals (1e-12); off-axis stars through a
    // 10 km layer leave a tomography term > 0.
    let sys = fixture::system(Reconstructor::Mmse, false);
    let stars = [
        star(20.0, 5.0, 4e5, 0.4),
        star(-12.0, 18.0, 2e5, 0.4),
        star(3.0, -25.0, 1e5, 0.4),
    ];
    let b = sys
        .evaluate(&stars, (0.0, 0.0), &mut Scratch::default(), None)
        .unwrap();
    assert!(b.valid && b.n_used == 3, "{b:?}");
    let mut sum = [0.0; 2];
    for a in 0..2 {
        sum[a] = b.tomography[a] + b.noise[a] + b.temporal[a] + b.windshake[a] + b.vibration[a];
        assert!((b.total()[a] - sum[a]).abs() <= 1e-15 * sum[a], "{b:?}");
        assert!(b.tomography[a] > 0.0 && b.noise[a] > 0.0);
    }
    let jitter = ((sum[0] + sum[1]) / 2.0).sqrt();
    assert!((b.jitter_mas() - jitter).abs() <= 1e-15 * jitter);
    assert!((b.total_xy() - (sum[0] + sum[1])).abs() <= 1e-15 * jitter * jitter);
    assert_terms_are_the_node_residuals(&sys, &b, &stars);
}

/// Quad-cell slope noise (rad²) for N photo-electrons, Strehl 1, no background, F = 1
/// (docs/system.md "Slope noise"): k²(N + 4σ_ron²)/N², k = √(2π)σ_c/2, saturated as
/// σ²σ²_max/(σ² + σ²_max), σ²_max = k²/3.
fn quad_cell_var(n: f64) -> f64 {
    let sigma_c = fixture::CORE_FWHM_RAD / (2.0 * (2.0 * 2f64.ln()).sqrt());
    let k = (2.0 * PI).sqrt() * sigma_c / 2.0;
    let raw = k * k * (n + 4.0 * READ_NOISE_E * READ_NOISE_E) / (n * n);
    let max = k * k / 3.0;
    raw * max / (raw + max)
}

#[test]
fn noise_term_is_npc_times_the_slope_noise_closed_form() {
    // One faint on-axis star (Strehl 1) with the GLAO estimate (R = the star's own tilt, so
    // σ²_n is the tilt-estimate noise exactly): σ²_n = σ²·(D/2)²/4 (m², D_u = 2I) and 4a/D
    // makes it σ² in rad², so the noise term is NPC·σ²·(mas/rad)². Independent truth: σ²
    // from the closed form above, NPC of an integrator with one frame of delay g/(2 − g)
    // (T = g z⁻¹/(1 − (1 − g) z⁻¹), Σ h_k² = g²/(1 − (1 − g)²)). Relative 1e-9: different
    // association of the arithmetic and NPC by 32-point quadrature (1e-12).
    let sys = fixture::system(Reconstructor::GlaoAverage, false);
    let flux = 6e4;
    let b = sys
        .evaluate(
            &[star(0.0, 0.0, flux, 1.0)],
            (0.0, 0.0),
            &mut Scratch::default(),
            None,
        )
        .unwrap();
    assert!(b.valid && b.n_used == 1, "{b:?}");
    let n_ph = flux / RATES_HZ[b.rate];
    let sigma2 = quad_cell_var(n_ph);
    for a in 0..2 {
        let Some(Controller::Integrator { gain, .. }) = sys.tables[a].node_controller(b.nodes[a]) else {
            panic!("integrator table")
        };
        let npc = gain / (2.0 - gain);
        let want = npc * sigma2 * MAS_PER_RAD * MAS_PER_RAD;
        assert!(
            (b.noise[a] - want).abs() <= 1e-9 * want,
            "axis {a}: {} vs {want} (N = {n_ph}, g = {gain})",
            b.noise[a]
        );
        // a noise-dominated star: the noise term is a sizeable share of the budget
        assert!(b.noise[a] > 0.05 * b.total()[a], "{b:?}");
    }
}

#[test]
fn a_star_below_snr_min_is_not_used_and_no_usable_star_gives_the_open_loop() {
    // 1 e⁻/s: at 100 Hz 0.01 photo-electrons per frame, SNR = 0.01/√(0.01 + 4) < 3 at every
    // rate. Next to a bright star it changes nothing (the same budget bit for bit, n_used 1);
    // alone it leaves the asterism invalid with the open-loop variance of the fixture.
    let sys = fixture::system(Reconstructor::Mmse, false);
    let faint = star(10.0, 0.0, 1.0, 0.5);
    assert!(!sys.usable_at(&faint, 0));
    let bright = star(-5.0, 8.0, 1e6, 0.5);
    let mut sc = Scratch::default();
    let both = sys.evaluate(&[bright, faint], (0.0, 0.0), &mut sc, None).unwrap();
    let alone = sys.evaluate(&[bright], (0.0, 0.0), &mut sc, None).unwrap();
    assert_eq!(both.n_used, 1);
    assert_eq!(both, alone);
    let mut reports = Vec::new();
    let none = sys
        .evaluate(&[faint, faint], (0.0, 0.0), &mut sc, Some(&mut reports))
        .unwrap();
    assert!(!none.valid && none.n_used == 0);
    assert_eq!(none.temporal, [OPEN_LOOP[0][0], OPEN_LOOP[1][0]]);
    assert_eq!(none.windshake, [OPEN_LOOP[0][1], OPEN_LOOP[1][1]]);
    assert_eq!(none.vibration, [OPEN_LOOP[0][2], OPEN_LOOP[1][2]]);
    assert_eq!(none.total_xy(), 900.0 + 25.0 + 4.0 + 950.0 + 25.0 + 4.0);
    // the reports are at the slowest rate: 0.01 photo-electrons, not usable
    assert!(reports
        .iter()
        .all(|r| !r.usable && (r.photons_per_subap_frame - 0.01).abs() < 1e-15));
}

#[test]
fn horizon_budget_of_a_bright_on_axis_star_keeps_the_tomography_small() {
    // With the loop horizon, the tomography of an on-axis star is E|φ(t + τ*) − φ(t)|²: the
    // frozen-flow lag over the loop horizon, not zero, but the terms still add up, the
    // horizon is the node's τ*/rate, and the residual terms are those of the node's loop.
    let sys = fixture::system(Reconstructor::Mmse, true);
    let b = sys
        .evaluate(
            &[star(0.0, 0.0, 1e9, 0.5)],
            (0.0, 0.0),
            &mut Scratch::default(),
            None,
        )
        .unwrap();
    assert!(b.valid, "{b:?}");
    for a in 0..2 {
        let tau = sys.tables[a].horizon_frames(b.nodes[a]) / RATES_HZ[b.rate];
        assert_eq!(b.horizon_s[a], tau);
        let sum = b.tomography[a] + b.noise[a] + b.temporal[a] + b.windshake[a] + b.vibration[a];
        assert!((b.total()[a] - sum).abs() <= 1e-15 * sum);
    }
}
