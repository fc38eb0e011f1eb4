//! The detector of the low-order sensor: photo-electrons per pixel from the image, with sky and
//! dark background, photon (Poisson) noise, the excess noise of an electron-multiplying gain
//! stage, read noise, and an optional threshold.
//!
//! Per pixel with mean μ = N_ph·f + b (f the image's fraction, b sky + dark e⁻ per pixel per
//! frame): k ~ Poisson(μ); the excess-noise factor `excess_var` = F² is a VARIANCE multiplier of
//! the photon + background terms (2 for an EMCCD at high gain, Hollenhorst 1990 / Basden et al.
//! 2003 MNRAS 345, 985; TIPTOP's "ExcessNoiseFactor" 1.3 is this multiplier). It is modelled
//! as a scaling of the Poisson fluctuation, k' = μ + F (k − μ): exact mean and variance F²μ
//! (not the EM register's Gamma law; the two agree in the first two moments, which is all a
//! centroid variance sees to leading order). Then the read noise, Gaussian N(0, σ_ron²), and the
//! background estimate b is subtracted; with a threshold t > 0 the pixels below t·σ_b,
//! σ_b = √(σ_ron² + F² b), are set to 0.

use super::detector_poisson as poisson;
use crate::error::{Error, Result};
use crate::math::rng::SplitMix64;

/// Detector noise per pixel and frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorNoise {
    /// Sky + dark e⁻ per pixel per frame.
    pub background_e: f64,
    /// Read noise, e⁻ rms per pixel per frame.
    pub read_noise_e: f64,
    /// Excess-noise variance multiplier F² (≥ 1; 1 for a CCD/CMOS).
    pub excess_var: f64,
    /// Threshold in units of the background noise σ_b (0: none).
    pub threshold: f64,
}

fn nonneg(name: &str, v: f64, what: &str) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(name, v, format!("{what} must be finite and ≥ 0")))
    }
}

impl DetectorNoise {
    pub fn check(&self) -> Result<()> {
        nonneg(
            "background_e",
            self.background_e,
            "the background per pixel per frame",
        )?;
        nonneg("read_noise_e", self.read_noise_e, "the read noise")?;
        nonneg(
            "threshold",
            self.threshold,
            "the threshold (units of the background σ)",
        )?;
        if !(self.excess_var.is_finite() && (1.0..=16.0).contains(&self.excess_var)) {
            return Err(Error::invalid(
                "excess_variance",
                self.excess_var,
                "the excess-noise factor is the variance multiplier F² in [1, 16] (1: CCD/CMOS, 2: EMCCD at high gain)",
            ));
        }
        Ok(())
    }

    /// A noiseless detector (the RTC's calibration).
    pub fn none() -> Self {
        DetectorNoise {
            background_e: 0.0,
            read_noise_e: 0.0,
            excess_var: 1.0,
            threshold: 0.0,
        }
    }

    /// Background-subtracted (and thresholded) pixel values, e⁻, from an image of photon
    /// fractions `image` at `photons` per sub-aperture.
    pub fn detect(&self, image: &[f64], photons: f64, rng: &mut SplitMix64, out: &mut Vec<f64>) {
        out.clear();
        let f = self.excess_var.sqrt();
        let sigma_b = (self.read_noise_e * self.read_noise_e + self.excess_var * self.background_e).sqrt();
        let cut = self.threshold * sigma_b;
        for &v in image {
            let mu = photons * v + self.background_e;
            let k = poisson::sample(mu, rng) as f64;
            let mut e = mu + f * (k - mu);
            if self.read_noise_e > 0.0 {
                e += self.read_noise_e * rng.normal();
            }
            let mut s = e - self.background_e;
            if self.threshold > 0.0 && s < cut {
                s = 0.0;
            }
            out.push(s);
        }
    }
}
