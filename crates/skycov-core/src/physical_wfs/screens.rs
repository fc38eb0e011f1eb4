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
use crate::math::fft2::centred_fft2_in_place;
use crate::math::rng::SplitMix64;
use crate::psf::structure::variance;

/// Draws screens from one PSD; holds √(W dk²) per frequency.
#[derive(Clone, Debug)]
pub struct ScreenGenerator {
    pub grid: FrequencyGrid,
    amplitude: Vec<f64>,
    /// Σ W dk² (nm²): the variance of each screen.
    pub variance_nm2: f64,
}

impl ScreenGenerator {
    /// From a checked PSD (n·n finite values ≥ 0, nm²·m²).
    pub fn new(psd_nm2m2: &[f64], grid: FrequencyGrid) -> Result<Self> {
        grid.check_psd(psd_nm2m2)?;
        let dk2 = grid.dk * grid.dk;
        Ok(ScreenGenerator {
            grid,
            amplitude: psd_nm2m2.iter().map(|w| (w * dk2).sqrt()).collect(),
            variance_nm2: variance(psd_nm2m2, &grid),
        })
    }

    /// Two independent screens (nm of wavefront on the n×n spatial grid, row-major, (n/2, n/2)
    /// at x = 0): the real and imaginary parts of one synthesis.
    pub fn draw_pair(&self, rng: &mut SplitMix64) -> (Vec<f64>, Vec<f64>) {
        let n = self.grid.n;
        let mut z: Vec<Complex64> = self
            .amplitude
            .iter()
            .map(|&a| {
                if a == 0.0 {
                    Complex64::new(0.0, 0.0)
                } else {
                    let (g1, g2) = super::normal_pair(rng);
                    Complex64::new(a * g1, a * g2)
                }
            })
            .collect();
        centred_fft2_in_place(&mut z, n, true);
        (z.iter().map(|v| v.re).collect(), z.iter().map(|v| v.im).collect())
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
