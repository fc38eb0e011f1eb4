//! skycov-core: the physics of sky coverage for laser-assisted adaptive optics, in pure Rust.
//! Units and axes are those of docs/conventions.md: metres of OPD, radians inside, Noll indices.
//!
//! Module map, in pipeline order (atmosphere → covariance → wfs/noise → tomography → control →
//! budget → search):

// Index loops over several parallel arrays read better than zipped iterators in numeric code.
#![allow(clippy::needless_range_loop)]

/// Cn² profiles, the von Kármán phase spectrum, the telescope pupil.
pub mod atmosphere;
/// The closed-loop jitter budget of one asterism at the best frame rate.
pub mod budget;
/// The cancellation hook of the long builds (Ctrl-C from Python).
pub mod cancel;
/// Tip/tilt loops: controllers, LQG, mirrors, margins, closed loops, tuning, controller tables.
pub mod control;
/// Spatio-angular Zernike covariances between directions, exact and tabulated.
pub mod covariance;
/// End-to-end Monte Carlo of the tip/tilt loop on frozen-flow phase screens (the budget's check).
pub mod end_to_end;
/// Errors: every invalid input names the argument, the value and what is allowed.
pub mod error;
/// Fourier model of the high-order LTAO loop: residual PSD per term and direction.
pub mod fourier;
/// Shared numerics: special functions, small linear algebra, expm, Riccati, optimisers, FFT, RNG.
pub mod math;
/// Centroid noise of a low-order sub-aperture (quad cell, centre of gravity).
pub mod noise;
/// Physical-optics simulation of the LO Shack-Hartmann: screens, images, detector, centroids,
/// noise curves (the noise model's check).
pub mod physical_wfs;
/// Temporal disturbance spectra (frozen-flow tilt, vibrations) and time series.
pub mod psd;
/// Long-exposure OTF/PSF from a residual phase PSD and its metrics (Strehl, FWHM, EE).
pub mod psf;
/// Asterism search per star field.
pub mod search;
/// Tip/tilt estimation in the science direction from the guide stars (reconstructors).
pub mod tomography;
/// Shack-Hartmann Zernike-to-slope matrices.
pub mod wfs;
/// Noll Zernike modes and their pupil Fourier transforms.
pub mod zernike;

pub use atmosphere::{Atmosphere, Layer, Telescope};
pub use covariance::{CovarianceModel, CovarianceTable};
pub use error::{Error, Result};
/// `crate::special::…` paths of the covariance and PSD code.
pub use math::special;
pub use zernike::Mode;
