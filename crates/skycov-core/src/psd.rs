//! Temporal power spectral densities of tip/tilt disturbances.
//!
//! All PSDs here are one-sided, in Hz, for the tilt angle per axis in mas² / Hz (a Zernike tilt
//! coefficient a in metres of OPD is the angle 4a/D radians, docs/conventions.md).
//!
//! Turbulence (frozen flow, Conan, Rousset & Madec 1995, JOSA A 12, 1559): layer l moves with
//! speed v_l towards ê_l, so a_j(t) has the two-sided PSD
//!   S_j(ν) = Σ_l (w_l / v_l) ∫ df_⊥ W(f) |M_j(f)|²,  f = (ν/v_l) ê_l + f_⊥ ê_⊥,
//! which integrates over ν to ⟨a_j²⟩ (Parseval; tested against the covariance core). Layers
//! without wind (v = 0) contribute a static tilt, which has no temporal PSD and is reported
//! apart ([`TurbulenceTilt::static_variance_mas2`]).
//!
//! Vibrations: a damped resonance driven by white noise, PSD ∝ 1/((ν0² − ν²)² + (2ξν0ν)²),
//! normalised to the requested rms [Correia, Véran & Herriot 2012, JOSA A 29, 185].

use crate::atmosphere::{tilt_mas2_per_m2, Atmosphere, Telescope, LAMBDA_REF_M};
use crate::error::{positive, Error, Result};
use crate::math::fft::{fft_in_place, Complex64};
use crate::math::rng::SplitMix64;
use crate::math::special::{bessel_j_all, gauss_legendre, BESSEL_MAX_ORDER};
use rayon::prelude::*;
use std::f64::consts::PI;

/// Tip (x) and tilt (y) temporal PSDs of the turbulence on axis.
#[derive(Clone, Debug)]
pub struct TurbulenceTilt {
    pub tip: Vec<f64>,
    pub tilt: Vec<f64>,
    /// Variance (mas², per axis) of layers with zero wind speed: frozen, no temporal content.
    pub static_variance_mas2: f64,
}

/// One-sided tip/tilt PSDs (mas²/Hz) of the frozen-flow turbulence at frequencies `f_hz` > 0.
pub fn turbulence_tilt(atm: &Atmosphere, tel: &Telescope, f_hz: &[f64]) -> Result<TurbulenceTilt> {
    for (i, &f) in f_hz.iter().enumerate() {
        if !(f.is_finite() && f > 0.0) {
            return Err(Error::invalid(
                format!("f_hz[{i}]"),
                f,
                "temporal frequencies must be finite and > 0 Hz",
            ));
        }
    }
    let d = tel.diameter_m;
    let k_opd = LAMBDA_REF_M / (2.0 * PI);
    let to_mas2 = tilt_mas2_per_m2(d) * k_opd * k_opd;
    let inv_l0_sq = if atm.l0_m().is_finite() {
        1.0 / atm.l0_m().powi(2)
    } else {
        0.0
    };
    let psd = |f2: f64| atm.phase_psd_sq(f2);
    let moving: Vec<(f64, f64, f64)> = atm
        .layers()
        .iter()
        .filter(|l| l.weight > 0.0 && l.wind_speed_mps > 0.0)
        .map(|l| (l.weight, l.wind_speed_mps, l.wind_dir_rad))
        .collect();
    // The expensive part of the ⊥ integral (W and the Bessel factor at each quadrature node)
    // depends on the layer only through f_∥ = ν/v: layers of one speed share it (the ESO
    // 35-layer profile has 24 speeds); the direction enters after, per layer, in the same
    // operations as for a layer alone (bit for bit).
    let mut speeds: Vec<f64> = Vec::new();
    let layer_speed: Vec<usize> = moving
        .iter()
        .map(|&(_, v, _)| match speeds.iter().position(|&u| u == v) {
            Some(k) => k,
            None => {
                speeds.push(v);
                speeds.len() - 1
            }
        })
        .collect();
    let (gx, gw) = gauss_legendre(16);
    let out: Vec<(f64, f64)> = f_hz
        .par_iter()
        .map(|&nu| {
            // ∫ over f_⊥ ∈ (−∞, ∞) as ∫_0^∞ of the sum at ±f_⊥.
            let nodes: Vec<Vec<PerpendicularNode>> = speeds
                .iter()
                .map(|&v| {
                    let fpar = nu / v;
                    let scale = (fpar * fpar + inv_l0_sq).sqrt();
                    perpendicular_nodes(fpar, scale, d, &psd, &gx, &gw)
                })
                .collect();
            let (mut sx, mut sy) = (0.0, 0.0);
            for (&(w, v, dir), &k) in moving.iter().zip(&layer_speed) {
                let (c, s) = (dir.cos(), dir.sin());
                let (ix, iy) = perpendicular_integral(nu / v, c, s, &nodes[k]);
                // two-sided → one-sided: × 2
                sx += 2.0 * w / v * ix;
                sy += 2.0 * w / v * iy;
            }
            (sx * to_mas2, sy * to_mas2)
        })
        .collect();
    let static_w: f64 = atm
        .layers()
        .iter()
        .filter(|l| l.weight > 0.0 && l.wind_speed_mps == 0.0)
        .map(|l| l.weight)
        .sum();
    let static_variance_mas2 = if static_w > 0.0 {
        let model = crate::covariance::CovarianceModel::new(atm, tel, &[2], f64::INFINITY, f64::INFINITY)?;
        let mut v = [0.0];
        model.block_exact(0.0, 0.0, &mut v)?;
        v[0] * tilt_mas2_per_m2(d) * static_w
    } else {
        0.0
    };
    Ok(TurbulenceTilt {
        tip: out.iter().map(|o| o.0).collect(),
        tilt: out.iter().map(|o| o.1).collect(),
        static_variance_mas2,
    })
}

/// One quadrature node of the ⊥ integral: f_⊥, its weight (panel half-width × Gauss weight)
/// and W(f) 4 B_1(π|f|D)²/|f|² there.
struct PerpendicularNode {
    fp: f64,
    weight: f64,
    common: f64,
}

/// ∫_{−∞}^{∞} df_⊥ W(f) |M_2|², |M_3|² (rad² m² units of W) for f = f_par ê + f_⊥ ê_⊥, where ê
/// has direction (c, s), on the nodes of [`perpendicular_nodes`] for this f_par.
/// |M_2|² = 4 (f_x/|f|)² B_1(π|f|D)², B_1(x) = 2J_2(x)/x.
fn perpendicular_integral(fpar: f64, c: f64, s: f64, nodes: &[PerpendicularNode]) -> (f64, f64) {
    let (mut ix, mut iy) = (0.0, 0.0);
    for n in nodes {
        let (mut sx, mut sy) = (0.0, 0.0);
        for sign in [1.0, -1.0] {
            let fperp = sign * n.fp;
            // f = fpar (c, s) + fperp (−s, c)
            let fx = fpar * c - fperp * s;
            let fy = fpar * s + fperp * c;
            sx += n.common * fx * fx;
            sy += n.common * fy * fy;
        }
        ix += n.weight * sx;
        iy += n.weight * sy;
    }
    (ix, iy)
}

/// The quadrature nodes in f_⊥ ≥ 0 of the ⊥ integral at `fpar` (Gauss–Legendre panels) with
/// the direction-free factor of the integrand at each.
fn perpendicular_nodes(
    fpar: f64,
    scale: f64,
    d: f64,
    psd: &dyn Fn(f64) -> f64,
    gx: &[f64],
    gw: &[f64],
) -> Vec<PerpendicularNode> {
    let mut jb = [0.0; BESSEL_MAX_ORDER + 1];
    // Past x = πfD = X_MEAN the squared Bessel function is replaced by its mean 1/(πx) (DLMF
    // 10.17.3: J_2(x)² = (1 + sin 2x)/(πx) + O(x⁻²)): its oscillation averages out over the
    // smooth envelope, and high temporal frequencies (|f| ≥ ν/v) would otherwise need
    // thousands of panels. The PSD there is ~1e-6 of its peak.
    const X_MEAN: f64 = 80.0;
    let mut common = |fp: f64| -> f64 {
        let f2 = fpar * fpar + fp * fp;
        let f = f2.sqrt();
        let x = PI * f * d;
        let b2 = if x > X_MEAN {
            4.0 / (PI * x * x * x)
        } else {
            bessel_j_all(x, 2, &mut jb);
            let b = 2.0 * jb[2] / x;
            b * b
        };
        psd(f2) * 4.0 * b2 / f2
    };
    // Panels in f_⊥: doubling from scale/64 (resolves the peak of width ~scale at f_⊥ = 0),
    // limited to steps of 1/D (half a period of J2²) while x < X_MEAN, up to 40 × the larger of
    // f_par and 10/(πD), beyond which the |f|^{-20/3} tail is below 1e-9.
    let f_osc = X_MEAN / (PI * d);
    let f_a = if fpar < f_osc {
        (f_osc * f_osc - fpar * fpar).sqrt()
    } else {
        0.0
    };
    let f_end = 40.0 * fpar.max(10.0 / (PI * d));
    let step = 1.0 / d;
    let mut cuts = vec![0.0];
    let mut cur: f64 = 0.0;
    while cur < f_end {
        let grow = cur.max(scale / 64.0);
        let mut next = cur + grow;
        if cur < f_a {
            next = next.min(cur + step).min(f_a.max(cur + 1e-300));
        }
        cur = next.min(f_end);
        cuts.push(cur);
    }
    let mut nodes = Vec::with_capacity(gx.len() * (cuts.len() - 1));
    for w in cuts.windows(2) {
        let (a, bb) = (w[0], w[1]);
        let h = 0.5 * (bb - a);
        for (u, wu) in gx.iter().zip(gw) {
            let fp = a + h * (u + 1.0);
            nodes.push(PerpendicularNode {
                fp,
                weight: h * wu,
                common: common(fp),
            });
        }
    }
    nodes
}

/// One-sided PSD (mas²/Hz) of a damped vibration of rms `rms_mas` at `f0_hz` with damping
/// ratio `damping`, normalised numerically so that ∫_0^∞ PSD = rms² exactly:
/// for a second-order resonance driven by white noise ∫_0^∞ dν/((ν0²−ν²)² + (2ξν0ν)²) = π/(4ξν0³)
/// (closed form of the response variance of a damped oscillator).
pub fn vibration(f_hz: &[f64], f0_hz: f64, rms_mas: f64, damping: f64) -> Result<Vec<f64>> {
    positive("f0_hz", f0_hz)?;
    if !(rms_mas.is_finite() && rms_mas >= 0.0) {
        return Err(Error::invalid("rms_mas", rms_mas, "must be finite and ≥ 0"));
    }
    if !(damping.is_finite() && damping > 0.0 && damping < 1.0) {
        return Err(Error::invalid(
            "damping",
            damping,
            "damping ratio must be in (0, 1)",
        ));
    }
    let norm = 4.0 * damping * f0_hz.powi(3) / PI;
    Ok(f_hz
        .iter()
        .map(|&f| {
            let a = f0_hz * f0_hz - f * f;
            let b = 2.0 * damping * f0_hz * f;
            rms_mas * rms_mas * norm / (a * a + b * b)
        })
        .collect())
}

/// Validate a tabulated PSD: strictly increasing finite frequencies > 0, finite values ≥ 0.
pub fn check_psd(name: &str, f_hz: &[f64], psd: &[f64]) -> Result<()> {
    if f_hz.len() != psd.len() {
        return Err(Error::invalid(
            name,
            format!("{} values", psd.len()),
            format!("must match the {} frequencies", f_hz.len()),
        ));
    }
    if f_hz.len() < 2 {
        return Err(Error::invalid(
            "f_hz",
            format!("{} values", f_hz.len()),
            "a PSD needs at least 2 frequencies",
        ));
    }
    for i in 0..f_hz.len() {
        if !(f_hz[i].is_finite() && f_hz[i] >= 0.0) {
            return Err(Error::invalid(
                format!("f_hz[{i}]"),
                f_hz[i],
                "frequencies must be finite and ≥ 0 Hz",
            ));
        }
        if i > 0 && f_hz[i] <= f_hz[i - 1] {
            return Err(Error::invalid(
                format!("f_hz[{i}]"),
                f_hz[i],
                format!("frequencies must increase strictly (previous {})", f_hz[i - 1]),
            ));
        }
        if !(psd[i].is_finite() && psd[i] >= 0.0) {
            return Err(Error::invalid(
                format!("{name}[{i}]"),
                psd[i],
                "PSD values must be finite and ≥ 0",
            ));
        }
    }
    Ok(())
}

/// Trapezoid integral of a tabulated PSD.
pub fn integrate(f_hz: &[f64], psd: &[f64]) -> f64 {
    f_hz.windows(2)
        .zip(psd.windows(2))
        .map(|(f, p)| 0.5 * (f[1] - f[0]) * (p[0] + p[1]))
        .sum()
}

/// Largest time series the core generates or simulates: 2^27 samples (1 GiB of f64; 46 h at
/// 800 Hz), far beyond any loop study, so that a mistyped duration is an error, not an abort.
pub const MAX_SAMPLES: usize = 1 << 27;

/// Refuse a sample count above [`MAX_SAMPLES`] before anything is allocated.
pub fn check_samples(name: &str, n: usize, what: &str) -> Result<()> {
    if n > MAX_SAMPLES {
        return Err(Error::invalid(
            name,
            n,
            format!("{what} must be ≤ {MAX_SAMPLES} (2^27) samples"),
        ));
    }
    Ok(())
}

/// Gaussian time series with a given one-sided PSD (spectral synthesis): the spectrum is
/// sampled at ν_k = k f_s/n, each bin gets a complex Gaussian amplitude of variance
/// S(ν_k) Δν, and an inverse FFT returns n samples at `frame_rate_hz` whose variance is
/// Σ S Δν ≈ ∫_0^{f_s/2} S. With `frame_average` the PSD is first multiplied by
/// sinc²(πνT), giving the samples a frame-integrating sensor sees. The PSD is interpolated
/// linearly and is 0 outside its grid. `n` must be a power of two. Deterministic in `seed`.
pub fn timeseries(
    f_hz: &[f64],
    psd: &[f64],
    frame_rate_hz: f64,
    n: usize,
    seed: u64,
    frame_average: bool,
) -> Result<Vec<f64>> {
    check_psd("psd", f_hz, psd)?;
    positive("frame_rate_hz", frame_rate_hz)?;
    check_samples("n", n, "the number of samples")?;
    if n < 2 || !n.is_power_of_two() {
        return Err(Error::invalid(
            "n",
            n,
            "the number of samples must be a power of two ≥ 2",
        ));
    }
    let df = frame_rate_hz / n as f64;
    let mut rng = SplitMix64::new(seed);
    let mut spec = vec![Complex64::new(0.0, 0.0); n];
    for k in 1..=n / 2 {
        let nu = k as f64 * df;
        let mut s = interp_linear(f_hz, psd, nu);
        if frame_average {
            let x = PI * nu / frame_rate_hz;
            s *= (x.sin() / x).powi(2);
        }
        // one-sided variance S df split over bins +k and −k (Hermitian), except at Nyquist
        let var = s * df;
        if k == n / 2 {
            spec[k] = Complex64::new(var.sqrt() * rng.normal(), 0.0);
        } else {
            // x_m gets 2 Re(X_k e^{iθ}): Var = 4 a² = S Δν
            let a = (0.25 * var).sqrt();
            let (re, im) = (a * rng.normal(), a * rng.normal());
            spec[k] = Complex64::new(re, im);
            spec[n - k] = Complex64::new(re, -im);
        }
    }
    fft_in_place(&mut spec, true);
    Ok(spec.into_iter().map(|c| c.re).collect())
}

fn interp_linear(x: &[f64], y: &[f64], v: f64) -> f64 {
    if v < x[0] || v > x[x.len() - 1] {
        return 0.0;
    }
    let i = x.partition_point(|&a| a <= v).clamp(1, x.len() - 1);
    let t = (v - x[i - 1]) / (x[i] - x[i - 1]);
    y[i - 1] + t * (y[i] - y[i - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The turbulence PSDs of `layers` (weight, speed m/s, direction deg) at `f`, r0 = 0.15 m,
    /// L0 = 25 m, on a 39 m telescope.
    fn tilt_psds(layers: &[(f64, f64, f64)], f: &[f64]) -> TurbulenceTilt {
        let h: Vec<f64> = (0..layers.len()).map(|i| 1000.0 * i as f64).collect();
        let col = |k: usize| -> Vec<f64> { layers.iter().map(|l| [l.0, l.1, l.2][k]).collect() };
        let atm = Atmosphere::new(&h, &col(0), &col(1), &col(2), 0.15, 25.0, 0.0).unwrap();
        turbulence_tilt(&atm, &Telescope::new(39.0, 0.28).unwrap(), f).unwrap()
    }

    #[test]
    fn layers_of_one_speed_add_like_layers_apart_and_rotate_like_a_tensor() {
        // Independent truths, exact up to rounding (tolerance 1e-12 relative): (1) the PSDs are
        // linear in the layers' weights, so a profile of two layers of the same speed (their
        // quadrature nodes shared) is the weighted sum of the two single-layer profiles
        // (nothing shared); (2) the tilt tensor of a layer moving towards θ is the rotation of
        // the one towards 0: tip(θ) = cos²θ tip(0) + sin²θ tilt(0), and alike for the tilt.
        let f = [0.05, 0.7, 3.0, 21.0, 160.0];
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
        let pair = tilt_psds(&[(0.3, 8.0, 30.0), (0.7, 8.0, -75.0)], &f);
        let a = tilt_psds(&[(1.0, 8.0, 30.0)], &f);
        let b = tilt_psds(&[(1.0, 8.0, -75.0)], &f);
        let zero = tilt_psds(&[(1.0, 8.0, 0.0)], &f);
        let (c2, s2) = (30f64.to_radians().cos().powi(2), 30f64.to_radians().sin().powi(2));
        for i in 0..f.len() {
            let tip = 0.3 * a.tip[i] + 0.7 * b.tip[i];
            let tilt = 0.3 * a.tilt[i] + 0.7 * b.tilt[i];
            assert!(
                rel(pair.tip[i], tip) < 1e-12,
                "tip at {} Hz: {} vs {tip}",
                f[i],
                pair.tip[i]
            );
            assert!(
                rel(pair.tilt[i], tilt) < 1e-12,
                "tilt at {} Hz: {} vs {tilt}",
                f[i],
                pair.tilt[i]
            );
            let tip30 = c2 * zero.tip[i] + s2 * zero.tilt[i];
            let tilt30 = s2 * zero.tip[i] + c2 * zero.tilt[i];
            assert!(rel(a.tip[i], tip30) < 1e-12, "tip(30°) at {} Hz", f[i]);
            assert!(rel(a.tilt[i], tilt30) < 1e-12, "tilt(30°) at {} Hz", f[i]);
            // the check sees the direction: along the wind and across differ (> 10 %)
            assert!(
                rel(zero.tip[i], zero.tilt[i]) > 0.1,
                "{} vs {}",
                zero.tip[i],
                zero.tilt[i]
            );
        }
    }

    #[test]
    fn timeseries_variance_is_the_psd_integral() {
        // flat PSD of 2 units²/Hz up to 250 Hz → variance 500
        let f = [0.0, 250.0];
        let p = [2.0, 2.0];
        let x = timeseries(&f, &p, 500.0, 1 << 16, 7, false).unwrap();
        let var = x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64;
        assert!((var / 500.0 - 1.0).abs() < 0.02, "{var}");
    }

    #[test]
    fn timeseries_length_is_bounded_before_allocation() {
        let err = timeseries(&[0.0, 250.0], &[2.0, 2.0], 500.0, 1 << 40, 7, false)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("invalid n = 1099511627776") && err.contains("≤ 134217728"),
            "{err}"
        );
    }
}
