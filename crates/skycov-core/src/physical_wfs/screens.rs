//! Random residual phase screens from a 2-D wavefront PSD W (nm²·m²) on the Fourier model's
//! grid (n×n, spacing dk, zero frequency at (n/2, n/2); docs/conventions.md).
//!
//! Normalisation (spectral synthesis; e.g. Lane, Glindemann & Dainty 1992, Waves Random Media
//! 2, 209, eq. 3 — formula only): z_k = √(W_k dk²)·(g₁ + i g₂), g₁, g₂ independent N(0, 1), and
//! s(x_m) = Σ_k z_k e^{2πi k·x_m} on the spatial grid x_m = (m − n/2)·dx, dx = 1/(n·dk), by one
//! centred inverse FFT (no scaling). Its real and imaginary parts are two independent real
//! screens (W even in k), each of covariance Σ W_k cos(2πk·ρ) dk² = B(ρ): variance Σ W dk² and
//! structure function 2(B(0) − B(ρ)) (psf::structure). The screen is periodic over L = 1/dk and
//! misses frequencies below dk (negligible for a residual PSD). The unpaired Nyquist row and
//! column (k = −n/2·dk) have no mirror; the grids of the Fourier model carry no power there.

use crate::error::Result;
use crate::fourier::FrequencyGrid;
use crate::math::fft::Complex64;
use crate::math::fft2::{centred_fft2_in_place, centred_fft2_pruned};
use crate::math::rng::SplitMix64;
use crate::psf::structure::variance;
use std::ops::Range;

/// The rows × columns of the spatial grid a simulation reads (image.rs, `SubaperturePupil::
/// support`): a screen drawn on it holds the synthesis there and 0 elsewhere.
pub type Support = (Range<usize>, Range<usize>);

/// Draws screens from one PSD; holds √(W dk²) per frequency.
#[derive(Clone, Debug)]
pub struct ScreenGenerator {
    pub grid: FrequencyGrid,
    pub(crate) amplitude: Vec<f64>,
    /// Frequencies of non-zero power per grid row (each draws a pair of normals).
    nonzero_per_row: Vec<usize>,
    /// Σ W dk² (nm²): the variance of each screen.
    pub variance_nm2: f64,
}

impl ScreenGenerator {
    /// From a checked PSD (n·n finite values ≥ 0, nm²·m²).
    pub fn new(psd_nm2m2: &[f64], grid: FrequencyGrid) -> Result<Self> {
        grid.check_psd(psd_nm2m2)?;
        let dk2 = grid.dk * grid.dk;
        let amplitude: Vec<f64> = psd_nm2m2.iter().map(|w| (w * dk2).sqrt()).collect();
        Ok(ScreenGenerator {
            grid,
            nonzero_per_row: amplitude
                .chunks(grid.n)
                .map(|row| row.iter().filter(|&&a| a != 0.0).count())
                .collect(),
            amplitude,
            variance_nm2: variance(psd_nm2m2, &grid),
        })
    }

    /// The spectrum z_k = √(W_k dk²)(g₁ + i g₂) of one synthesis (module comment): one pair of
    /// normals per frequency of non-zero power, in grid order (u₁, u₂ of each in turn, as
    /// `normal_pair`), by blocks of a grid row through the vectorised Box–Muller of
    /// elementary.rs (the same numbers).
    pub(crate) fn spectrum(&self, rng: &mut SplitMix64) -> Vec<Complex64> {
        let n = self.grid.n;
        let mut z = Vec::with_capacity(self.amplitude.len());
        let (mut u1, mut u2) = (vec![0.0; n], vec![0.0; n]);
        let (mut g1, mut g2) = (vec![0.0; n], vec![0.0; n]);
        for (amps, &m) in self.amplitude.chunks(n).zip(&self.nonzero_per_row) {
            for (a, b) in u1[..m].iter_mut().zip(u2[..m].iter_mut()) {
                *a = rng.uniform();
                *b = rng.uniform();
            }
            super::elementary::box_muller(&u1[..m], &u2[..m], &mut g1[..m], &mut g2[..m]);
            if m == n {
                z.extend(
                    amps.iter()
                        .zip(g1.iter().zip(&g2))
                        .map(|(&a, (&x, &y))| Complex64::new(a * x, a * y)),
                );
            } else {
                let mut j = 0;
                z.extend(amps.iter().map(|&a| {
                    if a == 0.0 {
                        Complex64::new(0.0, 0.0)
                    } else {
                        j += 1;
                        Complex64::new(a * g1[j - 1], a * g2[j - 1])
                    }
                }));
            }
        }
        z
    }

    /// Two independent screens (nm of wavefront on the n×n spatial grid, row-major, (n/2, n/2)
    /// at x = 0): the real and imaginary parts of one synthesis.
    pub fn draw_pair(&self, rng: &mut SplitMix64) -> (Vec<f64>, Vec<f64>) {
        let mut z = self.spectrum(rng);
        centred_fft2_in_place(&mut z, self.grid.n, true);
        (z.iter().map(|v| v.re).collect(), z.iter().map(|v| v.im).collect())
    }

    /// [`ScreenGenerator::draw_pair`] (the same draws) evaluated only on `support`, 0 elsewhere:
    /// on the support the same numbers bit for bit (math/fft2.rs, the pruned transform), for
    /// ~3/4 of the transform's cost when the support is half the grid's side.
    pub fn draw_pair_on(&self, rng: &mut SplitMix64, support: &Support) -> (Vec<f64>, Vec<f64>) {
        let n = self.grid.n;
        let (rows, cols) = support;
        let mut z = self.spectrum(rng);
        let mut rect = Vec::new();
        centred_fft2_pruned(&mut z, n, true, rows.clone(), cols.clone(), &mut rect);
        let (mut re, mut im) = (vec![0.0; n * n], vec![0.0; n * n]);
        let nc = cols.len();
        for (r, i) in rows.clone().enumerate() {
            for (c, v) in rect[r * nc..(r + 1) * nc].iter().enumerate() {
                re[i * n + cols.start + c] = v.re;
                im[i * n + cols.start + c] = v.im;
            }
        }
        (re, im)
    }

    /// Cov(s(x_m), L[s]) (nm² × the weights' units) on the spatial grid, for the linear
    /// functional L[s] = Σ_j c_j s(x_j) of the weights `c` (n×n, row-major): exact for either
    /// screen of [`ScreenGenerator::draw_pair`]. Each is s(x) = Σ_k a_k Re/Im[(g₁ + i g₂)
    /// e^{2πi k·x}], so Cov(s(x), s(y)) = Σ_k a_k² cos(2πk·(x − y)) and
    /// Cov(s(x), L) = Re Σ_k a_k² ĉ_k e^{2πi k·x}, ĉ_k = Σ_j c_j e^{−2πi k·x_j}: one centred
    /// forward and one inverse FFT (no evenness of W needed). With c the unit sample at x = 0
    /// it is the covariance B(x) of the module comment.
    pub fn covariance_with(&self, weights: &[f64]) -> Vec<f64> {
        let n = self.grid.n;
        let mut z: Vec<Complex64> = weights.iter().map(|&c| Complex64::new(c, 0.0)).collect();
        centred_fft2_in_place(&mut z, n, false);
        for (v, a) in z.iter_mut().zip(&self.amplitude) {
            *v *= a * a;
        }
        centred_fft2_in_place(&mut z, n, true);
        z.iter().map(|v| v.re).collect()
    }
}
