//! Tests of the delta-method response (response.rs): the Gaussian-spot closed forms, and the
//! budget's evaluator on the measured response against the full photon-drawing simulation.

use super::centroid::Centroid;
use super::curves::{noise_curve, Simulator};
use super::response::{frame_coefficients, response};
use super::tests::{gaussian_pixels, small_spec, MAS};
use crate::noise::{Centroider, Detector, Spot};

/// A Gaussian spot (σ = 1.5 p) centred in a 16×16 CoG window (truncation at u = 5.33 σ: the
/// window holds erf(u/√2)² = 1 − 2e-7): A = Σ x_i² I_i/W² = σ² + p²/12 (Sheppard; error
/// e^{−44}) to 1e-5 relative (the second moment's tail beyond u, 2uφ(u)σ² = 2.8e-6 σ², is cut),
/// B = Σ x_i²/W² = p² N_w²(N_w² − 1)/12 to 1e-6 (W² = 1 − 4e-7). Quad cell
/// (2×2 pixels of 20 σ, W = 1 to e^{−200}): A = (1 − c²)/W = 1 and B = 4 at c = 0, and a spot
/// moved by 0.5 σ gives c = erf(0.5/√2) = 0.38292 and A = 1 − c² (to 1e-9: the identity
/// Σ (w − c)² I = W(1 − c²) for w = ±1 is exact).
#[test]
fn gaussian_spot_closed_forms() {
    let (nw, p, s) = (16usize, 1.0, 1.5);
    let img = gaussian_pixels(nw, p, s, 0.0);
    for axis in 0..2 {
        let c = frame_coefficients(Centroid::Cog, &img, nw, p, axis);
        assert!(c.estimate.abs() < 1e-12);
        assert!((c.photon / (s * s + p * p / 12.0) - 1.0).abs() < 1e-5, "{c:?}");
        let w = nw as f64;
        assert!(
            (c.pixel / (p * p * w * w * (w * w - 1.0) / 12.0) - 1.0).abs() < 1e-6,
            "{c:?}"
        );
    }
    let q = gaussian_pixels(2, 20.0, 1.0, 0.0);
    let c = frame_coefficients(Centroid::QuadCell, &q, 2, 20.0, 0);
    assert!(
        (c.photon - 1.0).abs() < 1e-12 && (c.pixel - 4.0).abs() < 1e-12,
        "{c:?}"
    );
    let q = gaussian_pixels(2, 20.0, 1.0, 0.5);
    let c = frame_coefficients(Centroid::QuadCell, &q, 2, 20.0, 0);
    assert!((c.estimate - 0.382_925).abs() < 1e-6, "{c:?}");
    assert!((c.photon - (1.0 - c.estimate * c.estimate)).abs() < 1e-9, "{c:?}");
}

/// The mapping onto noise.rs reproduces the analytic model where the analytic model is exact:
/// a perfect Gaussian spot (Strehl 1, σ = 1.5 p) in a 16×16 CoG window and a 2×2 quad cell of
/// pixels ≫ σ. The measured response (A, B from the image, g = 1 for the untruncated CoG,
/// g = √(2/π)/σ for the quad cell, tests.rs `quad_cell_gain_of_a_gaussian`) fed to the budget's
/// evaluator gives the analytic σ² to 1e-5 at 30 … 10⁴ photons with read noise and background
/// (the A&S erf of noise.rs is good to 1.5e-7; the window's truncation 3e-6 on the moment); for
/// the quad cell times the normalising-flux factor 1 + 3c² + 15c⁴, c² = (F² N W + 4 σ_b²)/(N W)²,
/// which the measured response carries and the Gaussian quad cell does not.
#[test]
fn measured_response_matches_analytic_gaussian() {
    let p = 5.0 * MAS;
    let sigma = 1.5 * p;
    let spot = Spot {
        strehl: 1.0,
        core_fwhm: sigma / 0.424_660_900_144_009_5,
        halo_fwhm: 0.5 / 206_264.806,
    };
    for (centroider, nw, px, g) in [
        (Centroider::Cog { window_px: 16 }, 16usize, p, 1.0),
        (
            Centroider::QuadCell,
            2,
            20.0 * sigma,
            (2.0 / std::f64::consts::PI).sqrt() / sigma,
        ),
    ] {
        let det = Detector {
            centroider,
            pixel_scale: px,
            read_noise_e: 1.5,
            excess_noise: 1.3f64.sqrt(),
            aliasing_var: 0.0,
        };
        let c = match centroider {
            Centroider::QuadCell => Centroid::QuadCell,
            Centroider::Cog { .. } => Centroid::Cog,
        };
        let img = gaussian_pixels(nw, px, sigma, 0.0);
        let f = frame_coefficients(c, &img, nw, px, 0);
        let coeffs = super::response::ResponseCoefficients {
            frames: 1,
            window: f.window,
            gain: [g; 2],
            photon: [f.photon; 2],
            pixel: [f.pixel; 2],
            floor: [0.0; 2],
            photon_se: [0.0; 2],
            pixel_se: [0.0; 2],
            floor_se: [0.0; 2],
        };
        let measured = det.response_measured(&spot, &coeffs.window_response(), 0);
        let analytic = det.response(&spot);
        for n in [30.0, 300.0, 1e4] {
            let a = det.slope_noise_with(&analytic, n, 0.7);
            let b = det.slope_noise_with(&measured, n, 0.7);
            let factor = match centroider {
                Centroider::QuadCell => {
                    let m = n * f.window;
                    let c2 = (1.3 * m + 4.0 * (1.5 * 1.5 + 1.3 * 0.7)) / (m * m);
                    1.0 + 3.0 * c2 + 15.0 * c2 * c2
                }
                Centroider::Cog { .. } => 1.0,
            };
            // the saturation clamp σ²σ²_max/(σ² + σ²_max) (σ²_max = L²/3, L = in_window/gain the
            // quad cell's range) comes after the factor: undo it, apply the factor, redo it
            let l = analytic.in_window / analytic.gain;
            let max = match centroider {
                Centroider::QuadCell => l * l / 3.0,
                Centroider::Cog { .. } => f64::INFINITY,
            };
            let lin = if max.is_finite() {
                a.var * max / (max - a.var)
            } else {
                a.var
            };
            let want = if max.is_finite() {
                lin * factor * max / (lin * factor + max)
            } else {
                lin
            };
            assert!(
                (b.var / want - 1.0).abs() < 1e-5,
                "{centroider:?} N {n}: {} vs {want}",
                b.var
            );
            assert_eq!(a.snr, b.snr);
        }
    }
}

/// The budget's evaluator on the measured response against the full photon-drawing simulation
/// (`noise_curve`: Poisson photons and background, excess noise, read noise, independent seeds)
/// on the small 8 m test system (tests.rs `small_spec`, 64² screens): 1×1 and 2×2 sensors, CoG
/// (8×8 pixels of 20 mas) and quad cell (2×2 of 40 mas), σ_r = 1 e⁻, b = 0.5 e⁻, F² = 1.3, at
/// fluxes of window SNR N⟨W⟩/√(F² N⟨W⟩ + n_pix(σ_r² + F² b)) ≥ 3. Tolerance 10 % + 3 combined
/// standard errors (2000 simulated frames, 1000 response frames), each axis's response against
/// that axis's simulated variance.
#[test]
fn prediction_matches_full_simulation() {
    let fluxes = [30.0, 100.0, 300.0, 1e3, 1e4];
    let mut worst: f64 = 0.0;
    for (centroid, n_sub, pix_mas) in [
        (Centroid::Cog, 1usize, 20.0),
        (Centroid::Cog, 2, 20.0),
        (Centroid::QuadCell, 1, 40.0),
        (Centroid::QuadCell, 2, 40.0),
    ] {
        let (mut spec, psd, g) = small_spec(1.0);
        spec.n_sub = n_sub;
        spec.centroid = centroid;
        spec.pixel_scale_rad = pix_mas * MAS;
        spec.detector.background_e = 0.5;
        spec.detector.excess_var = 1.3;
        let sim = Simulator::new(spec, &psd, g, 21).unwrap();
        let r = response(&sim, 1000, 22, &crate::cancel::never).unwrap();
        let curve = noise_curve(spec, &psd, g, &fluxes, 2000, 21, &crate::cancel::never).unwrap();
        assert_eq!(curve.gain, sim.gain);
        let det = Detector {
            centroider: match centroid {
                Centroid::Cog => Centroider::Cog { window_px: 8 },
                Centroid::QuadCell => Centroider::QuadCell,
            },
            pixel_scale: spec.pixel_scale_rad,
            read_noise_e: 1.0,
            excess_noise: 1.3f64.sqrt(),
            aliasing_var: 0.0,
        };
        let spot = Spot {
            strehl: 0.5,
            core_fwhm: 42.0 * MAS,
            halo_fwhm: 0.5 / 206_264.806,
        };
        let resp = det.responses_of(&spot, Some(&r.window_response()));
        let npix = det.n_pixels();
        for ((pt, &n), axis) in curve
            .points
            .iter()
            .zip(&fluxes)
            .flat_map(|p| [(p, 0usize), (p, 1)])
        {
            let nw = n * r.window;
            let snr = nw / (1.3 * nw + npix * (1.0 + 1.3 * 0.5)).sqrt();
            if snr < 3.0 {
                continue;
            }
            // per axis: each axis's response against that axis's simulated variance
            let sim_var = pt.var[axis];
            let sim_se = pt.var_se[axis];
            let pred = det.slope_noise_with(&resp[axis], n, 0.5).var;
            let se = sim_se.hypot(r.first_order(axis, n, 0.5, 1.0, 1.3).1);
            let ratio = pred / sim_var;
            worst = worst.max((ratio - 1.0).abs());
            eprintln!(
                "{centroid:?} {n_sub}x{n_sub} axis {axis} N {n}: snr {snr:.1} pred {:.4} sim {:.4} ± {:.4} mas² ratio {ratio:.3}",
                pred / MAS / MAS,
                sim_var / MAS / MAS,
                se / MAS / MAS
            );
            assert!(
                std::env::var("EXPLORE").is_ok() || (pred - sim_var).abs() < 0.1 * sim_var + 3.0 * se,
                "{centroid:?} {n_sub}×{n_sub} at N = {n}: predicted {pred} vs simulated {sim_var} ± {se}"
            );
        }
        eprintln!("{r:?}");
        if centroid == Centroid::Cog && n_sub == 1 {
            // pinned (seed 22, 1000 frames): the window holds 88.4 % of the light; the floor is
            // 0.74 mas rms (G-tilt − Z-tilt of the 8 m test pupil through the 8×8 window)
            assert!((r.window - 0.8836).abs() < 1e-3, "{r:?}");
            let floor = 0.5 * (r.floor[0] + r.floor[1]);
            assert!(((floor.sqrt() / MAS) - 0.744).abs() < 0.01, "{r:?}");
        }
    }
    // pinned: per axis (36 points, each with one axis's SE, √2 that of the old axis mean), the
    // largest deviation is 14.4 % (quad cell 1×1, x, at window SNR 3.9, the second-order regime:
    // 1.2 SE-combined σ beyond 10 %), all others ≤ 9.0 % (CoG 1×1, x, at 10⁴: 2.0 σ)
    assert!(worst < 0.15, "worst {worst}");
    eprintln!("worst |ratio − 1| = {worst}");
}

/// The floor target (response::FloorTarget) on the 8 m test pupil: from 64 frames it asks for
/// more, and the result is exactly [`response`] at the final count (the same frames in the same
/// order: frames 64, 65, … continue the sequence); each axis's floor SE is then within its bound
/// (5 % of the floor, or the cap reached). An unmet target stops at `max_frames`. Bad targets
/// name their field.
#[test]
fn floor_target_adds_frames_of_the_same_sequence() {
    use super::response::{response_to_target, FloorTarget};
    let (spec, psd, g) = small_spec(0.0);
    let sim = Simulator::with_calibration(spec, &psd, g, 4, 0).unwrap();
    let never = &crate::cancel::never;
    let target = FloorTarget {
        relative: 0.05,
        absolute: 0.0,
        max_frames: 4096,
    };
    let r = response_to_target(&sim, 64, Some(target), 8, never).unwrap();
    assert!(
        r.frames > 64 && r.frames <= 4096 && r.frames % 256 == 0,
        "{}",
        r.frames
    );
    assert_eq!(r, response(&sim, r.frames, 8, never).unwrap());
    for a in 0..2 {
        assert!(
            r.frames == 4096 || r.floor_se[a] <= 0.05 * r.floor[a],
            "axis {a}: {} ± {} at {} frames",
            r.floor[a],
            r.floor_se[a],
            r.frames
        );
    }
    eprintln!("frames {}, floor {:?} ± {:?}", r.frames, r.floor, r.floor_se);
    let capped = FloorTarget {
        relative: 1e-4,
        max_frames: 512,
        ..target
    };
    assert_eq!(
        response_to_target(&sim, 64, Some(capped), 8, never)
            .unwrap()
            .frames,
        512
    );
    // an absolute bound above the first frames' SE adds none
    let loose = FloorTarget {
        absolute: 1.0,
        ..target
    };
    assert_eq!(
        response_to_target(&sim, 64, Some(loose), 8, never)
            .unwrap()
            .frames,
        64
    );
    for (t, field) in [
        (
            FloorTarget {
                relative: 0.0,
                ..target
            },
            "floor_rel_se",
        ),
        (
            FloorTarget {
                absolute: f64::NAN,
                ..target
            },
            "floor_abs_se",
        ),
        (
            FloorTarget {
                max_frames: 10,
                ..target
            },
            "max_frames",
        ),
    ] {
        let e = response_to_target(&sim, 64, Some(t), 8, never)
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{e}");
    }
}
