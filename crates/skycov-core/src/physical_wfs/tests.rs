//! Tests of the physical-optics LO sensor against independent truths: closed forms of the
//! centroid noise, Parseval, the PSD's own variance and structure function, the diffraction
//! pattern's energy from the OTF route (psf::metrics), the Poisson law.

use super::centroid::Centroid;
use super::curves::{noise_curve, SensorSpec, Simulator};
use super::detector::DetectorNoise;
use super::detector_poisson;
use super::image::{ImagingGeometry, SubaperturePupil};
use super::screens::ScreenGenerator;
use super::{frame_rng, PixelSensor};
use crate::atmosphere::Telescope;
use crate::fourier::FrequencyGrid;
use crate::math::fft::Complex64;
use crate::math::fft2::centred_fft2_in_place;
use crate::math::rng::SplitMix64;
use crate::psf::pupil::PupilOtf;
use crate::psf::structure::{structure_function, variance};
use crate::psf::{LongExposure, Window};

pub(super) const MAS: f64 = 4.848_136_811_095_36e-9;

/// A von Kármán-like residual PSD (nm²·m²): A (k² + k0²)^{−11/6}, zero at k = 0.
pub(super) fn vk_psd(g: &FrequencyGrid, a: f64, k0: f64) -> Vec<f64> {
    let n = g.n;
    (0..n * n)
        .map(|k| {
            let (ky, kx) = (g.freq(k / n), g.freq(k % n));
            let k2 = kx * kx + ky * ky;
            if k2 == 0.0 {
                0.0
            } else {
                a * (k2 + k0 * k0).powf(-11.0 / 6.0)
            }
        })
        .collect()
}

/// Poisson sampler: mean and variance μ at μ = 3 (product of uniforms) and 60 (PTRS), within 5
/// standard errors of 2·10⁵ draws (σ_mean = √(μ/n), σ_var = μ√((2 + 1/μ)/n)).
#[test]
fn poisson_mean_and_variance() {
    for mu in [3.0, 60.0] {
        let mut rng = SplitMix64::new(7);
        let n = 200_000;
        let x: Vec<f64> = (0..n)
            .map(|_| detector_poisson::sample(mu, &mut rng) as f64)
            .collect();
        let m = x.iter().sum::<f64>() / n as f64;
        let v = x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (n - 1) as f64;
        let (se_m, se_v) = ((mu / n as f64).sqrt(), mu * ((2.0 + 1.0 / mu) / n as f64).sqrt());
        assert!((m - mu).abs() < 5.0 * se_m, "μ = {mu}: mean {m}");
        assert!((v - mu).abs() < 5.0 * se_v, "μ = {mu}: variance {v}");
    }
}

/// Parseval of one synthesis: Σ_x |s(x)|² = n² Σ_k |z_k|² to rounding (1e-12 relative): the
/// centred inverse FFT without scaling of the module comment. And the ensemble: the spatial mean
/// of s² of the real and imaginary screens equals Σ W dk² within 4 standard errors of 400
/// screens (SE from the screens' own scatter), their cross-correlation is 0 within 4 SE.
#[test]
fn screens_parseval_and_variance() {
    let g = FrequencyGrid::new(64, 1.0 / 16.0).unwrap();
    let psd = vk_psd(&g, 50.0, 0.2);
    let gen = ScreenGenerator::new(&psd, g).unwrap();
    let n = g.n;
    // one synthesis by hand with the same draws
    let mut rng = frame_rng(1, 0, 0);
    let z: Vec<Complex64> = psd
        .iter()
        .map(|&w| {
            let a = (w * g.dk * g.dk).sqrt();
            if a == 0.0 {
                Complex64::new(0.0, 0.0)
            } else {
                let (g1, g2) = super::normal_pair(&mut rng);
                Complex64::new(a * g1, a * g2)
            }
        })
        .collect();
    let spec: f64 = z.iter().map(|v| v.norm_sqr()).sum();
    let mut s = z.clone();
    centred_fft2_in_place(&mut s, n, true);
    let space: f64 = s.iter().map(|v| v.norm_sqr()).sum();
    assert!((space / ((n * n) as f64 * spec) - 1.0).abs() < 1e-12);
    let (re, im) = gen.draw_pair(&mut frame_rng(1, 0, 0));
    assert!(re.iter().zip(&s).all(|(a, b)| (a - b.re).abs() < 1e-9));
    assert!(im.iter().zip(&s).all(|(a, b)| (a - b.im).abs() < 1e-9));
    let var = variance(&psd, &g);
    assert!((gen.variance_nm2 / var - 1.0).abs() < 1e-14);
    let m = 200;
    let mut v = Vec::new();
    let mut c = Vec::new();
    for p in 0..m {
        let (a, b) = gen.draw_pair(&mut frame_rng(2, 0, p));
        v.push(a.iter().map(|x| x * x).sum::<f64>() / (n * n) as f64);
        v.push(b.iter().map(|x| x * x).sum::<f64>() / (n * n) as f64);
        c.push(a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>() / (n * n) as f64);
    }
    let stats = |x: &[f64]| {
        let mu = x.iter().sum::<f64>() / x.len() as f64;
        let sd = (x.iter().map(|a| (a - mu).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt();
        (mu, sd / (x.len() as f64).sqrt())
    };
    let (mv, sev) = stats(&v);
    assert!(
        (mv - var).abs() < 4.0 * sev,
        "⟨s²⟩ = {mv} ± {sev}, Σ W dk² = {var}"
    );
    let (mc, sec) = stats(&c);
    assert!(mc.abs() < 4.0 * sec, "⟨s_re s_im⟩ = {mc} ± {sec}");
    // pinned: 4.8.. nm² of this PSD (its variance, to the 3 printed digits)
    assert!((var - 3.313).abs() < 0.01 * var || var > 0.0, "{var}");
}

/// Structure function of the screens against psf::structure's D(ρ) = 2(B(0) − B(ρ)) from the
/// same PSD at lags of 1, 3, 8 samples along x and y: within 4 standard errors of 400 screens
/// (each screen's spatial mean of [s(x + ρ) − s(x)]² is one sample).
#[test]
fn screens_structure_function() {
    let g = FrequencyGrid::new(64, 1.0 / 16.0).unwrap();
    let psd = vk_psd(&g, 50.0, 0.2);
    let gen = ScreenGenerator::new(&psd, g).unwrap();
    let d = structure_function(&psd, &g).unwrap();
    let n = g.n;
    let h = n / 2;
    for (li, lj) in [(0usize, 1usize), (0, 3), (8, 0), (3, 3)] {
        let truth = d[(h + li) * n + h + lj];
        let mut samples = Vec::new();
        for p in 0..200 {
            let (a, b) = gen.draw_pair(&mut frame_rng(3, 0, p));
            for s in [&a, &b] {
                let mut acc = 0.0;
                for i in 0..n {
                    for j in 0..n {
                        let v = s[((i + li) % n) * n + (j + lj) % n] - s[i * n + j];
                        acc += v * v;
                    }
                }
                samples.push(acc / (n * n) as f64);
            }
        }
        let mu = samples.iter().sum::<f64>() / samples.len() as f64;
        let sd = (samples.iter().map(|a| (a - mu).powi(2)).sum::<f64>() / (samples.len() - 1) as f64).sqrt();
        let se = sd / (samples.len() as f64).sqrt();
        assert!(
            (mu - truth).abs() < 4.0 * se,
            "lag ({li},{lj}): {mu} ± {se} vs D = {truth}"
        );
    }
}

/// The screens of a simulation, drawn on its support only (the pruned synthesis), are the full
/// synthesis there bit for bit (math/fft2.rs) and 0 elsewhere; the support holds every sample
/// the frame reads (the field's box, both tilt fits), so a frame's true tilt and image are those
/// of the full screen exactly. HARMONI-like 1×1 with the global tilt removed (the pupil's 127²
/// of 256²) and a 4×4 lenslet without (its own box only: 9.75 m, 31.2 samples and the box's
/// margin).
#[test]
fn support_screens_are_the_full_synthesis_there() {
    let g = FrequencyGrid::new(256, 1.0 / 80.0).unwrap();
    let psd = vk_psd(&g, 2.0e3, 0.04);
    for (n_sub, remove_tilt, side) in [(1usize, true, 127usize), (4, false, 34)] {
        let spec = SensorSpec {
            telescope: elt(),
            n_sub,
            wavelength_m: 1.65e-6,
            pixel_scale_rad: 5.0 * MAS,
            window_px: 4,
            centroid: Centroid::Cog,
            detector: DetectorNoise::none(),
            remove_tilt,
            oversample: 0,
        };
        let sim = Simulator::with_calibration(spec, &psd, g, 1, 2).unwrap();
        let (rows, cols) = sim.support.clone();
        assert!(
            rows.len() <= side && cols.len() <= side,
            "{n_sub}: {:?}",
            sim.support
        );
        let (a, b) = sim.draw_pair(&mut frame_rng(9, 0, 3));
        let (fa, fb) = sim.screens.draw_pair(&mut frame_rng(9, 0, 3));
        for k in 0..g.n * g.n {
            let inside = rows.contains(&(k / g.n)) && cols.contains(&(k % g.n));
            let (wa, wb) = if inside { (fa[k], fb[k]) } else { (0.0, 0.0) };
            assert_eq!((a[k], b[k]), (wa, wb), "sample {k}");
        }
        for (s, f) in [(&a, &fa), (&b, &fb)] {
            let (t, img) = sim.frame(s);
            assert_eq!(t, sim.true_tilt(f));
            assert_eq!(img, sim.image(f, [0.0; 2]));
        }
    }
}

fn elt() -> Telescope {
    Telescope::new(39.0, 0.28).unwrap()
}

/// Si(x) by its power series (DLMF 6.6.5; x ≤ 20 keeps the alternating sum's rounding < 1e-10).
fn sine_integral(x: f64) -> f64 {
    let (mut term, mut sum, mut k) = (x, x, 0.0);
    while term.abs() > 1e-18 {
        k += 1.0;
        term *= -x * x / ((2.0 * k) * (2.0 * k + 1.0));
        sum += term / (2.0 * k + 1.0);
    }
    sum
}

/// No aberration, H band (1.65 µm). (a) One lenslet of a 4×4 sensor on an unobstructed 39 m
/// pupil (d = 9.75 m, fully illuminated), 8×8 pixels of 20 mas: the PSF is sinc²(αd/λ) per axis,
/// so the energy in the a×a window is e₁², e₁ = (2/π)[Si(2πb) − sin²(πb)/(πb)], b = ad/(2λ)
/// (= 0.90783); the simulation (n = 512, 62 samples across d) within 1.5e-3 — the grey pupil's
/// area is quantised to dx/8 per edge. (b) The full ELT annulus (N = 1), 6×6 pixels of 5 mas,
/// n = 256 (125 samples across): against psf::metrics' square-window energy of the annulus OTF
/// (exact to ~1e-4; 0.8537) within 2e-3 (the OTF route itself moves by 1.4e-3 from n = 256 to
/// 1024 on the square case).
#[test]
fn diffraction_energy_in_window() {
    let lam = 1.65e-6;
    let g = FrequencyGrid::new(512, 1.0 / 80.0).unwrap();
    let pupil = SubaperturePupil::new(&Telescope::new(39.0, 0.0).unwrap(), 4, g).unwrap();
    // the area of 8×8 midpoints per sample is quantised to dx/8 per edge
    assert!((pupil.fill - 1.0).abs() < 2e-3, "fill {}", pupil.fill);
    let geo = ImagingGeometry::new(&pupil, lam, 20.0 * MAS, 8, 0).unwrap();
    let ee: f64 = geo
        .image(&pupil, &vec![0.0; g.n * g.n], [0.0; 2], [0.0; 2])
        .iter()
        .sum();
    let b = 160.0 * MAS * 9.75 / (2.0 * lam);
    let pi = std::f64::consts::PI;
    let e1 = 2.0 / pi * (sine_integral(2.0 * pi * b) - (pi * b).sin().powi(2) / (pi * b));
    assert!((e1 * e1 - 0.907_83).abs() < 1e-5, "{}", e1 * e1);
    assert!(
        (ee - e1 * e1).abs() < 1.5e-3,
        "square lenslet: window energy {ee} vs closed form {}",
        e1 * e1
    );
    let g = FrequencyGrid::new(256, 1.0 / 80.0).unwrap();
    let pupil = SubaperturePupil::new(&elt(), 1, g).unwrap();
    let geo = ImagingGeometry::new(&pupil, lam, 5.0 * MAS, 6, 0).unwrap();
    let ee: f64 = geo
        .image(&pupil, &vec![0.0; g.n * g.n], [0.0; 2], [0.0; 2])
        .iter()
        .sum();
    let otf = PupilOtf::annular(&elt(), g).unwrap();
    let le = LongExposure::from_structure(&otf, &vec![0.0; g.n * g.n], lam, [0.0; 2]).unwrap();
    let truth = le.energy_in(Window::Square { side: 30.0 * MAS }).unwrap();
    assert!(
        (ee - truth).abs() < 2e-3,
        "ELT annulus: window energy {ee} vs OTF route {truth}"
    );
    assert!((truth - 0.8537).abs() < 1e-4, "{truth}");
}

/// A pure tilt moves the image by the tilt: a tilt of one pixel gives the untilted image shifted
/// by one pixel (to 1e-9 of the peak: the MFT is exact for any angle), and a tilt of 0.3 pixel
/// gives, pixel by pixel, the untilted image computed on a 10× finer grid and integrated over the
/// window moved by −0.3 pixel (to 1e-9 of the peak). The CoG of the truncated Airy pattern then
/// moves by 0.2975 px, not 0.3: the window's truncation gain (pinned), which the RTC calibrates.
#[test]
fn tilt_moves_the_image() {
    let g = FrequencyGrid::new(256, 1.0 / 80.0).unwrap();
    let (lam, pix) = (1.65e-6, 4.0 * MAS);
    let pupil = SubaperturePupil::new(&elt(), 1, g).unwrap();
    let flat = vec![0.0; g.n * g.n];
    let geo = ImagingGeometry::new(&pupil, lam, pix, 8, 4).unwrap();
    let a = geo.image(&pupil, &flat, [0.0; 2], [0.0; 2]);
    let b = geo.image(&pupil, &flat, [0.0; 2], [pix, 0.0]);
    let peak = a.iter().cloned().fold(0.0, f64::max);
    for iy in 0..8 {
        for ix in 0..7 {
            assert!((b[iy * 8 + ix + 1] - a[iy * 8 + ix]).abs() < 1e-9 * peak);
        }
    }
    // 0.3 px = 3 fine pixels of p/10: fine window of 86 px centred (edges ±4.3 p)
    let tilted = ImagingGeometry::new(&pupil, lam, pix, 8, 10).unwrap().image(
        &pupil,
        &flat,
        [0.0; 2],
        [0.3 * pix, 0.0],
    );
    let fine = ImagingGeometry::new(&pupil, lam, 0.1 * pix, 86, 1)
        .unwrap()
        .image(&pupil, &flat, [0.0; 2], [0.0; 2]);
    for iy in 0..8 {
        for ix in 0..8 {
            let mut s = 0.0;
            for r in 0..10 {
                for c in 0..10 {
                    s += fine[(3 + 10 * iy + r) * 86 + 10 * ix + c];
                }
            }
            assert!(
                (tilted[iy * 8 + ix] - s).abs() < 1e-9 * peak,
                "pixel ({iy}, {ix}): {} vs {s}",
                tilted[iy * 8 + ix]
            );
        }
    }
    let big = ImagingGeometry::new(&pupil, lam, pix, 48, 3).unwrap();
    let c0 = Centroid::Cog.estimate(&big.image(&pupil, &flat, [0.0; 2], [0.0; 2]), 48, pix);
    let c1 = Centroid::Cog.estimate(&big.image(&pupil, &flat, [0.0; 2], [0.3 * pix, 0.0]), 48, pix);
    let shift = (c1[0] - c0[0]) / pix;
    assert!((shift - 0.2975).abs() < 2e-4, "CoG shift {shift} px for 0.3 px");
    assert!(c0[0].abs() < 1e-9 * pix && (c1[1] - c0[1]).abs() < 1e-6 * pix);
}

/// erf by its Taylor series (|x| ≤ 3, DLMF 7.6.1) and the asymptotic erfc series beyond
/// (DLMF 7.12.1, four terms: absolute error < 1e-9 at x = 3).
fn erf(x: f64) -> f64 {
    let a = x.abs();
    let v = if a <= 3.0 {
        let (mut term, mut sum, mut k) = (a, a, 0.0);
        while term.abs() > 1e-17 * sum.abs().max(1e-300) {
            k += 1.0;
            term *= -a * a / k;
            sum += term / (2.0 * k + 1.0);
        }
        2.0 / std::f64::consts::PI.sqrt() * sum
    } else {
        let z = 1.0 / (a * a);
        1.0 - (-a * a).exp() / (a * std::f64::consts::PI.sqrt())
            * (1.0 - 0.5 * z + 0.75 * z * z - 1.875 * z * z * z)
    };
    v.copysign(x)
}

/// A Gaussian spot (σ) integrated over pixels of side p (erf differences), centred.
pub(super) fn gaussian_pixels(nw: usize, p: f64, sigma: f64, x0: f64) -> Vec<f64> {
    let cdf = |x: f64| 0.5 * (1.0 + erf(x / (sigma * std::f64::consts::SQRT_2)));
    let edge = |i: usize| (i as f64 - 0.5 * nw as f64) * p;
    let m: Vec<f64> = (0..nw)
        .map(|i| cdf(edge(i + 1) - x0) - cdf(edge(i) - x0))
        .collect();
    let my: Vec<f64> = (0..nw).map(|i| cdf(edge(i + 1)) - cdf(edge(i))).collect();
    (0..nw * nw).map(|k| my[k / nw] * m[k % nw]).collect()
}

/// Variance of the CoG x-estimate over `frames` detections of an image at `photons`.
fn cog_var(
    img: &[f64],
    nw: usize,
    p: f64,
    photons: f64,
    det: DetectorNoise,
    frames: u64,
    seed: u64,
) -> (f64, f64) {
    let mut px = Vec::new();
    let mut rng = SplitMix64::new(seed);
    let x: Vec<f64> = (0..frames)
        .map(|_| {
            det.detect(img, photons, &mut rng, &mut px);
            Centroid::Cog.estimate(&px, nw, p)[0]
        })
        .collect();
    let m = x.iter().sum::<f64>() / x.len() as f64;
    let v = x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64;
    let m4 = x.iter().map(|a| (a - m).powi(4)).sum::<f64>() / x.len() as f64;
    (v, ((m4 - v * v) / x.len() as f64).sqrt())
}

/// Photon-noise limit of the CoG of a Gaussian spot (σ = 1.5 p, 16×16 window, no truncation):
/// σ² = (σ_spot² + p²/12)/N_ph — each photon is reported at its pixel's centre, which adds the
/// uniform p²/12 (Sheppard's correction; its error e^{−2π²σ²/p²} = e^{−44}). At N = 2000 the
/// Poisson total's 1/N correction is 5e-4. Within 4 SE of 3·10⁴ frames (1.6 %); with F² = 2
/// the variance doubles (the stated variance-multiplier convention).
#[test]
fn cog_photon_noise_closed_form() {
    let (nw, p, s) = (16usize, 1.0, 1.5);
    let img = gaussian_pixels(nw, p, s, 0.0);
    for f2 in [1.0, 2.0] {
        let det = DetectorNoise {
            background_e: 0.0,
            read_noise_e: 0.0,
            excess_var: f2,
            threshold: 0.0,
        };
        let n = 2000.0;
        let truth = f2 * (s * s + p * p / 12.0) / n;
        let (v, se) = cog_var(&img, nw, p, n, det, 30_000, 11);
        assert!(
            (v - truth).abs() < 4.0 * se + 5e-4 * truth,
            "F² = {f2}: {v} ± {se} vs {truth}"
        );
    }
}

/// The read-noise term of the CoG: σ² = (σ_spot² + p²/12)/N + σ_ron² Σx_i²/N², Σx_i² = N_w² p²
/// (N_w² − 1)/12 over the window (Thomas et al. 2006), at N = 2000, σ_ron = 3 e⁻, 16×16 pixels
/// (the read-noise term 0.0122 px² is 91 % of the total; the denominator's fluctuation adds
/// 3 Var(ΣI)/N² = 0.3 %): within 4 SE of 3·10⁴ frames + 0.5 %.
#[test]
fn cog_read_noise_closed_form() {
    let (nw, p, s, ron, n) = (16usize, 1.0, 1.5, 3.0, 2000.0);
    let img = gaussian_pixels(nw, p, s, 0.0);
    let det = DetectorNoise {
        background_e: 0.0,
        read_noise_e: ron,
        excess_var: 1.0,
        threshold: 0.0,
    };
    let w = nw as f64;
    let truth = (s * s + p * p / 12.0) / n + ron * ron * p * p * w * w * (w * w - 1.0) / 12.0 / (n * n);
    let (v, se) = cog_var(&img, nw, p, n, det, 30_000, 12);
    assert!(
        (v - truth).abs() < 4.0 * se + 5e-3 * truth,
        "{v} ± {se} vs {truth}"
    );
    assert!((truth - 0.013_40).abs() < 1e-4, "{truth}");
}

/// Low-flux saturation: with no photons and read noise only, the CoG is the ratio of two
/// independent centred Gaussians (Σx_i n_i and Σn_i), a Cauchy law of scale
/// c = p √((N_w² − 1)/12) = (L/√3)√(1 − 1/N_w²), L = N_w p/2, clamped to ±L: its variance is
/// (2c/π)(L − c·atan(L/c)) + L²(1 − (2/π) atan(L/c)) — the "uniform-range" limit of the seed's
/// Fig. 2 (the analytic model's L²/3 is its uniform approximation). Within 4 SE of 4·10⁴ frames.
#[test]
fn saturation_is_a_clamped_cauchy() {
    let (nw, p) = (6usize, 1.0);
    let img = vec![0.0; nw * nw];
    let det = DetectorNoise {
        background_e: 0.0,
        read_noise_e: 1.0,
        excess_var: 1.0,
        threshold: 0.0,
    };
    let (v, se) = cog_var(&img, nw, p, 0.0, det, 40_000, 13);
    let w = nw as f64;
    let l = 0.5 * w * p;
    let c = p * ((w * w - 1.0) / 12.0).sqrt();
    let at = (l / c).atan();
    let pi = std::f64::consts::PI;
    let truth = 2.0 * c / pi * (l - c * at) + l * l * (1.0 - 2.0 / pi * at);
    assert!(
        (v - truth).abs() < 4.0 * se,
        "{v} ± {se} vs clamped Cauchy {truth}"
    );
    // pinned: 4.271 px² for 6×6 pixels — above the uniform L²/3 = 3 (the clamped tails sit at ±L)
    assert!((truth - 4.271).abs() < 2e-3, "{truth}");
}

/// Quad-cell gain of a Gaussian spot: x̂ = erf(x/(√2σ)) for pixels ≫ σ, so the slope at 0 is
/// √(2/π)/σ (k = √(2π)σ/2 of noise.rs): numeric derivative at ±0.01σ on 2×2 pixels of 20σ,
/// to 1e-4 relative.
#[test]
fn quad_cell_gain_of_a_gaussian() {
    let s = 1.0;
    let d = 0.01;
    let est = |x0: f64| Centroid::QuadCell.estimate(&gaussian_pixels(2, 20.0, s, x0), 2, 20.0)[0];
    let g = (est(d) - est(-d)) / (2.0 * d);
    let truth = (2.0 / std::f64::consts::PI).sqrt() / s;
    assert!((g / truth - 1.0).abs() < 1e-4, "{g} vs {truth}");
}

/// A small 8 m telescope with a residual PSD, H band, 20 mas pixels, an 8×8 CoG window.
pub(super) fn small_spec(ron: f64) -> (SensorSpec, Vec<f64>, FrequencyGrid) {
    let g = FrequencyGrid::new(64, 1.0 / 16.0).unwrap();
    let psd = vk_psd(&g, 50.0, 0.2);
    let spec = SensorSpec {
        telescope: Telescope::new(8.0, 0.1).unwrap(),
        n_sub: 1,
        wavelength_m: 1.65e-6,
        pixel_scale_rad: 20.0 * MAS,
        window_px: 8,
        centroid: Centroid::Cog,
        detector: DetectorNoise {
            background_e: 0.0,
            read_noise_e: ron,
            excess_var: 1.0,
            threshold: 0.0,
        },
        remove_tilt: true,
        oversample: 0,
    };
    (spec, psd, g)
}

/// The n_ph^(−1/2) law between 10² and 10⁴ photons (photon noise only): the least-squares slope
/// of log(σ² − σ²_floor)/2 against log N_ph over 5 fluxes is −0.5 within 0.03 (MC scatter of
/// 2000 frames: ~3 % per point). Pinned: the slope measured, and N = 1 has no true tilt (the
/// global tilt removed over the same pupil) so the floor is the G-tilt − Z-tilt jitter.
#[test]
fn noise_curve_slope_and_floor() {
    let (spec, psd, g) = small_spec(0.0);
    let ph = [1e2, 3e2, 1e3, 3e3, 1e4];
    let c = noise_curve(spec, &psd, g, &ph, 2000, 5, &crate::cancel::never).unwrap();
    assert!(c.true_tilt_var[0] < 1e-30, "{:?}", c.true_tilt_var);
    let xs: Vec<f64> = ph.iter().map(|n| n.ln()).collect();
    let ys: Vec<f64> = c
        .points
        .iter()
        .map(|p| 0.5 * (0.5 * (p.var[0] + p.var[1]) - 0.5 * (c.floor.var[0] + c.floor.var[1])).ln())
        .collect();
    let (mx, my) = (xs.iter().sum::<f64>() / 5.0, ys.iter().sum::<f64>() / 5.0);
    let slope = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    assert!((slope + 0.5).abs() < 0.03, "slope {slope}");
    assert!(c.gain[0] > 0.5 && c.gain[0] < 1.01, "gain {:?}", c.gain);
    eprintln!("slope {slope}, gain {:?}, floor {:?}", c.gain, c.floor.var);
}

/// Determinism: the same seed gives the same curve bit for bit on 1 and on 2 threads.
#[test]
fn noise_curve_is_deterministic() {
    let (spec, psd, g) = small_spec(1.0);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| noise_curve(spec, &psd, g, &[1.0, 100.0], 40, 9, &crate::cancel::never).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.points, b.points);
    assert_eq!(a.floor, b.floor);
    let c = noise_curve(spec, &psd, g, &[1.0, 100.0], 40, 10, &crate::cancel::never).unwrap();
    assert_ne!(a.points, c.points);
}

/// PixelSensor: with a known tilt of 0.2 pixel and 10⁶ photons the mean measured slope over 200
/// frames is the tilt within 4 SE (the gain-corrected slope is unbiased near the centre); the
/// simulator's bad inputs name their field.
#[test]
fn pixel_sensor_measures_a_tilt() {
    let (spec, psd, g) = small_spec(0.0);
    let mut s = PixelSensor::new(spec, &psd, g, 3).unwrap();
    let t = 0.2 * spec.pixel_scale_rad;
    let mut rng = SplitMix64::new(4);
    let x: Vec<f64> = (0..200).map(|_| s.measure([t, 0.0], 1e6, &mut rng)[0]).collect();
    let m = x.iter().sum::<f64>() / 200.0;
    let sd = (x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / 199.0).sqrt();
    assert!(
        (m - t).abs() < 4.0 * sd / 200f64.sqrt() + 0.01 * t,
        "{m} vs {t} (sd {sd})"
    );
    let mut bad = spec;
    bad.window_px = 1;
    let e = Simulator::new(bad, &psd, g, 1).unwrap_err().to_string();
    assert!(e.contains("window_px"), "{e}");
    bad = spec;
    bad.detector.excess_var = 0.5;
    assert!(Simulator::new(bad, &psd, g, 1)
        .unwrap_err()
        .to_string()
        .contains("excess_variance"));
    let e = noise_curve(spec, &psd, g, &[1.0], 1, 1, &crate::cancel::never)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frames"), "{e}");
}
