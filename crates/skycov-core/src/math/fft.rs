//! Discrete Fourier transforms, by the `rustfft` crate (any length; the spectral synthesis of
//! time series uses powers of two).

pub use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;

/// In-place DFT X_k = Σ_m x_m e^{∓2πi km/N}: `inverse` uses e^{+2πi km/N}; no 1/N scaling in
/// either direction.
pub fn fft_in_place(a: &mut [Complex64], inverse: bool) {
    let mut planner = FftPlanner::new();
    let fft = if inverse {
        planner.plan_fft_inverse(a.len())
    } else {
        planner.plan_fft_forward(a.len())
    };
    fft.process(a);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Against the direct sum, forward and inverse, for a power of two and a prime length.
    #[test]
    fn fft_matches_direct_dft() {
        for n in [16usize, 13] {
            let x: Vec<Complex64> = (0..n)
                .map(|k| Complex64::new((k as f64 * 0.7).sin(), (k as f64 * 0.3).cos()))
                .collect();
            for (inverse, sign) in [(false, -1.0), (true, 1.0)] {
                let mut y = x.clone();
                fft_in_place(&mut y, inverse);
                for (k, yk) in y.iter().enumerate() {
                    let (mut re, mut im) = (0.0, 0.0);
                    for (m, xm) in x.iter().enumerate() {
                        let a = sign * 2.0 * PI * (k * m) as f64 / n as f64;
                        re += xm.re * a.cos() - xm.im * a.sin();
                        im += xm.re * a.sin() + xm.im * a.cos();
                    }
                    assert!((yk.re - re).abs() < 1e-12 && (yk.im - im).abs() < 1e-12);
                }
            }
        }
    }
}
