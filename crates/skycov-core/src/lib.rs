//! skycov-core: the physics of sky coverage for laser-assisted adaptive optics, in pure Rust.
//!
//! Modules mirror the concepts of the field: [`zernike`] (Noll modes and their pupil Fourier
//! transforms), [`atmosphere`] (Cn2 profiles, von Kármán spectrum, telescope pupil),
//! [`covariance`] (spatio-angular Zernike covariances, exact and tabulated), [`wfs`]
//! (Shack-Hartmann Zernike-to-slope matrices), [`psd`] (temporal disturbance spectra),
//! [`control`] (loops, controllers, margins, Riccati, time-domain simulation) and [`special`]
//! (Bessel, Gamma, quadrature).
//! Units and axes are those of docs/conventions.md: metres of OPD, radians inside, Noll indices.

// Index loops over several parallel arrays read better than zipped iterators in numeric code.
#![allow(clippy::needless_range_loop)]

pub mod atmosphere;
pub mod budget;
pub mod control;
pub mod covariance;
pub mod error;
pub mod math;
pub mod noise;
pub mod psd;
pub mod search;
pub mod tomography;
pub mod wfs;
pub mod zernike;

pub use atmosphere::{Atmosphere, Layer, Telescope};
pub use covariance::{CovarianceModel, CovarianceTable};
pub use error::{Error, Result};
/// `crate::special::…` paths of the covariance and PSD code.
pub use math::special;
pub use zernike::Mode;
