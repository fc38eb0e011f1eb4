//! The tip/tilt loop (controller + frame rate + delay + mirrors), its stability margins, and
//! the control numerics exposed for tests (Yule–Walker AR fit, discrete Riccati equation).

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use skycov_core as core;

use crate::controller::{mirrors, PyController, PyMirrors};
use crate::convert::{
    abandonable, complex_array, count, reshape2, Array2Py, ComplexArray, SeriesPair, MAX_ELEMENTS,
};
use crate::error::{invalid, Result};

/// Stability margins of an open-loop response (the seed's Table 1 quantities).
#[pyclass(name = "Margins", module = "skycov._core", frozen, eq)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyMargins {
    pub inner: core::control::Margins,
}

#[pymethods]
impl PyMargins {
    /// Gain margin (dB) at the phase crossover (Hz); +∞ when the phase never crosses −180°.
    #[getter]
    fn gain_db(&self) -> f64 {
        self.inner.gain_db
    }
    #[getter]
    fn gain_hz(&self) -> f64 {
        self.inner.gain_hz
    }
    /// Phase margin (degrees) at the gain crossover (Hz); +∞ if |h_ol| never crosses 1.
    #[getter]
    fn phase_deg(&self) -> f64 {
        self.inner.phase_deg
    }
    #[getter]
    fn phase_hz(&self) -> f64 {
        self.inner.phase_hz
    }
    /// Modulus margin min |1 + h_ol| and where it occurs.
    #[getter]
    fn modulus(&self) -> f64 {
        self.inner.modulus
    }
    #[getter]
    fn modulus_hz(&self) -> f64 {
        self.inner.modulus_hz
    }
    fn __repr__(&self) -> String {
        let m = &self.inner;
        format!(
            "Margins(gain_db={:?}, gain_hz={:?}, phase_deg={:?}, phase_hz={:?}, modulus={:?}, modulus_hz={:?})",
            m.gain_db, m.gain_hz, m.phase_deg, m.phase_hz, m.modulus, m.modulus_hz
        )
    }
}

/// A tip/tilt loop (skycov.control.Loop documents the API).
#[pyclass(name = "Loop", module = "skycov._core", frozen)]
struct PyLoop {
    inner: core::control::Loop,
}

#[pymethods]
impl PyLoop {
    #[new]
    #[pyo3(signature = (controller, frame_rate_hz, delay_frames, mirrors=None))]
    fn new(
        controller: &PyController,
        frame_rate_hz: f64,
        delay_frames: f64,
        mirrors: Option<&PyMirrors>,
    ) -> Result<Self> {
        let inner = core::control::Loop::new(
            controller.inner.clone(),
            frame_rate_hz,
            delay_frames,
            self::mirrors(mirrors),
        )?;
        Ok(PyLoop { inner })
    }
    fn open_loop<'py>(&self, py: Python<'py>, f_hz: PyReadonlyArray1<'py, f64>) -> Result<ComplexArray<'py>> {
        let f = f_hz.as_slice()?;
        Ok(complex_array(
            py,
            f.iter().map(|&f| self.inner.open_loop(f)).collect(),
        ))
    }
    fn rtf<'py>(&self, py: Python<'py>, f_hz: PyReadonlyArray1<'py, f64>) -> Result<ComplexArray<'py>> {
        let f = f_hz.as_slice()?;
        Ok(complex_array(py, f.iter().map(|&f| self.inner.rtf(f)).collect()))
    }
    fn tone_response<'py>(
        &self,
        py: Python<'py>,
        f_hz: PyReadonlyArray1<'py, f64>,
    ) -> Result<(ComplexArray<'py>, Bound<'py, PyArray1<f64>>)> {
        let f = f_hz.as_slice()?;
        let t: Vec<_> = f.iter().map(|&f| self.inner.tone_response(f)).collect();
        Ok((
            complex_array(py, t.iter().map(|t| t.correction).collect()),
            t.iter().map(|t| t.ripple).collect::<Vec<f64>>().into_pyarray(py),
        ))
    }
    fn ntf<'py>(&self, py: Python<'py>, f_hz: PyReadonlyArray1<'py, f64>) -> Result<ComplexArray<'py>> {
        let f = f_hz.as_slice()?;
        Ok(complex_array(py, f.iter().map(|&f| self.inner.ntf(f)).collect()))
    }
    fn noise_propagation(&self, py: Python<'_>) -> Result<f64> {
        Ok(py.detach(|| self.inner.noise_propagation())?)
    }
    /// Var c(θT) per unit noise variance at fractions θ of the frame.
    fn noise_variance_at<'py>(
        &self,
        py: Python<'py>,
        theta: PyReadonlyArray1<'py, f64>,
    ) -> Result<Bound<'py, PyArray1<f64>>> {
        let th = theta.as_slice()?.to_vec();
        let lp = self.inner.clone();
        Ok(py.detach(move || lp.noise_variance_at(&th))?.into_pyarray(py))
    }
    /// (τ*, residual): the pure delay in [−cap, cap] frames best fitting T = 1 − RTF on `psd`.
    #[pyo3(signature = (f_hz, psd, cap=10.0))]
    fn horizon_frames(
        &self,
        f_hz: PyReadonlyArray1<'_, f64>,
        psd: PyReadonlyArray1<'_, f64>,
        cap: f64,
    ) -> Result<(f64, f64)> {
        Ok(self
            .inner
            .horizon_frames(f_hz.as_slice()?, psd.as_slice()?, cap)?)
    }
    /// Low-frequency group delay of the correction T = 1 − RTF, frames.
    fn lag_frames(&self) -> Result<f64> {
        Ok(self.inner.lag_frames()?)
    }
    /// ∫|RTF|²·PSD; with `advance_frames` > 0, ∫|1 − e^{i2πfΔ}(1 − RTF)|²·PSD (input predicted).
    #[pyo3(signature = (f_hz, psd, advance_frames=0.0))]
    fn residual_variance(
        &self,
        f_hz: PyReadonlyArray1<'_, f64>,
        psd: PyReadonlyArray1<'_, f64>,
        advance_frames: f64,
    ) -> Result<f64> {
        Ok(self
            .inner
            .residual_variance_advanced(f_hz.as_slice()?, psd.as_slice()?, advance_frames)?)
    }
    fn margins(&self, py: Python<'_>) -> Result<PyMargins> {
        Ok(PyMargins {
            inner: py.detach(|| self.inner.margins())?,
        })
    }
    fn closed_loop_poles<'py>(&self, py: Python<'py>) -> Result<ComplexArray<'py>> {
        Ok(complex_array(py, self.inner.closed_loop_poles()?))
    }
    fn is_stable(&self) -> Result<bool> {
        Ok(self.inner.is_stable()?)
    }
    /// Closed-loop poles at z = 1 the residual cannot see (drift between two integrators).
    fn neutral_modes(&self) -> Result<usize> {
        Ok(self.inner.neutral_modes()?)
    }
    /// `instants` = 0: residual averaged over each frame; m ≥ 1: at m midpoints per frame.
    #[pyo3(signature = (disturbance, noise, instants=0))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        disturbance: PyReadonlyArray1<'py, f64>,
        noise: PyReadonlyArray1<'py, f64>,
        instants: usize,
    ) -> Result<SeriesPair<'py>> {
        let (d, n) = (disturbance.as_slice()?.to_vec(), noise.as_slice()?.to_vec());
        let lp = self.inner.clone();
        let (r, u) = abandonable(py, move || lp.simulate_with_instants(&d, &n, instants))?;
        Ok((r.into_pyarray(py), u.into_pyarray(py)))
    }
    /// Controller realisation (A, B, C, D).
    fn state_space<'py>(&self, py: Python<'py>) -> (Array2Py<'py>, Vec<f64>, Vec<f64>, f64) {
        let ss = &self.inner.ss;
        (
            reshape2(ss.a.clone(), ss.n, ss.n).into_pyarray(py),
            ss.b.clone(),
            ss.c.clone(),
            ss.d,
        )
    }
    #[getter]
    fn controller(&self) -> PyController {
        PyController {
            inner: self.inner.controller.clone(),
        }
    }
    #[getter]
    fn name(&self) -> &'static str {
        self.inner.controller.name()
    }
}

/// Yule–Walker AR fit of a one-sided PSD: (coefficients, innovation variance).
#[pyfunction]
fn ar_fit(
    f_hz: PyReadonlyArray1<'_, f64>,
    psd: PyReadonlyArray1<'_, f64>,
    period_s: f64,
    order: Bound<'_, PyAny>,
) -> Result<(Vec<f64>, f64)> {
    let order = count("order", &order, MAX_ELEMENTS)?;
    let m = core::control::ArModel::fit(f_hz.as_slice()?, psd.as_slice()?, period_s, order)?;
    Ok((m.coefs, m.innovation_var))
}

/// Discrete algebraic Riccati equation, control form (as scipy.linalg.solve_discrete_are).
#[pyfunction]
fn solve_dare<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    q: PyReadonlyArray2<'py, f64>,
    r: PyReadonlyArray2<'py, f64>,
) -> Result<Array2Py<'py>> {
    let n = a.as_array().shape()[0];
    let m = b.as_array().shape()[1];
    let flat = |x: &PyReadonlyArray2<'py, f64>| -> Vec<f64> { x.as_array().iter().copied().collect() };
    if a.as_array().shape() != [n, n]
        || b.as_array().shape()[0] != n
        || q.as_array().shape() != [n, n]
        || r.as_array().shape() != [m, m]
    {
        return Err(invalid(
            "shapes",
            format!(
                "A {:?}, B {:?}, Q {:?}, R {:?}",
                a.as_array().shape(),
                b.as_array().shape(),
                q.as_array().shape(),
                r.as_array().shape()
            ),
            "A n×n, B n×m, Q n×n, R m×m",
        ));
    }
    let x = core::control::solve_dare(&flat(&a), &flat(&b), &flat(&q), &flat(&r), n, m)?;
    Ok(reshape2(x, n, n).into_pyarray(py))
}

/// The exact loop-filtered residual (m²) of the science tip (axis 0) or tilt (1) on axis for
/// `lp` and the modal reconstructor row `rho` (2 per star) of stars at offsets `stars_rad`,
/// under the atmosphere's frozen flow: the budget kernel's exact tomography
/// (core `budget::loop_filtered`), exposed for tests against an independent quadrature.
#[pyfunction]
fn loop_filtered_residual(
    py: Python<'_>,
    atm: &crate::atmosphere::PyAtmosphere,
    tel: &crate::atmosphere::PyTelescope,
    lp: &PyLoop,
    stars_rad: Vec<(f64, f64)>,
    rho: Vec<f64>,
    axis: usize,
) -> Result<f64> {
    Ok(py.detach(|| {
        let model =
            core::CovarianceModel::new(&atm.inner, &tel.inner, &[2, 3], f64::INFINITY, f64::INFINITY)?;
        let wind: Vec<(f64, f64)> = atm
            .inner
            .layers()
            .iter()
            .map(core::covariance::displacement::layer_wind_mps)
            .collect();
        core::budget::loop_filtered::loop_filtered_residual(&model, &wind, &lp.inner, &stars_rad, &rho, axis)
    })?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMargins>()?;
    m.add_class::<PyLoop>()?;
    m.add_function(wrap_pyfunction!(loop_filtered_residual, m)?)?;
    m.add_function(wrap_pyfunction!(ar_fit, m)?)?;
    m.add_function(wrap_pyfunction!(solve_dare, m)?)?;
    Ok(())
}
