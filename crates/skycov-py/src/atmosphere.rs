//! The atmosphere (layered Cn² profile, von Kármán spectrum) and the telescope pupil.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use skycov_core as core;

use crate::convert::Array1Py;
use crate::error::Result;

/// Layered Cn2 profile with von Kármán spectrum (see skycov.Atmosphere for the documented API).
#[pyclass(name = "Atmosphere", module = "skycov._core", frozen)]
#[derive(Clone)]
pub struct PyAtmosphere {
    pub inner: core::Atmosphere,
}

#[pymethods]
impl PyAtmosphere {
    #[new]
    #[pyo3(signature = (heights_m, weights, wind_speed_mps, wind_dir_deg, r0_m, L0_m, zenith_deg))]
    #[allow(non_snake_case)]
    fn new(
        heights_m: Vec<f64>,
        weights: Vec<f64>,
        wind_speed_mps: Vec<f64>,
        wind_dir_deg: Vec<f64>,
        r0_m: f64,
        L0_m: f64,
        zenith_deg: f64,
    ) -> Result<Self> {
        let inner = core::Atmosphere::new(
            &heights_m,
            &weights,
            &wind_speed_mps,
            &wind_dir_deg,
            r0_m,
            L0_m,
            zenith_deg,
        )?;
        Ok(PyAtmosphere { inner })
    }
    #[getter]
    fn heights_m(&self) -> Vec<f64> {
        self.inner.layers().iter().map(|l| l.height_m).collect()
    }
    #[getter]
    fn weights(&self) -> Vec<f64> {
        self.inner.layers().iter().map(|l| l.weight).collect()
    }
    #[getter]
    fn wind_speed_mps(&self) -> Vec<f64> {
        self.inner.layers().iter().map(|l| l.wind_speed_mps).collect()
    }
    #[getter]
    fn wind_dir_deg(&self) -> Vec<f64> {
        self.inner
            .layers()
            .iter()
            .map(|l| l.wind_dir_rad.to_degrees())
            .collect()
    }
    #[getter]
    fn r0_m(&self) -> f64 {
        self.inner.r0_zenith_m()
    }
    #[getter]
    #[allow(non_snake_case)]
    fn L0_m(&self) -> f64 {
        self.inner.l0_m()
    }
    #[getter]
    fn zenith_deg(&self) -> f64 {
        self.inner.zenith_rad().to_degrees()
    }
    #[getter]
    fn renormalised_from(&self) -> Option<f64> {
        self.inner.renormalised_from()
    }
    fn r0_los_m(&self) -> f64 {
        self.inner.r0_los_m()
    }
    fn r0_at(&self, wavelength_m: f64) -> Result<f64> {
        core::error::positive("wavelength_m", wavelength_m)?;
        Ok(self.inner.r0_at(wavelength_m))
    }
    fn seeing_arcsec(&self, wavelength_m: f64) -> Result<f64> {
        core::error::positive("wavelength_m", wavelength_m)?;
        Ok(self.inner.seeing_arcsec(wavelength_m))
    }
    fn seeing_kolmogorov_arcsec(&self, wavelength_m: f64) -> Result<f64> {
        core::error::positive("wavelength_m", wavelength_m)?;
        Ok(self.inner.seeing_kolmogorov_arcsec(wavelength_m))
    }
    fn theta0_arcsec(&self, wavelength_m: f64) -> Result<f64> {
        core::error::positive("wavelength_m", wavelength_m)?;
        Ok(self.inner.theta0_arcsec(wavelength_m))
    }
    fn tau0_s(&self, wavelength_m: f64) -> Result<f64> {
        core::error::positive("wavelength_m", wavelength_m)?;
        Ok(self.inner.tau0_s(wavelength_m))
    }
    fn mean_range_m(&self) -> f64 {
        self.inner.mean_range_m()
    }
    fn mean_wind_mps(&self) -> f64 {
        self.inner.mean_wind_mps()
    }
    /// Phase PSD at 500 nm along the line of sight, rad² m², at frequencies f (cycles/m).
    fn phase_psd<'py>(&self, py: Python<'py>, f: PyReadonlyArray1<'py, f64>) -> Result<Array1Py<'py>> {
        let f = f.as_slice()?;
        Ok(f.iter()
            .map(|&v| self.inner.phase_psd(v))
            .collect::<Vec<_>>()
            .into_pyarray(py))
    }
}

#[pyclass(name = "Telescope", module = "skycov._core", frozen)]
#[derive(Clone)]
pub struct PyTelescope {
    pub inner: core::Telescope,
}

#[pymethods]
impl PyTelescope {
    #[new]
    fn new(diameter_m: f64, obstruction: f64) -> Result<Self> {
        Ok(PyTelescope {
            inner: core::Telescope::new(diameter_m, obstruction)?,
        })
    }
    #[getter]
    fn diameter_m(&self) -> f64 {
        self.inner.diameter_m
    }
    #[getter]
    fn obstruction(&self) -> f64 {
        self.inner.obstruction
    }
}

/// The von Kármán spectrum's constant (exposed for tests of the closed forms).
#[pyfunction]
fn vk_constant() -> f64 {
    core::atmosphere::vk_constant()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyAtmosphere>()?;
    m.add_class::<PyTelescope>()?;
    m.add_function(wrap_pyfunction!(vk_constant, m)?)?;
    Ok(())
}
