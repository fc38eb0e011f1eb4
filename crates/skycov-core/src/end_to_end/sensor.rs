//! The low-order sensor of the end-to-end loop: a [`TiltSensor`] takes a star's true residual
//! tip/tilt over the frame and returns its measurement. [`GaussianSensor`] adds the budget's own
//! noise model (each star's 2×2 x/y slope-noise block of [`crate::noise`] at the chosen rate,
//! through the sensor's least-squares tip/tilt, [`crate::budget::Sensor`]), drawn with its
//! Cholesky factor; the pixel-level sensor
//! ([`super::pixel_sensor::PixelTiltSensor`], issue 12 item 1) implements the same trait. The
//! loop asks for a frame's measurements of all its used stars at once
//! ([`TiltSensor::measure_frame`]).

use crate::budget::star::StarNoise;
use crate::budget::{LoopDesign, PreparedSystem};
use crate::error::{Error, Result};
use crate::math::rng::SplitMix64;

/// One frame's measurement of a star's tip/tilt.
pub trait TiltSensor {
    /// Measured tip/tilt (rad of tilt angle, x then y) of asterism star `star` whose true
    /// residual tip/tilt averaged over the frame is `true_tilt_rad`; `rng` the loop's generator
    /// (draw from it only: the run stays deterministic in its seed).
    fn measure(&mut self, star: usize, true_tilt_rad: [f64; 2], rng: &mut SplitMix64) -> [f64; 2];

    /// One frame's measurements of the used stars `stars` (asterism indices) whose true tilts are
    /// `true_tilts_rad`, in that order, into `out`. By default one [`TiltSensor::measure`] after
    /// another in star order (the Gaussian sensor's stream); a sensor whose stars are independent
    /// may measure them at once (the pixel sensor, in parallel).
    fn measure_frame(
        &mut self,
        stars: &[usize],
        true_tilts_rad: &[[f64; 2]],
        rng: &mut SplitMix64,
        out: &mut Vec<[f64; 2]>,
    ) {
        out.clear();
        for (&i, &t) in stars.iter().zip(true_tilts_rad) {
            out.push(self.measure(i, t, rng));
        }
    }
}

/// Unbiased measurement plus Gaussian noise of a given 2×2 covariance per star.
#[derive(Clone, Debug)]
pub struct GaussianSensor {
    /// Cholesky factor (l11, l21, l22) per star.
    chol: Vec<[f64; 3]>,
}

impl GaussianSensor {
    /// From each star's noise covariance [xx, xy, yx, yy] (rad²); zero is allowed (no noise).
    pub fn new(covariances_rad2: &[[f64; 4]]) -> Result<Self> {
        let mut chol = Vec::with_capacity(covariances_rad2.len());
        for (i, c) in covariances_rad2.iter().enumerate() {
            let l11 = c[0].max(0.0).sqrt();
            let l21 = if l11 > 0.0 { c[2] / l11 } else { 0.0 };
            let d = c[3] - l21 * l21;
            if !(c.iter().all(|v| v.is_finite()) && c[0] >= 0.0 && d >= -1e-12 * c[3].abs()) {
                return Err(Error::invalid(
                    format!("noise covariance of star {i}"),
                    format!("{c:?}"),
                    "a finite symmetric positive semi-definite 2×2 matrix",
                ));
            }
            chol.push([l11, l21, d.max(0.0).sqrt()]);
        }
        Ok(GaussianSensor { chol })
    }

    /// The budget's noise of every star of the asterism at the design's rate: its tip/tilt
    /// estimate's 2×2 noise block from the star's x/y slope-noise block (the radial/tangential
    /// response rotated by its position angle, budget/star.rs) through the sensor's
    /// least-squares estimate ([`crate::budget::TiltExtraction::tilt_noise`], the budget's own
    /// formula: m² of Noll coefficient), in rad² of tilt angle ((4/D)² per m²). For an
    /// isotropic star it is slope_var × the isotropic shape.
    pub fn from_design(sys: &PreparedSystem, design: &LoopDesign) -> Result<Self> {
        let k2 = (4.0 / sys.diameter_m).powi(2);
        let cov: Vec<[f64; 4]> = design
            .slope_block
            .iter()
            .map(|b| sys.tilt.tilt_noise(&StarNoise::from_block(b)).map(|v| v * k2))
            .collect();
        Self::new(&cov)
    }
}

impl TiltSensor for GaussianSensor {
    fn measure(&mut self, star: usize, t: [f64; 2], rng: &mut SplitMix64) -> [f64; 2] {
        let [l11, l21, l22] = self.chol[star];
        let (g1, g2) = (rng.normal(), rng.normal());
        [t[0] + l11 * g1, t[1] + l21 * g1 + l22 * g2]
    }
}
