//! Closed-loop tip/tilt jitter budget of one asterism [seed §4.3, §5; Meimon et al. 2010]:
//! σ²(β) = σ²_tomography + σ²_noise + σ²_temporal (+ wind shake, vibrations) per axis, with the
//! frame rate chosen per asterism among the candidates and the controller tuned for the
//! asterism's noise level through prepared [`crate::control::ControllerTable`]s (one per
//! axis: tip and tilt see different disturbances).
//!
//! Per candidate frame rate:
//! 1. per star: photo-electrons per sub-aperture per frame, slope noise and SNR
//!    ([`crate::noise`]); stars below the SNR threshold are not used at that rate;
//! 2. each used star's tip/tilt estimate (least squares over its valid sub-apertures) has the
//!    noise covariance σ²_η (D/2)² (D_uᵀD_u)⁻¹ (m² of Zernike coefficient; D_u the
//!    dimensionless Zernike-to-slope matrix, slope = (2/D) D_u a); with tip/tilt as the
//!    sensed modes these estimates are sufficient statistics, so the reconstruction runs on a
//!    2K × 2K problem;
//! 3. reconstructor with the measurement noise → per-axis noise σ²_n of the science estimate per
//!    frame → the controller table's choice for σ²_n gives the noise propagation coefficient
//!    NPC; the reconstructor is then recomputed for the loop-filtered noise NPC·Σ_η (the noise
//!    it carries in closed loop [seed §4.3]) and the controller re-chosen for its σ²_n;
//! 4. budget per axis: tomography (seed eq. 14 without noise) + NPC·σ²_n + the controller's
//!    residual on each disturbance component (∫|RTF|²·PSD). With a horizon table the
//!    tomography is assessed against the science tilt at the chosen node's loop horizon τ*
//!    and the atmosphere's residual is ∫|1 − e^{i2πντ*}T|²·PSD (the delay-like lag moved into
//!    the frozen-flow covariance); with prediction the MMSE of pass 2 also estimates the tilt
//!    at that horizon. docs/system.md §Loop horizon.
//!
//! The rate with the lowest σ²_x + σ²_y wins. No rate with a usable star (or with a feasible
//! controller) leaves the asterism invalid, reported with the open-loop (uncorrected) variance.
//!
//! Files, in the order of the computation: [`sensor`] (the measurement model of one star),
//! [`star`] (stars, their noise and usability), [`covariances`] (the asterism's covariances),
//! [`rate`] (the steps at one frame rate), [`reconstruct`] (MMSE, GLAO, virtual DM),
//! [`horizon`] (the loop-horizon covariances), [`loop_filtered`] (the exact loop-filtered
//! tomography), [`terms`] (the budget, its total and jitter),
//! [`common_mode`] (the telescope's shake and vibrations in the prior and through the loop),
//! [`evaluate`] (the rate choice), [`batch`] (many asterisms in parallel); [`system`] holds the
//! prepared system ([`PreparedSystem`]) and its check, [`prepare`] builds it in one call from a
//! typed [`PrepareSpec`].

pub mod batch;
pub mod common_mode;
pub mod covariances;
pub mod evaluate;
pub mod horizon;
pub mod loop_filtered;
pub mod prepare;
pub mod rate;
pub mod reconstruct;
pub mod sensor;
pub mod star;
pub mod system;
pub mod terms;

pub(crate) use batch::check_offsets;
pub use evaluate::{LoopDesign, Scratch};
pub use loop_filtered::{LoopFiltered, TomographyBooking};
pub use prepare::{AxisSpec, LoopSpec, PrepareSpec, SensorSpec};
pub use sensor::{MeasurementModel, Sensor, TiltExtraction};
pub use star::{Star, StarReport};
pub use system::PreparedSystem;
pub use terms::Budget;

#[cfg(test)]
mod axes_tests;
#[cfg(test)]
pub(crate) mod fixture;
#[cfg(test)]
mod pruning_tests;
#[cfg(test)]
mod tests;
