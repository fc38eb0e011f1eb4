//! Tip/tilt estimation in the science direction from natural-guide-star measurements
//! [seed §4.2–4.3].
//!
//! Model: unknowns x (Zernike coefficients, m, of the modes at each star's direction; covariance
//! Σ_xx), measurements m = H x + η (H block-diagonal per star; η ~ N(0, Σ_η)), target y = the
//! science tip/tilt (Σ_yy, Σ_yx). Any linear estimate ŷ = R m has the error [seed eq. 14]
//!   E = Σ_yy − R H Σ_xy − Σ_yx Hᵀ Rᵀ + R H Σ_xx Hᵀ Rᵀ + R Σ_η Rᵀ = E_aniso + E_noise.
//!
//! - [`problem`]: the estimation problem, its MMSE reconstructor
//!   R = Σ_yx Hᵀ (H Σ_xx Hᵀ + Σ_η)⁻¹ [seed eq. MMSE; Anderson & Moore] and the error terms of
//!   any reconstructor;
//! - [`tilt`]: reconstructors built from each star's own tip/tilt estimate — the GLAO average
//!   and the two-layer virtual DM [Correia et al. 2013; seed §4.2];
//! - [`study`]: the general slope-space problem of trade studies (N×N Shack-Hartmann, any
//!   modes, MMSE on the modelled modes or the GLAO average / virtual DM) [seed Fig. 8];
//! - [`cholesky`]: the small dense Cholesky both use (2K × 2K for tip/tilt sensors), run from
//!   per-thread workspaces without allocation once sized.

pub mod cholesky;
pub mod problem;
pub mod study;
pub mod tilt;

pub use cholesky::{cholesky, cholesky_solve};
pub use problem::{CommonMode, ErrorTerms, Problem, Workspace};
pub use study::{slope_space_error, SlopeStudy};
pub use tilt::{least_squares_tilt, tilt_reconstructor, StarTilt};

/// Choice of estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reconstructor {
    Mmse,
    GlaoAverage,
    /// Two-layer virtual DM; `altitude_m` is the range of the upper layer along the line of sight.
    VirtualDm {
        altitude_m: f64,
    },
}
