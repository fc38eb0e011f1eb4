//! The low-order sensor and its measurement model: how one star's slopes enter the estimator
//! [seed §4.3]. With tip/tilt (or more modes) resolved by the sensor (D_u of full column rank)
//! the star's least-squares modal estimate is a sufficient statistic with noise
//! σ² (D/2)² (D_uᵀD_u)⁻¹; otherwise the slopes s = (2/D) D_u a + η enter directly.

use crate::error::{Error, Result};
use crate::noise::Detector;
use crate::tomography::cholesky::spd_inverse;
use crate::tomography::least_squares_tilt;

/// Relative pivot below which D_uᵀD_u counts as singular (squared pivot vs largest diagonal).
const PIVOT_TOL: f64 = 1e-10;

/// Low-order sensor of the system.
#[derive(Clone, Debug)]
pub struct Sensor {
    pub detector: Detector,
    /// Number of valid sub-apertures (the flux is shared equally between them).
    pub n_valid: usize,
    /// Background photo-electrons per pixel per second (sky + dark).
    pub background_e_per_s: f64,
    /// Minimum SNR per sub-aperture for a star to be used, at every frame rate...
    pub snr_min: f64,
    /// ... unless given per frame rate (one per candidate rate, in the tables' order; empty:
    /// `snr_min` at every rate). Checked by [`Sensor::check_thresholds`].
    pub snr_min_per_rate: Vec<f64>,
    /// How a star's measurement enters the estimator ([`Sensor::new`]).
    pub model: MeasurementModel,
}

/// Per-star measurement model, per unit slope-noise variance σ² (rad²).
#[derive(Clone, Debug)]
pub enum MeasurementModel {
    /// D_u has full column rank: the star's least-squares modal estimate is a sufficient
    /// statistic, with noise σ² (D/2)² (D_uᵀD_u)⁻¹ (`shape`, n_modes × n_modes).
    Modal { shape: Vec<f64> },
    /// Otherwise (e.g. a 1×1 sensor and coma): the slopes themselves, s = (2/D) D_u a + η,
    /// noise σ² I; `h` is (2/D) D_u (n_slopes × n_modes).
    Slopes { h: Vec<f64>, n_slopes: usize },
}

impl Sensor {
    /// Sensor from its dimensionless Zernike-to-slope matrix `d_u` ((2 n_valid) × n_modes,
    /// rows x-slopes then y-slopes, modes starting with tip and tilt) for a telescope of
    /// diameter `diameter_m`.
    pub fn new(
        detector: Detector,
        d_u: &[f64],
        n_modes: usize,
        diameter_m: f64,
        background_e_per_s: f64,
        snr_min: f64,
        snr_min_per_rate: Vec<f64>,
    ) -> Result<(Self, TiltExtraction)> {
        if n_modes < 2 || d_u.is_empty() || d_u.len() % n_modes != 0 || (d_u.len() / n_modes) % 2 != 0 {
            return Err(Error::invalid(
                "slope_matrix",
                format!("{} values for {n_modes} modes", d_u.len()),
                "(2 n_valid) × n_modes, n_modes ≥ 2 (tip, tilt first)",
            ));
        }
        let ns = d_u.len() / n_modes;
        let n_valid = ns / 2;
        let k = 0.5 * diameter_m;
        let model = match spd_inverse(&gram(d_u, n_modes), n_modes, PIVOT_TOL) {
            Some(inv) => MeasurementModel::Modal {
                shape: inv.iter().map(|v| v * k * k).collect(),
            },
            None => MeasurementModel::Slopes {
                h: d_u.iter().map(|v| v / k).collect(),
                n_slopes: ns,
            },
        };
        // tip/tilt of a star's own measurement (GLAO average, virtual DM): with the modal
        // model the estimate's first two modes; otherwise the least-squares tilt of the slopes
        // (also the check that the sensor sees tip and tilt)
        let (lsq_extract, lsq_shape) = least_squares_tilt(d_u, n_modes, diameter_m)?;
        let extraction = match &model {
            MeasurementModel::Modal { shape } => {
                let mut e = vec![0.0; 2 * n_modes];
                e[0] = 1.0;
                e[n_modes + 1] = 1.0;
                TiltExtraction {
                    extract: e,
                    tilt_shape: [shape[0], shape[1], shape[n_modes], shape[n_modes + 1]],
                }
            }
            MeasurementModel::Slopes { .. } => TiltExtraction {
                extract: lsq_extract,
                tilt_shape: lsq_shape,
            },
        };
        Ok((
            Sensor {
                detector,
                n_valid,
                background_e_per_s,
                snr_min,
                snr_min_per_rate,
                model,
            },
            extraction,
        ))
    }

    /// The SNR threshold at frame-rate index `ri`.
    #[inline]
    pub fn snr_threshold(&self, ri: usize) -> f64 {
        self.snr_min_per_rate.get(ri).copied().unwrap_or(self.snr_min)
    }

    /// Whether a star measured at `snr` per sub-aperture at frame-rate index `ri` is used
    /// (SNR ≥ that rate's threshold, and a star without signal never is).
    #[inline]
    pub fn usable(&self, snr: f64, ri: usize) -> bool {
        snr >= self.snr_threshold(ri) && snr > 0.0
    }

    /// The thresholds against `n_rates` candidate frame rates: finite and ≥ 0 (0: any star
    /// with signal), and one per rate when given per rate.
    pub fn check_thresholds(&self, n_rates: usize) -> Result<()> {
        if !(self.snr_min.is_finite() && self.snr_min >= 0.0) {
            return Err(Error::invalid("snr_min", self.snr_min, "must be finite and ≥ 0"));
        }
        let t = &self.snr_min_per_rate;
        if !t.is_empty() && t.len() != n_rates {
            return Err(Error::invalid(
                "snr_min_per_rate",
                format!("{} thresholds", t.len()),
                format!("one per candidate frame rate ({n_rates}), or none (snr_min at every rate)"),
            ));
        }
        if let Some((i, v)) = t.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v >= 0.0)) {
            return Err(Error::invalid(
                format!("snr_min_per_rate[{i}]"),
                v,
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }

    /// Rows of one star's measurement.
    pub(super) fn rows(&self, n_modes: usize) -> usize {
        match &self.model {
            MeasurementModel::Modal { .. } => n_modes,
            MeasurementModel::Slopes { n_slopes, .. } => *n_slopes,
        }
    }

    /// Axis (0: x, 1: y, 2: neither) of measurement row `r` of a star, for the per-axis
    /// loop-filtered noise.
    pub(super) fn axis_of(&self, r: usize) -> usize {
        match &self.model {
            MeasurementModel::Modal { .. } => r.min(2),
            MeasurementModel::Slopes { n_slopes, .. } => usize::from(r >= n_slopes / 2),
        }
    }
}

/// The operator taking a star's measurement to its tip/tilt estimate (2 × rows) and that
/// estimate's noise covariance per unit σ².
#[derive(Clone, Debug)]
pub struct TiltExtraction {
    pub extract: Vec<f64>,
    pub tilt_shape: [f64; 4],
}

/// Normal matrix D_uᵀ D_u of `d_u` (rows × n_modes, row-major).
fn gram(d_u: &[f64], n_modes: usize) -> Vec<f64> {
    let ns = d_u.len() / n_modes;
    let mut g = vec![0.0; n_modes * n_modes];
    for i in 0..n_modes {
        for j in 0..n_modes {
            g[i * n_modes + j] = (0..ns).map(|r| d_u[r * n_modes + i] * d_u[r * n_modes + j]).sum();
        }
    }
    g
}
