//! Thin PyO3 bindings of skycov-core, module `skycov._core`. No physics here: argument
//! conversion, the GIL released around long computations (chunked and interruptible where
//! the work splits over fields, asterisms or directions), and core errors raised as
//! `ValueError` (their text names the argument, the value and what is allowed). Angles are
//! radians at this level; the Python package converts the public API's arcseconds.
//!
//! One file per core concept, in pipeline order:
//! - `atmosphere` — `Atmosphere`, `Telescope`, `vk_constant`
//! - `zernike` — Noll indices, radial polynomials, grids, pupil transforms, `bessel_j`
//! - `covariance` — exact / displaced covariance matrices, `CovarianceTable`
//! - `wfs` — `slope_matrix`
//! - `noise` — `slope_noise` (and the centroider names)
//! - `psd` — disturbance PSDs and time series
//! - `controller` — the typed seam, `Controller` and `Mirrors`
//! - `control` — `Loop`, `Margins`, `ar_fit`, `solve_dare`
//! - `tuning` — `tune` → `Tuned`, `ControllerTable`
//! - `tomography` — `tomography_terms`, `tilt_reconstructor`
//! - `prepare` — the typed inputs of the preparation: `Centroider`, `Reconstructor`,
//!   `SensorSpec`, `LoopSpec`
//! - `system` — `PreparedSystem` (prepared in one call; budget kernel, batches, field search)
//! - `rng` — `keyed_uniforms` (the star fields' counter-based uniforms)
//! - `psf` — `LongExposure` (OTF, Strehl, FWHM, EE, PSF image from a residual PSD), `spot_table`
//! - `fourier` — `HighOrderLoop`, `fourier_field` (residual PSD of the HO LTAO loop)
//! - `physical_wfs` — the pixel-level LO Shack-Hartmann simulation and its noise curves
//! - `end_to_end` — `EndToEnd`, the Monte Carlo of the tip/tilt loop on phase screens
//!
//! and two shared rooms: `error` (the one core-error conversion) and `convert` (arrays,
//! directions, sizes from Python integers, CSR offsets, the chunked runner).

use pyo3::prelude::*;

mod atmosphere;
mod control;
mod controller;
mod convert;
mod covariance;
mod end_to_end;
mod error;
mod fourier;
mod noise;
mod physical_wfs;
mod prepare;
mod psd;
mod psf;
mod rng;
mod study;
mod system;
mod tomography;
mod tuning;
mod wfs;
mod zernike;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    convert::init_numpy(m.py())?;
    atmosphere::register(m)?;
    zernike::register(m)?;
    covariance::register(m)?;
    wfs::register(m)?;
    noise::register(m)?;
    psd::register(m)?;
    controller::register(m)?;
    control::register(m)?;
    tuning::register(m)?;
    tomography::register(m)?;
    study::register(m)?;
    prepare::register(m)?;
    system::register(m)?;
    rng::register(m)?;
    psf::register(m)?;
    fourier::register(m)?;
    end_to_end::register(m)?;
    physical_wfs::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
