//! Von Kármán phase screens by FFT (spectral synthesis, McGlamery 1976; Lane, Glindemann &
//! Dainty 1992) on a periodic screen much larger than L0, so that no subharmonics are needed:
//! the outer scale flattens the spectrum below 1/L0, and the screen side (≥ 8 L0, [`side_for`])
//! leaves out only frequencies below 1/(8 L0), where the Z-tilt filter (∝ f² at low f) times the
//! flat spectrum carries a negligible share (the test pins the tilt variance within MC error).
//!
//! Screen: φ(x) = Re Σ_q c_q e^{2πi q·x/n}, c_q = √(W(f_q)) Δf (g₁ + i g₂), g standard normals,
//! Δf = 1/(n δ), q ≠ 0; E|c_q|² = 2 W Δf², the real part takes half: Var φ = Σ_q W(f_q) Δf²
//! (the discrete ∫ W d²f). W is the von Kármán OPD spectrum of one layer,
//! w_l · W_φ(f) (λ_ref/2π)² [`crate::atmosphere::Atmosphere::phase_psd`], so screens are in
//! metres of optical path.
//!
//! What the loop needs of a screen is the Noll tip/tilt coefficient of the pupil footprint at
//! any position: the correlation A_j(p) = Σ_r φ(p + r) w_j(r) with the pupil weights
//! w_j = Z_j / Σ_pupil Z_j² (the least-squares coefficient on the pixel grid; Z₂ = 2ρ cos θ,
//! Z₃ = 2ρ sin θ [Noll 1976]), computed for every p at once by one FFT:
//! A_j = Re Σ_q c_q conj(Ŵ_jq) e^{2πi q·p/n} (Ŵ the forward DFT of w_j). The footprint's
//! coefficient at a sub-pixel position is then read by bilinear interpolation of A_j, which is
//! smooth on the scale of the pupil (D/δ pixels): the interpolation error is second order,
//! ~ (π δ/D)²/8 of the signal at the pupil's own scale.

use crate::atmosphere::{Atmosphere, LAMBDA_REF_M};
use crate::error::{Error, Result};
use crate::math::fft::Complex64;
use crate::math::fft2::fft2_in_place;
use crate::math::rng::SplitMix64;
use std::f64::consts::PI;

/// Largest screen side (pixels).
pub const MAX_SIDE: usize = 2048;
/// Smallest screen side in outer scales (see the module comment).
pub const MIN_L0_PER_SIDE: f64 = 8.0;

/// Screen side (a power of two, pixels of `dx_m`) covering `extent_m` and ≥ 8 L0 (L0 infinite:
/// the extent only — a Kolmogorov screen then misses its largest scales), at least four pupils
/// of `pupil_px`; `Err` above [`MAX_SIDE`] naming `what`.
pub fn side_for(extent_m: f64, l0_m: f64, dx_m: f64, pupil_px: usize, what: &str) -> Result<usize> {
    let l0 = if l0_m.is_finite() {
        MIN_L0_PER_SIDE * l0_m
    } else {
        0.0
    };
    let need = (extent_m.max(l0) / dx_m).ceil().max(4.0 * pupil_px as f64);
    if !(need.is_finite() && need <= MAX_SIDE as f64) {
        return Err(Error::invalid(
            what,
            format!("{extent_m:.0} m of screen ({need:.0} pixels of {dx_m:.3} m)"),
            format!("the screen side is bounded by {MAX_SIDE} pixels: shorten the run or coarsen the pupil sampling"),
        ));
    }
    Ok((need as usize).next_power_of_two())
}

/// Fourier coefficients c_q of one layer's OPD screen (module comment), row-major n×n,
/// frequency index q = i for i < n/2, i − n above.
fn spectrum(n: usize, dx_m: f64, atm: &Atmosphere, weight: f64, rng: &mut SplitMix64) -> Vec<Complex64> {
    let df = 1.0 / (n as f64 * dx_m);
    let opd2 = (LAMBDA_REF_M / (2.0 * PI)).powi(2) * weight;
    let freq = |i: usize| if i < n / 2 { i as f64 } else { i as f64 - n as f64 } * df;
    let mut c = vec![Complex64::new(0.0, 0.0); n * n];
    for i in 0..n {
        let fy = freq(i);
        for j in 0..n {
            let fx = freq(j);
            let (g1, g2) = (rng.normal(), rng.normal());
            if i == 0 && j == 0 {
                continue; // piston
            }
            let a = (atm.phase_psd_sq(fx * fx + fy * fy) * opd2).sqrt() * df;
            c[i * n + j] = Complex64::new(a * g1, a * g2);
        }
    }
    c
}

/// One layer's OPD screen (m), n×n row-major, pixel `dx_m`, turbulence weight `weight` of
/// `atm` (the statistics tests; the loop uses [`ModeMaps`]).
pub fn screen(n: usize, dx_m: f64, atm: &Atmosphere, weight: f64, seed: u64) -> Result<Vec<f64>> {
    check_grid(n, dx_m)?;
    let mut c = spectrum(n, dx_m, atm, weight, &mut SplitMix64::new(seed));
    fft2_in_place(&mut c, n, true);
    Ok(c.into_iter().map(|z| z.re).collect())
}

fn check_grid(n: usize, dx_m: f64) -> Result<()> {
    if !(4..=MAX_SIDE).contains(&n) || !n.is_power_of_two() {
        return Err(Error::invalid(
            "screen side",
            n,
            format!("a power of two in [4, {MAX_SIDE}]"),
        ));
    }
    crate::error::positive("screen pixel (m)", dx_m)?;
    Ok(())
}

/// Pupil weights w_j = Z_j / Σ Z_j² (j = tip, tilt) of a disc of `pupil_px` pixels across,
/// placed at offsets 0 … pupil_px − 1 of an n×n grid (row-major); the pixel centres sit at
/// ((i + ½) − pupil_px/2) δ from the disc centre.
fn pupil_weights(n: usize, pupil_px: usize) -> [Vec<f64>; 2] {
    let m = pupil_px;
    let half = 0.5 * m as f64;
    let mut w = [vec![0.0; n * n], vec![0.0; n * n]];
    let mut norm = [0.0; 2];
    for i in 0..m {
        let y = (i as f64 + 0.5 - half) / half;
        for j in 0..m {
            let x = (j as f64 + 0.5 - half) / half;
            if x * x + y * y <= 1.0 {
                let z = [2.0 * x, 2.0 * y];
                for k in 0..2 {
                    w[k][i * n + j] = z[k];
                    norm[k] += z[k] * z[k];
                }
            }
        }
    }
    for k in 0..2 {
        w[k].iter_mut().for_each(|v| *v /= norm[k]);
    }
    w
}

/// The Noll tip and tilt coefficients (m) of the pupil footprint at every pixel of one
/// periodic layer screen (module comment), stored as f32 (7 digits; halves the memory of a
/// 35-layer profile).
#[derive(Clone, Debug)]
pub struct ModeMaps {
    pub n: usize,
    pub dx_m: f64,
    pub maps: [Vec<f32>; 2],
}

impl ModeMaps {
    /// Maps of one layer (weight `weight` of `atm`) on an n×n screen of pixel `dx_m` for a
    /// pupil of `pupil_px` pixels across; deterministic in `seed`.
    pub fn new(
        n: usize,
        dx_m: f64,
        pupil_px: usize,
        atm: &Atmosphere,
        weight: f64,
        seed: u64,
    ) -> Result<Self> {
        check_grid(n, dx_m)?;
        if pupil_px < 2 || 2 * pupil_px > n {
            return Err(Error::invalid(
                "pupil pixels",
                pupil_px,
                format!("between 2 and half the screen side ({n})"),
            ));
        }
        let c = spectrum(n, dx_m, atm, weight, &mut SplitMix64::new(seed));
        let w = pupil_weights(n, pupil_px);
        let mut maps: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
        for k in 0..2 {
            let mut wk: Vec<Complex64> = w[k].iter().map(|&v| Complex64::new(v, 0.0)).collect();
            fft2_in_place(&mut wk, n, false);
            for (a, b) in wk.iter_mut().zip(&c) {
                *a = b * a.conj();
            }
            fft2_in_place(&mut wk, n, true);
            maps[k] = wk.iter().map(|z| z.re as f32).collect();
        }
        Ok(ModeMaps { n, dx_m, maps })
    }

    /// Tip and tilt (m) of the footprint at (x, y) metres (bilinear, periodic).
    #[inline]
    pub fn at(&self, x_m: f64, y_m: f64) -> [f64; 2] {
        let n = self.n;
        let (u, v) = (x_m / self.dx_m, y_m / self.dx_m);
        let (fu, fv) = (u.floor(), v.floor());
        let (tu, tv) = (u - fu, v - fv);
        let j0 = (fu as i64).rem_euclid(n as i64) as usize;
        let i0 = (fv as i64).rem_euclid(n as i64) as usize;
        let (j1, i1) = ((j0 + 1) % n, (i0 + 1) % n);
        let mut out = [0.0; 2];
        for (o, m) in out.iter_mut().zip(&self.maps) {
            let g = |i: usize, j: usize| m[i * n + j] as f64;
            *o = (1.0 - tv) * ((1.0 - tu) * g(i0, j0) + tu * g(i0, j1))
                + tv * ((1.0 - tu) * g(i1, j0) + tu * g(i1, j1));
        }
        out
    }

    /// Bytes a map pair of side n holds.
    pub fn bytes(n: usize) -> usize {
        2 * n * n * std::mem::size_of::<f32>()
    }
}
