//! Physical-optics simulation of the low-order Shack-Hartmann (issue #12 item 1; seed §2.3,
//! Fig. 2): random short-exposure residual phase screens drawn from the Fourier model's residual
//! PSD, the image of one sub-aperture at the detector's pixel scale, photon/background/read
//! noise with an excess-noise factor, a windowed CoG or quad-cell centroid with its gain
//! calibrated as an RTC would, and the slope-error variance against photons per sub-aperture.
//!
//! * [`screens`] — Gaussian screens by FFT of complex white noise × √(W dk²).
//! * [`image`] — the sub-aperture pupil on the screen grid, its Z-tilt, the pixel image by a
//!   matrix Fourier transform with the pixel integrated by sub-sampling.
//! * [`detector`] — Poisson photons and background, excess noise, read noise, threshold.
//! * [`long_exposure`] — the exact mean image (infinite screens), the gain calibration's limit.
//! * [`centroid`] — CoG / quad cell and the gain calibration.
//! * [`response`] — the delta-method noise coefficients of the noise-free frames, mapped onto
//!   the budget's noise model (issue #12 item 2).
//! * [`curves`] — the noise curves over frames (rayon, seeded per frame) and [`PixelSensor`],
//!   the single-frame sensor of the end-to-end loop Monte Carlo.
//!
//! Units: wavefront in nm on the screens (the PSD's nm²·m²), angles in rad, photo-electrons
//! per sub-aperture per frame for the flux ("PDE": what enters the sub-aperture, before the
//! window's losses).

pub mod centroid;
pub mod curves;
pub mod detector;
mod detector_poisson;
pub mod elementary;
#[cfg(test)]
mod frame_profile;
pub mod image;
pub mod long_exposure;
#[cfg(test)]
mod long_exposure_tests;
pub mod response;
#[cfg(test)]
mod response_tests;
pub mod screens;
#[cfg(test)]
mod tests;

pub use centroid::Centroid;
pub use curves::{
    noise_curve, noise_curve_calibrated, CurvePoint, NoiseCurve, PixelSensor, SensorSpec, Simulator,
};
pub use detector::DetectorNoise;
pub use image::{ImagingGeometry, SubaperturePupil};
pub use response::{response, response_to_target, FloorTarget, ResponseCoefficients};
pub use screens::ScreenGenerator;

use crate::math::rng::{mix64, SplitMix64};

/// Largest number of frames per noise curve (the brief's bound; errors name `frames`).
pub const MAX_FRAMES: usize = 1_000_000;

/// The generator of frame `index` in `stream` (0: screens, 1: detector noise, 2: calibration):
/// a pure function of (seed, stream, index), so a curve does not depend on the thread count or
/// the chunking (the SplitMix64 finaliser of math/rng.rs keyed twice).
pub fn frame_rng(seed: u64, stream: u64, index: u64) -> SplitMix64 {
    let key = mix64(seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
    SplitMix64::new(mix64(key ^ index.wrapping_mul(0x8CB9_2BA7_2F3D_8DD7)))
}

/// A pair of independent standard normals by Box–Muller (both branches): the screens' stream
/// one pair at a time (the tests' hand synthesis; `ScreenGenerator::spectrum` draws the same
/// numbers a grid row at a time through `elementary::box_muller`).
#[cfg(test)]
#[inline]
pub(crate) fn normal_pair(rng: &mut SplitMix64) -> (f64, f64) {
    let (u1, u2) = (rng.uniform(), rng.uniform());
    // elementary.rs's ln and sin_cos: the standard library's to rounding, without libm's calls
    let r = (-2.0 * elementary::ln(u1)).sqrt();
    let (s, c) = elementary::sin_cos(2.0 * std::f64::consts::PI * u2);
    (r * c, r * s)
}
