//! Spatio-angular covariance of Zernike coefficients between two directions, summed over
//! layers, for von Kármán turbulence; natural stars (at infinity) and laser stars at a finite
//! height (cone effect).
//!
//! Definition [Chassat 1989; Whiteley, Welsh & Roggemann 1998; docs/conventions.md]: the phase
//! seen in direction θ through layer l is φ_l(r (1 − h_l/H) + h_l θ) (r in the pupil, H the
//! source height, ∞ for a star). With M_j the pupil transform of [`crate::zernike`], the
//! coefficients a_i(α), a_j(β) have covariance
//!
//!   C_ij(α, β) = Σ_l w_l ∫ d²f W(f) M_i*(f D_a,l) M_j(f D_b,l) exp(−2πi f·Δ_l),
//!   Δ_l = h_l (θ_β − θ_α),  D_x,l = D (1 − h_l/H_x).
//!
//! The azimuthal integral is done analytically: with T_i T_j expanded in cos/sin(pφ) and
//! ∫ cos(pφ) e^{−ix cos(φ−ψ)} dφ = 2π (−i)^p J_p(x) cos(pψ) (likewise for sin),
//!
//!   C_ij = Σ_terms c_t R_{n_i n_j p_t}(|θ_β − θ_α|) · {cos|sin}(p_t ψ),
//!   R_{n n' p}(s) = Σ_l w_l ∫_0^∞ f W(f) B_n(πfD_a,l) B_n'(πfD_b,l) J_p(2π f h_l s) df,
//!
//! B_n(x) = J_{n+1}(x)/(x/2), ψ the azimuth of θ_β − θ_α. The profile enters only the radial
//! functions R of the angular separation s, so both paths share this definition: the exact
//! path evaluates R by quadrature for each separation; the tabulated path samples R and dR/ds
//! on a grid of separations once per system and interpolates (cubic Hermite).
//!
//! The quadrature of R ([`quadrature`]) is accurate to ≤ 1e-9 relative against Noll's
//! closed form (tests in [`exact`]).
//!
//! Files: [`model`] (the prepared model and its mode-pair terms), [`quadrature`] (the radial
//! integrals and the block assembly), [`exact`] (blocks and matrices by quadrature),
//! [`table`] (the tabulated [`CovarianceTable`]), [`predicted`] (the frozen-flow
//! [`PredictedCrossTable`] of the loop horizon), [`displacement`] (the frozen-flow footprint
//! displacement h_l (θ_star − θ_sci) + v_l Δt), [`checks`] (input checks).

pub mod checks;
pub mod displacement;
pub mod exact;
pub mod model;
pub mod predicted;
pub mod quadrature;
pub mod table;

pub use model::CovarianceModel;
pub use predicted::{ColumnSite, PredictedCrossTable};
pub use table::CovarianceTable;
