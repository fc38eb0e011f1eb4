//! Tip/tilt loop models and controllers [seed §2.1, §3; Roddier 1999; Correia et al. 2010].
//!
//! Two loop models share one controller description (a discrete SISO state-space from the
//! measured residual e_k to the command u_k, positive gains correct):
//!
//! * the **discrete loop**: r_k = φ_k − u_{k−d}, e_k = r_k + η_k, so h_ol(z) = z^{−d} C(z) and
//!   NTF = h_ol/(1 + h_ol). The integrator's closed forms hold here (docs/controllers.md; from
//!   h_ol = g z^{−d}/(1 − z^{−1}) and Parseval on the unit circle): with d = 2 it propagates
//!   noise by g(1+g)/((1−g)(2+g)), is stable for g < 1 and has a gain margin of 1/g.
//! * the **hybrid loop** with mirror dynamics [seed eq. 1]:
//!   h_ol(s) = h_wfs h_dac h_lag h_ctr (h_low h_M5 + (1 − h_low) h_M4), s = 2πiν,
//!   h_wfs = h_dac = (1 − e^{−sT})/(sT), h_lag = e^{−sτ} with τ = (d − 1)T (so the total delay at low
//!   frequency is d frames, as in the discrete loop), h_ctr = C(e^{sT}), M4 = ω²/(s² + 2ξωs + ω²)
//!   (ξ = 0.35, 500 Hz), M5 = ω/(s + ω) (10 Hz), h_low = 1/(1 + s/ω_low) (10 Hz);
//!   RTF = 1/(1 + h_ol), NTF = h_sys/(1 + h_ol) with h_sys = h_ol/h_wfs [seed eqs. 9–10].
//!   Its closed-loop poles and time-domain simulation use the exact discretisation of the
//!   mirrors with the held, delayed command and the frame-integrating sensor (matrix
//!   exponential of the augmented system), so stability is decided by poles, not by plots.
//!
//! Noise propagation: that of the continuous residual the science camera integrates, the time
//! average over a frame of Var c(t), T ∫_{−∞}^{∞} |N_c|² df with the images above Nyquist
//! ([`intersample`]; for the discrete loop it is the seed's 2T ∫_0^{1/2T} |NTF|² dν [seed §4.3]);
//! residual: ∫ |RTF|² PSD dν.
//!
//! Module map, in the order of the algorithm (docs/controllers.md):
//!
//! * [`state_space`] — discrete SISO realisations, frequency responses, transfer functions;
//! * [`controller`] — the controllers of the seed and their realisations;
//! * [`lqg`] — AR disturbance models and the LQG (Kalman predictor) controller;
//! * [`mirrors`] — the M4/M5 mirror plants and the open loop's plant factors;
//! * [`loops`] — the loop in frequency: RTF/NTF, noise propagation, residuals, lag, horizon;
//! * [`margins`] — gain, phase and modulus margins;
//! * [`closed_loop`] — the closed-loop matrix, poles, stability and time-domain simulation;
//! * [`intersample`] — the continuous correction inside a frame and its noise propagation;
//! * [`sampled`] — the exact sampled hybrid loop and the MIMO controller builder;
//! * [`tuning`] — tuning a controller under margin constraints;
//! * [`tables`] — prepared controller tables for the sky-coverage engine (their noise cells:
//!   `noise_cells`);
//! * [`components`] — a table's residuals per disturbance component and its loop horizons;
//! * [`transient`] — the M1-3 off-load transient.

pub mod closed_loop;
pub mod components;
pub mod controller;
pub mod intersample;
pub mod loops;
pub mod lqg;
pub mod margins;
pub mod mirrors;
mod noise_cells;
pub mod sampled;
pub mod state_space;
pub mod tables;
pub mod transient;
pub mod tuning;

#[cfg(test)]
mod neutral_tests;

pub use crate::math::riccati::solve_dare;
pub use controller::Controller;
pub use loops::Loop;
pub use lqg::ArModel;
pub use margins::Margins;
pub use mirrors::{Mirrors, ToneGrid};
pub use state_space::StateSpace;
pub use tables::{ControllerTable, TableSpec, HORIZON_CAP_FRAMES};
pub use transient::offload_transient;
pub use tuning::{tune, Evaluator, TuneProblem, Tuned};
