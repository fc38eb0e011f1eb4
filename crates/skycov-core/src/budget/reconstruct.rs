//! The reconstructor step of the budget: MMSE from the problem, or the GLAO average / virtual
//! DM from each used star's own tip/tilt estimate, and its error terms. The MMSE's prior holds
//! the disturbances common to every star ([`super::common_mode`]); the GLAO average and the
//! virtual DM pass a common tilt with gain 1 already (an average of unbiased tilts; a fit that
//! the ground layer's tilt alone makes exact).

use super::sensor::MeasurementModel;
use super::star::{Star, StarNoise};
use super::PreparedSystem;
use crate::error::Result;
use crate::tomography::{tilt_reconstructor, Problem, Reconstructor, StarTilt, Workspace};

impl PreparedSystem {
    /// Reconstructor of the configured kind into `r`, with `p`'s projection left in `ws` (for
    /// [`Problem::terms_with_projection`], [`Problem::terms_against`]; its noise terms:
    /// [`Problem::noise_terms`]). `slope[i]` is star i's slope noise (for the tip/tilt noise of
    /// the GLAO and virtual-DM weights: its 2×2 x/y block through the sensor's tilt extraction).
    /// `signal_projected`: `ws` holds the projection H Σ_xx Hᵀ of these used stars already
    /// ([`Problem::mmse_with_common_mode_reusing`]).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn reconstruct(
        &self,
        p: &Problem,
        used: &[usize],
        stars: &[Star],
        science: (f64, f64),
        ws: &mut Workspace,
        r: &mut Vec<f64>,
        slope: &[StarNoise],
        signal_projected: bool,
    ) -> Result<()> {
        match self.reconstructor {
            Reconstructor::Mmse => {
                // the prior holds the telescope's common-mode shake (budget::common_mode)
                p.mmse_with_common_mode_reusing(
                    ws,
                    &self.common.prior(self.mas2_per_m2()),
                    signal_projected,
                )?;
                r.clear();
                r.extend_from_slice(&ws.r[..2 * p.nm]);
                Ok(())
            }
            kind => {
                // loop-filtered runs scale the noise: read the scale off the problem's noise
                let rows = self.tilt.extract.len() / 2;
                let tilts: Vec<StarTilt> = used
                    .iter()
                    .enumerate()
                    .map(|(a, &i)| {
                        let sn = &slope[i];
                        let d0 = p.noise[(rows * a) * p.nm + rows * a];
                        // the loop's scale of the star's first row (x: its xx element)
                        let base = match &self.sensor.model {
                            MeasurementModel::Modal { shape } => {
                                let sp = &self.sensor.split;
                                if sp.diff.is_empty() {
                                    sn.mean * shape[0]
                                } else {
                                    sn.mean * shape[0] + sn.diff * sp.diff[0] + sn.cross * sp.cross[0]
                                }
                            }
                            MeasurementModel::Slopes { .. } => sn.mean + sn.diff,
                        };
                        let scale = if base > 0.0 { d0 / base } else { 1.0 };
                        let tn = self.tilt.tilt_noise(sn);
                        StarTilt {
                            dir: (stars[i].x, stars[i].y),
                            extract: &self.tilt.extract,
                            tilt_noise: tn.map(|v| v * scale),
                        }
                    })
                    .collect();
                tilt_reconstructor(kind, &tilts, science, 0.5 * self.diameter_m, r)?;
                p.project_into(ws)
            }
        }
    }
}
