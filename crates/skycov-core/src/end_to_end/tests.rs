//! Statistics of the screens against independent truth: the von Kármán Z-tilt covariance of the
//! covariance module (used here ONLY as the reference), the structure function by direct
//! quadrature; and the loop stepper against the loop's own batch simulation.

use super::screens::{screen, side_for, ModeMaps};
use super::tilt::Turbulence;
use crate::atmosphere::{Atmosphere, Telescope};
use crate::budget::PreparedSystem;
use crate::control::{Controller, Loop, Mirrors};
use crate::covariance::CovarianceModel;
use crate::math::rng::SplitMix64;
use crate::special::bessel_j;
use std::f64::consts::PI;

const D: f64 = 39.0;

fn ground(l0: f64) -> Atmosphere {
    Atmosphere::new(&[0.0], &[1.0], &[10.0], &[0.0], 0.15, l0, 0.0).unwrap()
}

/// Mean and standard error of the mean of independent samples.
fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

fn reference_block(atm: &Atmosphere, dx: f64, dy: f64) -> [f64; 4] {
    let model = CovarianceModel::new(
        atm,
        &Telescope::new(D, 0.0).unwrap(),
        &[2, 3],
        f64::INFINITY,
        f64::INFINITY,
    )
    .unwrap();
    let mut out = [0.0; 4];
    model.block_exact(dx, dy, &mut out).unwrap();
    out
}

#[test]
fn screen_tilt_variance_is_the_von_karman_z_tilt() {
    // Independent truth: the von Kármán Z-tilt variance of the full 39 m disc (covariance
    // module, Noll/Chassat quadrature, ≤ 1e-9). Each screen's map gives the mean square of the
    // footprint's tip and tilt over all its positions; 24 independent screens → mean ± SE.
    // Tolerance 3 SE (the screen's pupil sampling, 24 px across, and its missing f < 1/(8 L0)
    // are below that; measured: within 1 SE). Pinned: the SE is below 3 % of the variance.
    let atm = ground(25.0);
    let px = 24;
    let dx = D / px as f64;
    let n = side_for(0.0, 25.0, dx, px, "test").unwrap();
    assert_eq!(n, 128);
    let want = reference_block(&atm, 0.0, 0.0);
    let mut per_screen = Vec::new();
    for seed in 0..24 {
        let m = ModeMaps::new(n, dx, px, &atm, 1.0, 1000 + seed).unwrap();
        let ms = |k: usize| m.maps[k].iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / (n * n) as f64;
        per_screen.push(0.5 * (ms(0) + ms(1)));
    }
    let (mc, se) = mean_se(&per_screen);
    let reference = 0.5 * (want[0] + want[3]);
    eprintln!("Z-tilt variance: MC {mc:.4e} ± {se:.1e} m², von Kármán {reference:.4e} m²");
    assert!(se < 0.03 * reference, "SE {se:e}");
    assert!(
        (mc - reference).abs() < 3.0 * se,
        "MC {mc:e} ± {se:e} vs {reference:e}"
    );
}

#[test]
fn moving_layers_give_the_anisoplanatic_difference_variance() {
    // Independent truth: 2 (C(0) − C(θ)) per axis for directions 0 and θ = 40″ along x through
    // two layers (0 and 8 km, half the turbulence each), the covariance module's exact block.
    // The frozen-flow sampler (32 px across the pupil, the simulation's default) reads both
    // directions at 400 instants 0.125 s apart (correlated samples), 12 independent seeds →
    // mean ± SE across seeds. Tolerance 3 SE. Measured: x −9 % (2.2 SE), y −5 % at 32 px;
    // +1 %, −5 % at 48 px (the 1.5 m footprint offset at 8 km is ~1 pixel: the screens' missing
    // power above Nyquist shows in the differential first). Also the on-axis variance (3 SE).
    let atm = Atmosphere::new(
        &[0.0, 8000.0],
        &[0.5, 0.5],
        &[10.0, 25.0],
        &[0.0, 90.0],
        0.15,
        25.0,
        0.0,
    )
    .unwrap();
    let theta = 40.0 / 206_264.806;
    let c0 = reference_block(&atm, 0.0, 0.0);
    let ct = reference_block(&atm, theta, 0.0);
    let want_diff = [2.0 * (c0[0] - ct[0]), 2.0 * (c0[3] - ct[3])];
    let (mut diff, mut var) = ([Vec::new(), Vec::new()], Vec::new());
    for seed in 0..12 {
        let t = Turbulence::new(&atm, D, 32, 50.0, theta, 77 + seed).unwrap();
        let (mut d, mut v) = ([0.0; 2], 0.0);
        for k in 0..400 {
            let time = 0.125 * k as f64;
            let a = t.tilt((0.0, 0.0), time);
            let b = t.tilt((theta, 0.0), time);
            for ax in 0..2 {
                d[ax] += (a[ax] - b[ax]).powi(2) / 400.0;
            }
            v += 0.5 * (a[0] * a[0] + a[1] * a[1]) / 400.0;
        }
        diff[0].push(d[0]);
        diff[1].push(d[1]);
        var.push(v);
    }
    for ax in 0..2 {
        let (mc, se) = mean_se(&diff[ax]);
        eprintln!(
            "axis {ax}: difference MC {mc:.4e} ± {se:.1e}, exact {:.4e}",
            want_diff[ax]
        );
        assert!(
            (mc - want_diff[ax]).abs() < 3.0 * se,
            "axis {ax}: {mc:e} ± {se:e} vs {:e}",
            want_diff[ax]
        );
    }
    let (mc, se) = mean_se(&var);
    let want = 0.5 * (c0[0] + c0[3]);
    eprintln!("variance MC {mc:.4e} ± {se:.1e}, exact {want:.4e}");
    assert!((mc - want).abs() < 3.0 * se, "{mc:e} ± {se:e} vs {want:e}");
}

/// Von Kármán phase structure function (rad² at 500 nm) by direct quadrature:
/// D(r) = 4π ∫ f W(f) (1 − J0(2π f r)) df, trapezoid in ln f over 1e-7 … 1e3 cycles/m.
fn structure_quadrature(atm: &Atmosphere, r: f64) -> f64 {
    let (a, b, n) = ((1e-7f64).ln(), (1e3f64).ln(), 200_000);
    let h = (b - a) / n as f64;
    (0..=n)
        .map(|i| {
            let f = (a + h * i as f64).exp();
            let w = if i == 0 || i == n { 0.5 } else { 1.0 };
            w * 4.0 * PI * f * f * atm.phase_psd(f) * (1.0 - bessel_j(0, 2.0 * PI * f * r))
        })
        .sum::<f64>()
        * h
}

#[test]
fn screen_structure_function_is_von_karman() {
    // Independent truth: D(r) by quadrature of the von Kármán spectrum (L0 = 25 m), which tends
    // to 6.88 (r/r0)^{5/3} for L0 → ∞ (checked first, 1 %). The screens (0.25 m pixels, 256 m
    // side ≥ 8 L0) give D at r = 1 and 2 m (r ≪ L0) averaged over x and y shifts, 4 screens →
    // mean ± SE. Tolerance 3 SE + 1.5 % (the screen has no power above its Nyquist 2 c/m:
    // 4π∫_{fN}^∞ f W df ≈ 0.025 (2δ/r)^{5/3} of D, ≤ 0.8 % at r = 4δ).
    let r0 = 0.15;
    let kolmo = Atmosphere::new(&[0.0], &[1.0], &[10.0], &[0.0], r0, 1e7, 0.0).unwrap();
    for r in [1.0, 2.0] {
        let q = structure_quadrature(&kolmo, r);
        let k = 6.88 * (r / r0).powf(5.0 / 3.0);
        assert!(
            (q / k - 1.0).abs() < 0.01,
            "r = {r}: quadrature {q} vs 6.88 (r/r0)^5/3 = {k}"
        );
    }
    let atm = ground(25.0);
    let (n, dx) = (1024usize, 0.25);
    let to_rad2 = (2.0 * PI / crate::atmosphere::LAMBDA_REF_M).powi(2);
    for lag in [4usize, 8] {
        let mut per = Vec::new();
        for seed in 0..4 {
            let s = screen(n, dx, &atm, 1.0, 500 + seed).unwrap();
            let mut acc = 0.0;
            for i in 0..n {
                for j in 0..n {
                    let v = s[i * n + j];
                    acc += (s[i * n + (j + lag) % n] - v).powi(2) + (s[((i + lag) % n) * n + j] - v).powi(2);
                }
            }
            per.push(acc / (2 * n * n) as f64 * to_rad2);
        }
        let (mc, se) = mean_se(&per);
        let want = structure_quadrature(&atm, lag as f64 * dx);
        eprintln!(
            "D({} m): MC {mc:.3} ± {se:.3}, quadrature {want:.3} rad²",
            lag as f64 * dx
        );
        assert!(
            (mc - want).abs() < 3.0 * se + 0.015 * want,
            "{mc} ± {se} vs {want}"
        );
    }
}

#[test]
fn the_stepper_is_the_loops_simulation() {
    // Same matrices, stepped by hand: residual and command equal Loop::simulate's to 1e-12.
    let lp = Loop::new(
        Controller::Integrator { gain: 0.4, leak: 0.0 },
        500.0,
        2.0,
        Some(Mirrors::elt(10.0)),
    )
    .unwrap();
    let mut rng = SplitMix64::new(3);
    let phi: Vec<f64> = (0..300).map(|_| rng.normal()).collect();
    let eta: Vec<f64> = (0..300).map(|_| 0.3 * rng.normal()).collect();
    let (res, _) = lp.simulate(&phi, &eta).unwrap();
    let mut st = lp.stepper().unwrap();
    for k in 0..300 {
        let c = st.correction();
        assert!((phi[k] - c - res[k]).abs() < 1e-12, "frame {k}");
        st.step((phi[k] - c + eta[k]) + c);
    }
}

#[test]
fn bad_inputs_are_refused_by_name() {
    let atm = ground(25.0);
    let e = Turbulence::new(&atm, D, 4, 1.0, 0.0, 1).unwrap_err().to_string();
    assert!(e.contains("pupil_px"), "{e}");
    let e = Turbulence::new(&atm, D, 24, 1e5, 0.0, 1).unwrap_err().to_string();
    assert!(e.contains("duration_s"), "{e}");
    let e = ModeMaps::new(100, 1.0, 24, &atm, 1.0, 1).unwrap_err().to_string();
    assert!(e.contains("screen side"), "{e}");
}

#[test]
fn the_design_is_the_budgets_and_its_noise_run_matches_the_noise_term() {
    // 1. The design's reconstructor is the one behind the budget: its noise R Σ_η Rᵀ (Σ_η the
    //    stars' open-loop estimate noise σ² (D/2)²(D_uᵀD_u)⁻¹, written here) times the node's
    //    NPC is the budget's noise term (1e-9 relative: the same numbers, another summation).
    // 2. A noise-only run of that design on the discrete loop gives the budget's noise term
    //    within 3 batch-means SE (the loop's Parseval identity in the time domain; 30 s).
    //    Measured (seed 9): 11.10 ± 0.40 vs 11.35 and 11.66 ± 0.36 vs 11.87 mas².
    use crate::budget::{fixture, MeasurementModel};
    use crate::end_to_end::{simulate_asterism, SimConfig, Terms};
    let spec = fixture::spec(crate::tomography::Reconstructor::Mmse, true);
    let sys = PreparedSystem::prepare(&spec, &crate::cancel::never).unwrap();
    let stars = [
        fixture::star(20.0, 0.0, 2e4, 0.3),
        fixture::star(-10.0, 25.0, 1e4, 0.3),
    ];
    let d = sys
        .loop_design(&stars, (0.0, 0.0))
        .unwrap()
        .expect("a usable star");
    let MeasurementModel::Modal { shape } = &sys.sensor.model else {
        panic!("modal sensor")
    };
    let ku = d.used.len();
    let m2 = crate::atmosphere::tilt_mas2_per_m2(sys.diameter_m);
    for a in 0..2 {
        let mut s2 = 0.0;
        for (u, &i) in d.used.iter().enumerate() {
            for r in 0..2 {
                for c in 0..2 {
                    s2 += d.reconstructor[a * 2 * ku + 2 * u + r]
                        * d.slope_var[i]
                        * shape[r * 2 + c]
                        * d.reconstructor[a * 2 * ku + 2 * u + c];
                }
            }
        }
        let npc = sys.tables[a].node(d.budget.nodes[a]).1;
        let want = npc * s2 * m2;
        assert!(
            (d.budget.noise[a] - want).abs() < 1e-9 * want,
            "axis {a}: {} vs {want}",
            d.budget.noise[a]
        );
    }
    let cfg = SimConfig {
        duration_s: 30.0,
        terms: Terms {
            turbulence: false,
            noise: true,
            windshake: false,
            vibration: false,
        },
        seed: 9,
        ..SimConfig::default()
    };
    let r = simulate_asterism(&spec, &sys, &stars, (0.0, 0.0), &cfg, &crate::cancel::never)
        .unwrap()
        .unwrap();
    for a in 0..2 {
        let (ms, se, b) = (r.mean_square[a], r.std_error[a], d.budget.noise[a]);
        eprintln!("axis {a}: noise run {ms:.4e} ± {se:.1e}, budget {b:.4e}");
        assert!((ms - b).abs() < 3.0 * se, "axis {a}: {ms} ± {se} vs {b}");
    }
}

#[test]
fn a_noise_only_run_on_the_elt_mirrors_is_the_continuous_noise_term() {
    // The fixture's design on the M4/M5 hybrid loop, noise only: the science residual's mean
    // square per frame, (1/T)∫c² from the mirrors' state within the frame, estimates the time
    // average of the continuous residual, which the budget's noise term now is (the node's NPC
    // from Loop::noise_propagation, checked against an image sum and a brute-force intersample
    // simulation in control/). The run (30 s, seed 9) must agree within 2 batch-means SE.
    // Measured (100 Hz, NPC 0.617): 10.23 ± 0.33 vs 10.26 and 10.65 ± 0.27 vs 10.73 mas².
    use crate::budget::fixture;
    use crate::end_to_end::{simulate_asterism, SimConfig, Terms};
    let mut spec = fixture::spec(crate::tomography::Reconstructor::Mmse, true);
    spec.control.mirrors = Some(Mirrors::elt(10.0));
    let sys = PreparedSystem::prepare(&spec, &crate::cancel::never).unwrap();
    let stars = [
        fixture::star(20.0, 0.0, 2e4, 0.3),
        fixture::star(-10.0, 25.0, 1e4, 0.3),
    ];
    let d = sys
        .loop_design(&stars, (0.0, 0.0))
        .unwrap()
        .expect("a usable star");
    let cfg = SimConfig {
        duration_s: 30.0,
        terms: Terms {
            turbulence: false,
            noise: true,
            windshake: false,
            vibration: false,
        },
        seed: 9,
        ..SimConfig::default()
    };
    let r = simulate_asterism(&spec, &sys, &stars, (0.0, 0.0), &cfg, &crate::cancel::never)
        .unwrap()
        .unwrap();
    for a in 0..2 {
        let c = sys.tables[a].node_controller(d.budget.nodes[a]).unwrap().clone();
        let lp = Loop::new(c, d.rate_hz, spec.control.delay_frames, spec.control.mirrors).unwrap();
        let npc = lp.noise_propagation().unwrap();
        let (ms, se, b) = (r.mean_square[a], r.std_error[a], d.budget.noise[a]);
        eprintln!(
            "axis {a}: noise run {ms:.4e} ± {se:.1e}, budget {b:.4e} (NPC {npc:.4}, {} Hz)",
            d.rate_hz
        );
        assert!((ms - b).abs() < 2.0 * se, "axis {a}: {ms} ± {se} vs {b}");
    }
}

#[test]
fn the_gaussian_sensor_draws_each_stars_per_axis_block() {
    // A star 30″ off axis at position angle 20° with a measured, radially elongated response
    // (radial gain 2e5, tangential 3.2e5 rad⁻¹, different floors: σ_r² ≠ σ_t²). Independent
    // truth, written here: the x/y block R(φ) diag(σ_r², σ_t²) R(φ)ᵀ by the explicit 2×2
    // product, (σ_r, σ_t) the budget's star report at the chosen rate, times the fixture's
    // tip/tilt shape: D_u = 2 I, so (D/2)² (D_uᵀD_u)⁻¹ (4/D)² = 1 (rad² of tilt per rad² of
    // slope). 4·10⁵ draws (seed 11) of GaussianSensor::from_design: each entry of the sample
    // covariance within 3 of its Monte Carlo SE √((Σ_ii Σ_jj + Σ_ij²)/N) (0.22 % of σ_xx).
    // Measured: xx +0.71 SE, xy −0.10 SE, yy −0.64 SE (σ_r²/σ_t² = 2.56; σ_xy = 0.28 of the
    // diagonal mean). The axes' mean alone (the sensor before: slope_var × I) is off by
    // 156, 181 and 294 SE: the check sees the block.
    use crate::budget::{fixture, Scratch, Star};
    use crate::end_to_end::{GaussianSensor, TiltSensor};
    use crate::noise::WindowResponse;
    let response = WindowResponse {
        in_window: 0.6,
        gain: [2.0e5, 3.2e5],
        moment: [0.6, 0.6],
        pixel_moment: [4.0, 4.0],
        floor: [4.0e-16, 1.5e-16],
    };
    let sys = fixture::system(crate::tomography::Reconstructor::GlaoAverage, false);
    let phi: f64 = 20f64.to_radians();
    let star = Star {
        window: Some(response),
        ..fixture::star(30.0 * phi.cos(), 30.0 * phi.sin(), 6e4, 0.5)
    };
    let mut reports = Vec::new();
    let b = sys
        .evaluate(&[star], (0.0, 0.0), &mut Scratch::default(), Some(&mut reports))
        .unwrap();
    assert!(b.valid && reports[0].usable, "{b:?}");
    let [sr, st] = reports[0].sigma_axes_rad;
    let (s, c) = phi.sin_cos();
    let rot = [c, -s, s, c];
    let diag = [sr * sr, 0.0, 0.0, st * st];
    let mut want = [0.0; 4];
    for i in 0..2 {
        for j in 0..2 {
            want[2 * i + j] = (0..2)
                .map(|k| {
                    (0..2)
                        .map(|l| rot[2 * i + k] * diag[2 * k + l] * rot[2 * j + l])
                        .sum::<f64>()
                })
                .sum();
        }
    }
    let design = sys.loop_design(&[star], (0.0, 0.0)).unwrap().expect("usable");
    assert_eq!(design.budget.rate, b.rate);
    let mut sensor = GaussianSensor::from_design(&sys, &design).unwrap();
    let mut rng = SplitMix64::new(11);
    let n = 400_000;
    let mut acc = [0.0; 4];
    for _ in 0..n {
        let m = sensor.measure(0, [0.0, 0.0], &mut rng);
        for i in 0..2 {
            for j in 0..2 {
                acc[2 * i + j] += m[i] * m[j];
            }
        }
    }
    let iso = 0.5 * (want[0] + want[3]);
    let before = [iso, 0.0, 0.0, iso];
    for k in [0, 1, 3] {
        let (i, j) = (k / 2, k % 2);
        let got = acc[k] / n as f64;
        let se = ((want[3 * i] * want[3 * j] + want[1] * want[1]) / n as f64).sqrt();
        let z = (got - want[k]) / se;
        let zb = (before[k] - want[k]) / se;
        eprintln!(
            "entry {k}: drawn {got:.5e}, block {:.5e} ({z:+.2} SE; axes' mean {zb:+.1} SE)",
            want[k]
        );
        assert!(z.abs() < 3.0, "entry {k}: {got} vs {} ({z:+.2} SE)", want[k]);
        assert!(
            (before[k] - want[k]).abs() > 100.0 * se,
            "entry {k}: the block is not anisotropic"
        );
    }
    assert!((sr / st).powi(2) > 2.0, "σ_r²/σ_t² = {}", (sr / st).powi(2));
}

#[test]
fn the_pixel_loop_does_not_depend_on_the_thread_count() {
    // The loop closed on simulated images (two stars of the fixture, its 1×1 quad cell): each
    // used star draws its screens and detector noise from its own generator, in frame order, and
    // the stars of a frame are imaged in parallel; so a run on one thread and on two gives the
    // same numbers bit for bit, with fresh screens and with AR(1) screens (τ = 20 ms). The run
    // is not trivial: the measurement noise it propagates is > 0 and differs between the cases.
    use crate::budget::fixture;
    use crate::end_to_end::{simulate_asterism_pixel, PixelOptics, SimConfig, Terms};
    use crate::fourier::FrequencyGrid;
    let spec = fixture::spec(crate::tomography::Reconstructor::Mmse, true);
    let sys = PreparedSystem::prepare(&spec, &crate::cancel::never).unwrap();
    let stars = [
        fixture::star(10.0, 0.0, 4e5, 0.3),
        fixture::star(-5.0, 10.0, 4e5, 0.3),
    ];
    // a 16 m box (≥ D = 8 m), 32 samples across the pupil; a von Kármán-like residual
    let grid = FrequencyGrid::new(64, 1.0 / 16.0).unwrap();
    let psd: Vec<f64> = (0..64 * 64)
        .map(|k| {
            let (ky, kx) = (grid.freq(k / 64), grid.freq(k % 64));
            let k2 = kx * kx + ky * ky;
            if k2 == 0.0 {
                0.0
            } else {
                50.0 * (k2 + 0.04).powf(-11.0 / 6.0)
            }
        })
        .collect();
    let cfg = SimConfig {
        duration_s: 0.4,
        n_batches: 2,
        seed: 3,
        terms: Terms {
            turbulence: false,
            noise: true,
            windshake: false,
            vibration: false,
        },
        ..SimConfig::default()
    };
    let mut noise = Vec::new();
    for tau in [0.0, 0.02] {
        let optics = PixelOptics {
            psds: vec![&psd, &psd],
            grid,
            wavelength_m: 1.65e-6,
            correlation_s: tau,
        };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                simulate_asterism_pixel(
                    &spec,
                    &sys,
                    &stars,
                    (0.0, 0.0),
                    &cfg,
                    &optics,
                    &crate::cancel::never,
                )
                .unwrap()
                .unwrap()
            })
        };
        let (one, two) = (run(1), run(2));
        assert_eq!(one.used.len(), 2, "both stars used");
        assert_eq!(one.mean_square, two.mean_square, "τ = {tau}");
        assert_eq!(one.estimate_noise, two.estimate_noise, "τ = {tau}");
        assert!(
            one.estimate_noise.iter().all(|&v| v > 0.0),
            "{:?}",
            one.estimate_noise
        );
        noise.push(one.estimate_noise);
    }
    assert_ne!(noise[0], noise[1]);
}
