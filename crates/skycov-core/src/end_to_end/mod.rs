//! End-to-end Monte Carlo of the tip/tilt loop (issue 12 item 3): the independent check of the
//! analytic budget ([`crate::budget`]). The tilt of every direction is measured on frozen-flow
//! von Kármán layer screens, not taken from the covariance code; the loop runs frame by frame
//! with the budget's design (rate, used stars, reconstructor, controller nodes), the mirrors,
//! the noise and the telescope's wind shake and vibrations as time series.
//!
//! Files, in the order of the computation: [`screens`] (FFT screens and their tip/tilt maps),
//! [`tilt`] (the tilt of a direction through the moving layers), [`sensor`] (the
//! [`TiltSensor`] trait and the budget's Gaussian noise), [`pixel_sensor`] (the loop closed on
//! simulated images: the physical-optics sensor of [`crate::physical_wfs`]), [`loop_sim`] (the
//! closed loop, its terms and batch-means errors). Units inside the loop: radians of tilt angle (4a/D for a
//! Noll coefficient a); results in mas².

pub mod loop_sim;
pub mod pixel_sensor;
pub mod screens;
pub mod sensor;
pub mod tilt;

pub use loop_sim::{simulate_asterism, simulate_with_sensor, SimConfig, SimResult, Terms};
pub use pixel_sensor::{simulate_asterism_pixel, PixelOptics, PixelTiltSensor};
pub use sensor::{GaussianSensor, TiltSensor};
pub use tilt::Turbulence;

#[cfg(test)]
mod tests;
