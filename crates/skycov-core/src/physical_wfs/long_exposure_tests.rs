//! Tests of the exact long-exposure image (long_exposure.rs) against independent truths: the
//! diffraction image of a flat wavefront, the brute-force mean of many screens' images, and the
//! finite-screen gain calibration.

use super::curves::{Simulator, EXACT_CALIBRATION};
use super::frame_rng;
use super::long_exposure::MeanOtf;
use super::tests::small_spec;

/// No turbulence (W = 0): every screen is flat, so the mean image is the diffraction image of
/// image.rs's field (a different route: the lag sum against the field's matrix transform),
/// equal to 1e-12 of the peak pixel (rounding of ~10⁶ summed terms), untilted and tilted by
/// 0.3 λ/d.
#[test]
fn flat_wavefront_is_the_diffraction_image() {
    let (spec, psd, g) = small_spec(0.0);
    let zero = vec![0.0; psd.len()];
    let sim = Simulator::with_calibration(spec, &zero, g, 1, 2).unwrap();
    let otf = MeanOtf::new(&sim.pupil, &sim.screens, spec.wavelength_m, true);
    let d = 0.3 * spec.wavelength_m / sim.pupil.side_m;
    for tilt in [[0.0, 0.0], [d, -0.5 * d]] {
        let want = sim.image(&zero, tilt);
        let got = otf.image(&sim.imaging, &sim.pupil, tilt);
        let peak = want.iter().cloned().fold(0.0, f64::max);
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-12 * peak, "tilt {tilt:?}: {a} vs {b}");
        }
    }
}

/// The exact mean image against the brute-force mean of 4000 screens' images (the 8 m test
/// pupil, 8×8 CoG of 20 mas, H): 1×1 and 2×2 with the pupil's tilt removed, and 1×1 without the
/// removal. Every pixel within 4.5 standard errors of the brute-force mean (SE from the 4000
/// images' own scatter; 64 pixels per case, so a 4.5σ bound fails by chance with p ≈ 4e-4).
/// The check resolves the tilt removal on the 1×1 pupil: the exact image of the other removal
/// setting is off by more than 10 SE in some pixel (measured 38; on the 2×2 sub-aperture the
/// global removal moves the mean image by only 2.6 SE, so it is not asserted there).
#[test]
fn mean_image_is_the_mean_of_many_screens() {
    let (base, psd, g) = small_spec(0.0);
    let screens = 4000usize;
    for (n_sub, remove) in [(1usize, true), (2, true), (1, false)] {
        let mut spec = base;
        spec.n_sub = n_sub;
        spec.remove_tilt = remove;
        let sim = Simulator::with_calibration(spec, &psd, g, 3, 2).unwrap();
        let npx = sim.imaging.window_px * sim.imaging.window_px;
        let (mut s1, mut s2) = (vec![0.0; npx], vec![0.0; npx]);
        for p in 0..screens / 2 {
            let (a, b) = sim.screens.draw_pair(&mut frame_rng(77, 0, p as u64));
            for s in [a, b] {
                for (k, v) in sim.image(&s, [0.0; 2]).iter().enumerate() {
                    s1[k] += v;
                    s2[k] += v * v;
                }
            }
        }
        let m = screens as f64;
        let exact = MeanOtf::new(&sim.pupil, &sim.screens, spec.wavelength_m, remove).image(
            &sim.imaging,
            &sim.pupil,
            [0.0; 2],
        );
        let other = MeanOtf::new(&sim.pupil, &sim.screens, spec.wavelength_m, !remove).image(
            &sim.imaging,
            &sim.pupil,
            [0.0; 2],
        );
        let (mut worst, mut other_worst): (f64, f64) = (0.0, 0.0);
        for k in 0..npx {
            let mu = s1[k] / m;
            let se = ((s2[k] / m - mu * mu) / (m - 1.0)).sqrt();
            worst = worst.max(((exact[k] - mu) / se).abs());
            other_worst = other_worst.max(((other[k] - mu) / se).abs());
        }
        eprintln!("n_sub {n_sub} remove {remove}: worst |z| {worst:.2}, other removal {other_worst:.1}");
        assert!(worst < 4.5, "n_sub {n_sub} remove {remove}: worst |z| {worst}");
        if n_sub == 1 {
            assert!(other_worst > 10.0, "n_sub {n_sub} remove {remove}: {other_worst}");
        }
    }
}

/// The gain on the exact long exposure against the finite-screen calibration (the RTC's mean
/// image) at 512 screens, 8 independent seeds: the exact gain within 3 standard errors of the
/// seeds' mean (SE = sd/√8; the finite calibration's ratio bias is O(1/512) of its scatter;
/// measured 0.930328 against 0.930284 ± 8e-5 and 0.930442 ± 8e-5).
/// Pinned: the exact gains of the 8 m test pupil, 1×1 CoG, to 1e-6 (a regression pin of this
/// computation, the truth being the seeds' mean).
#[test]
fn exact_gain_is_the_many_screen_calibration() {
    let (spec, psd, g) = small_spec(0.0);
    let exact = Simulator::with_calibration(spec, &psd, g, 1, EXACT_CALIBRATION)
        .unwrap()
        .gain;
    let seeds = 8;
    let gains: Vec<[f64; 2]> = (0..seeds)
        .map(|s| {
            Simulator::with_calibration(spec, &psd, g, 100 + s, 512)
                .unwrap()
                .gain
        })
        .collect();
    for a in 0..2 {
        let mu = gains.iter().map(|v| v[a]).sum::<f64>() / seeds as f64;
        let sd = (gains.iter().map(|v| (v[a] - mu).powi(2)).sum::<f64>() / (seeds - 1) as f64).sqrt();
        let se = sd / (seeds as f64).sqrt();
        eprintln!(
            "axis {a}: exact {:.7}, 512-screen mean {mu:.7} ± {se:.2e} (sd {sd:.2e})",
            exact[a]
        );
        assert!(
            (exact[a] - mu).abs() < 3.0 * se,
            "axis {a}: exact {} vs {mu} ± {se}",
            exact[a]
        );
    }
    // x and y agree: the test pupil and PSD are symmetric under x ↔ y
    for (a, want) in [(0, 0.930_328_0), (1, 0.930_328_0)] {
        assert!((exact[a] - want).abs() < 1e-6, "axis {a}: {}", exact[a]);
    }
}
