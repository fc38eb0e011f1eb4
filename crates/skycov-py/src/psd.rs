//! Disturbance PSDs (frozen-flow tip/tilt, vibration peaks, tabulated PSDs) and the time
//! series drawn from them or from the M1-3 off-load transient.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use skycov_core as core;

use crate::atmosphere::{PyAtmosphere, PyTelescope};
use crate::convert::{abandonable, count, seed_u64, Array1Py, SeriesPair, MAX_ELEMENTS};
use crate::error::Result;

/// Frozen-flow tip and tilt PSDs (mas²/Hz, one-sided) and the static-layer variance (mas²).
#[pyfunction]
fn turbulence_tilt<'py>(
    py: Python<'py>,
    atm: &PyAtmosphere,
    tel: &PyTelescope,
    f_hz: PyReadonlyArray1<'py, f64>,
) -> Result<(SeriesPair<'py>, f64)> {
    // seconds on a fine frequency grid (a system's preparation): Ctrl-C returns at once
    let (a, t, f) = (atm.inner.clone(), tel.inner, f_hz.as_slice()?.to_vec());
    let r = abandonable(py, move || core::psd::turbulence_tilt(&a, &t, &f))?;
    Ok((
        (r.tip.into_pyarray(py), r.tilt.into_pyarray(py)),
        r.static_variance_mas2,
    ))
}

/// Damped vibration peak PSD (mas²/Hz).
#[pyfunction]
fn vibration<'py>(
    py: Python<'py>,
    f_hz: PyReadonlyArray1<'py, f64>,
    f0_hz: f64,
    rms_mas: f64,
    damping: f64,
) -> Result<Array1Py<'py>> {
    Ok(core::psd::vibration(f_hz.as_slice()?, f0_hz, rms_mas, damping)?.into_pyarray(py))
}

/// Validate a tabulated PSD (strictly increasing finite frequencies, finite values ≥ 0).
#[pyfunction]
fn check_psd(name: &str, f_hz: PyReadonlyArray1<'_, f64>, psd: PyReadonlyArray1<'_, f64>) -> Result<()> {
    Ok(core::psd::check_psd(name, f_hz.as_slice()?, psd.as_slice()?)?)
}

/// M1-3 off-load transient series (see skycov.psd.offload_transient).
#[pyfunction]
fn offload_transient<'py>(
    py: Python<'py>,
    n: Bound<'py, PyAny>,
    frame_rate_hz: f64,
    amplitude: f64,
    rise_s: f64,
    period_s: f64,
    start_s: f64,
) -> Result<Array1Py<'py>> {
    let n = count("n", &n, MAX_ELEMENTS)?;
    // up to 2^27 samples: seconds of work, so Ctrl-C abandons it rather than waits
    let x = abandonable(py, move || {
        core::control::offload_transient(n, frame_rate_hz, amplitude, rise_s, period_s, start_s)
    })?;
    Ok(x.into_pyarray(py))
}

/// Gaussian time series with a one-sided PSD (see skycov.psd.timeseries).
#[pyfunction]
fn psd_timeseries<'py>(
    py: Python<'py>,
    f_hz: PyReadonlyArray1<'py, f64>,
    psd: PyReadonlyArray1<'py, f64>,
    frame_rate_hz: f64,
    n: Bound<'py, PyAny>,
    seed: Bound<'py, PyAny>,
    frame_average: bool,
) -> Result<Array1Py<'py>> {
    let n = count("n", &n, MAX_ELEMENTS)?;
    let seed = seed_u64(&seed)?;
    let (f, p) = (f_hz.as_slice()?.to_vec(), psd.as_slice()?.to_vec());
    let x = abandonable(py, move || {
        core::psd::timeseries(&f, &p, frame_rate_hz, n, seed, frame_average)
    })?;
    Ok(x.into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(turbulence_tilt, m)?)?;
    m.add_function(wrap_pyfunction!(vibration, m)?)?;
    m.add_function(wrap_pyfunction!(check_psd, m)?)?;
    m.add_function(wrap_pyfunction!(offload_transient, m)?)?;
    m.add_function(wrap_pyfunction!(psd_timeseries, m)?)?;
    Ok(())
}
