//! The low-order sensor and its measurement model: how one star's slopes enter the estimator
//! [seed §4.3]. With tip/tilt (or more modes) resolved by the sensor (D_u of full column rank)
//! the star's least-squares modal estimate is a sufficient statistic with noise
//! σ² (D/2)² (D_uᵀD_u)⁻¹; otherwise the slopes s = (2/D) D_u a + η enter directly.
//!
//! An anisotropic star (slope noise Σ = [σ_xx, σ_xy; σ_xy, σ_yy] in every sub-aperture,
//! budget/star.rs) has slope covariance Σ ⊗ I (rows x-slopes then y-slopes), so an estimate
//! E s of its slopes has noise E (Σ ⊗ I) Eᵀ = m E Eᵀ + d (E_x E_xᵀ − E_y E_yᵀ) + σ_xy (E_x E_yᵀ +
//! E_y E_xᵀ) with m = (σ_xx + σ_yy)/2, d = (σ_xx − σ_yy)/2 and E_x, E_y its x- and y-slope
//! columns: the isotropic shape plus two fixed [`NoiseSplit`] matrices.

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
    /// The modal estimate's anisotropic noise parts (n_modes × n_modes; empty for the slopes
    /// model, whose noise is the slopes' own Σ ⊗ I).
    pub split: NoiseSplit,
}

/// The anisotropic parts of an estimate's noise per unit (σ_xx − σ_yy)/2 (`diff`) and per unit
/// σ_xy (`cross`) (module comment).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NoiseSplit {
    pub diff: Vec<f64>,
    pub cross: Vec<f64>,
}

impl NoiseSplit {
    /// For the estimate E s (`e`: n_out × n_slopes, row-major, x-slopes then y-slopes).
    fn of(e: &[f64], n_out: usize) -> Self {
        let ns = e.len() / n_out;
        let h = ns / 2;
        let mut diff = vec![0.0; n_out * n_out];
        let mut cross = vec![0.0; n_out * n_out];
        for i in 0..n_out {
            let (ex_i, ey_i) = e[i * ns..(i + 1) * ns].split_at(h);
            for j in 0..n_out {
                let (ex_j, ey_j) = e[j * ns..(j + 1) * ns].split_at(h);
                let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
                diff[i * n_out + j] = dot(ex_i, ex_j) - dot(ey_i, ey_j);
                cross[i * n_out + j] = dot(ex_i, ey_j) + dot(ey_i, ex_j);
            }
        }
        NoiseSplit { diff, cross }
    }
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
        let (model, split) = match spd_inverse(&gram(d_u, n_modes), n_modes, PIVOT_TOL) {
            Some(inv) => {
                // the modal estimate E s, E = (D/2) (D_uᵀD_u)⁻¹ D_uᵀ
                let mut e = vec![0.0; n_modes * ns];
                for i in 0..n_modes {
                    for r in 0..ns {
                        e[i * ns + r] = k
                            * (0..n_modes)
                                .map(|j| inv[i * n_modes + j] * d_u[r * n_modes + j])
                                .sum::<f64>();
                    }
                }
                (
                    MeasurementModel::Modal {
                        shape: inv.iter().map(|v| v * k * k).collect(),
                    },
                    NoiseSplit::of(&e, n_modes),
                )
            }
            None => (
                MeasurementModel::Slopes {
                    h: d_u.iter().map(|v| v / k).collect(),
                    n_slopes: ns,
                },
                NoiseSplit::default(),
            ),
        };
        // tip/tilt of a star's own measurement (GLAO average, virtual DM): with the modal
        // model the estimate's first two modes; otherwise the least-squares tilt of the slopes
        // (also the check that the sensor sees tip and tilt)
        let (lsq_extract, lsq_shape) = least_squares_tilt(d_u, n_modes, diameter_m)?;
        let tt = |m: &[f64]| tip_tilt_block(m, n_modes);
        let extraction = match &model {
            MeasurementModel::Modal { shape } => {
                let mut e = vec![0.0; 2 * n_modes];
                e[0] = 1.0;
                e[n_modes + 1] = 1.0;
                TiltExtraction {
                    extract: e,
                    tilt_shape: tt(shape),
                    tilt_split: [tt(&split.diff), tt(&split.cross)],
                }
            }
            MeasurementModel::Slopes { .. } => {
                let s = NoiseSplit::of(&lsq_extract, 2);
                TiltExtraction {
                    extract: lsq_extract,
                    tilt_shape: lsq_shape,
                    // NoiseSplit::of(_, 2) is 2 × 2: its block is the whole matrix
                    tilt_split: [tip_tilt_block(&s.diff, 2), tip_tilt_block(&s.cross, 2)],
                }
            }
        };
        Ok((
            Sensor {
                detector,
                n_valid,
                background_e_per_s,
                snr_min,
                snr_min_per_rate,
                model,
                split,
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
/// estimate's noise covariance per unit σ² (the isotropic shape) and per unit of the
/// anisotropic parts ([`NoiseSplit`]: diff, cross).
#[derive(Clone, Debug)]
pub struct TiltExtraction {
    pub extract: Vec<f64>,
    pub tilt_shape: [f64; 4],
    pub tilt_split: [[f64; 4]; 2],
}

impl TiltExtraction {
    /// The tip/tilt noise (2 × 2, row-major) of a star with slope noise `n`; exactly m ×
    /// `tilt_shape` when the star is isotropic.
    #[inline]
    pub fn tilt_noise(&self, n: &super::star::StarNoise) -> [f64; 4] {
        let [d, c] = &self.tilt_split;
        let mut out = self.tilt_shape.map(|v| n.mean * v);
        if n.diff != 0.0 || n.cross != 0.0 {
            for k in 0..4 {
                out[k] += n.diff * d[k] + n.cross * c[k];
            }
        }
        out
    }
}

/// The tip/tilt block (row-major 2 × 2) of a matrix over `n` modes starting with tip, tilt
/// (n × n, row-major).
fn tip_tilt_block(m: &[f64], n: usize) -> [f64; 4] {
    [m[0], m[1], m[n], m[n + 1]]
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
