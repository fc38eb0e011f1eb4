//! The typed inputs of the prepared system (core `budget::prepare`): `_core.Centroider`,
//! `_core.Reconstructor`, `_core.SensorSpec` and `_core.LoopSpec`, converted into the core's
//! `PrepareSpec` by `_core.PreparedSystem(...)` (crates/skycov-py/src/system.rs). No physics:
//! finite checks by name here, domains in the core.

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use skycov_core as core;

use core::noise::Centroider;
use core::tomography::Reconstructor;

use crate::controller::{mirrors, PyMirrors};
use crate::convert::{count, MAX_ELEMENTS};
use crate::error::{invalid, Result};

/// The centroider of the low-order sub-apertures.
#[pyclass(name = "Centroider", module = "skycov._core", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyCentroider {
    pub inner: Centroider,
}

#[pymethods]
impl PyCentroider {
    /// 2×2 pixels per sub-aperture.
    #[staticmethod]
    fn quad_cell() -> Self {
        PyCentroider {
            inner: Centroider::QuadCell,
        }
    }
    /// Centre of gravity over a square window of `window_px` pixels per side.
    #[staticmethod]
    fn cog(window_px: Bound<'_, PyAny>) -> Result<Self> {
        let w = count("window_px", &window_px, u32::MAX as usize)?;
        Ok(PyCentroider {
            inner: Centroider::Cog { window_px: w as u32 },
        })
    }
    /// "quad_cell" or "cog".
    #[getter]
    fn kind(&self) -> &'static str {
        match self.inner {
            Centroider::QuadCell => "quad_cell",
            Centroider::Cog { .. } => "cog",
        }
    }
    /// The window of a centre of gravity (None for the quad cell).
    #[getter]
    fn window_px(&self) -> Option<u32> {
        match self.inner {
            Centroider::QuadCell => None,
            Centroider::Cog { window_px } => Some(window_px),
        }
    }
    fn __repr__(&self) -> String {
        format!("Centroider.{:?}", self.inner)
    }
}

/// The tip/tilt reconstructor of the science direction.
#[pyclass(name = "Reconstructor", module = "skycov._core", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyReconstructor {
    pub inner: Reconstructor,
}

#[pymethods]
impl PyReconstructor {
    /// Minimum mean-square error (seed eq. 14).
    #[staticmethod]
    fn mmse() -> Self {
        PyReconstructor {
            inner: Reconstructor::Mmse,
        }
    }
    /// The average of the guide stars' tip/tilt (ground-layer estimate).
    #[staticmethod]
    fn glao() -> Self {
        PyReconstructor {
            inner: Reconstructor::GlaoAverage,
        }
    }
    /// Two-layer virtual DM, the upper layer at `range_m` along the line of sight.
    #[staticmethod]
    fn virtual_dm(range_m: f64) -> Result<Self> {
        if !(range_m.is_finite() && range_m >= 0.0) {
            return Err(invalid("range_m", range_m, "a finite range ≥ 0 m"));
        }
        Ok(PyReconstructor {
            inner: Reconstructor::VirtualDm { altitude_m: range_m },
        })
    }
    /// "mmse", "glao" or "virtual_dm".
    #[getter]
    fn kind(&self) -> &'static str {
        match self.inner {
            Reconstructor::Mmse => "mmse",
            Reconstructor::GlaoAverage => "glao",
            Reconstructor::VirtualDm { .. } => "virtual_dm",
        }
    }
    /// The virtual DM's upper-layer range (m; None for the other kinds).
    #[getter]
    fn range_m(&self) -> Option<f64> {
        match self.inner {
            Reconstructor::VirtualDm { altitude_m } => Some(altitude_m),
            _ => None,
        }
    }
    fn __repr__(&self) -> String {
        format!("Reconstructor.{:?}", self.inner)
    }
}

/// The low-order sensor: detector, slope matrix D_u ((2 n_valid) × n_modes), background
/// (e⁻/pixel/s) and the SNR threshold of a usable star: `snr_min` at every rate, or
/// `snr_min_per_rate` (one per `LoopSpec` frame rate, in its order; checked by the core).
#[pyclass(name = "SensorSpec", module = "skycov._core", frozen)]
pub struct PySensorSpec {
    pub inner: core::budget::SensorSpec,
}

#[pymethods]
impl PySensorSpec {
    #[new]
    #[pyo3(signature = (centroider, pixel_scale_rad, read_noise_e, excess_noise, aliasing_var, slope_matrix, background_e_per_s, snr_min, snr_min_per_rate=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        centroider: &PyCentroider,
        pixel_scale_rad: f64,
        read_noise_e: f64,
        excess_noise: f64,
        aliasing_var: f64,
        slope_matrix: PyReadonlyArray2<'_, f64>,
        background_e_per_s: f64,
        snr_min: f64,
        snr_min_per_rate: Option<Vec<f64>>,
    ) -> Result<Self> {
        let detector = core::noise::Detector {
            centroider: centroider.inner,
            pixel_scale: pixel_scale_rad,
            read_noise_e,
            excess_noise,
            aliasing_var,
        };
        // row-major (2 n_valid) × n_modes, whatever the array's memory order
        let slope_matrix: Vec<f64> = slope_matrix.as_array().iter().copied().collect();
        Ok(PySensorSpec {
            inner: core::budget::SensorSpec {
                detector,
                slope_matrix,
                background_e_per_s,
                snr_min,
                snr_min_per_rate: snr_min_per_rate.unwrap_or_default(),
            },
        })
    }
}

/// What the tip and tilt controller tables share: frame rates, delay, mirrors, margins and
/// the noise grid (n_noise per-frame variances log-spaced over [noise_min, noise_max], mas²).
#[pyclass(name = "LoopSpec", module = "skycov._core", frozen)]
pub struct PyLoopSpec {
    pub inner: core::budget::LoopSpec,
}

#[pymethods]
impl PyLoopSpec {
    #[new]
    #[pyo3(signature = (frame_rates_hz, delay_frames, mirrors, min_gain_margin_db, min_phase_margin_deg, noise_min, noise_max, n_noise))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        frame_rates_hz: Vec<f64>,
        delay_frames: f64,
        mirrors: Option<&PyMirrors>,
        min_gain_margin_db: f64,
        min_phase_margin_deg: f64,
        noise_min: f64,
        noise_max: f64,
        n_noise: Bound<'_, PyAny>,
    ) -> Result<Self> {
        Ok(PyLoopSpec {
            inner: core::budget::LoopSpec {
                frame_rates_hz,
                delay_frames,
                mirrors: self::mirrors(mirrors),
                min_gain_margin_db,
                min_phase_margin_deg,
                noise_min,
                noise_max,
                n_noise: count("n_noise", &n_noise, MAX_ELEMENTS)?,
            },
        })
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCentroider>()?;
    m.add_class::<PyReconstructor>()?;
    m.add_class::<PySensorSpec>()?;
    m.add_class::<PyLoopSpec>()?;
    Ok(())
}
