//! Long-exposure OTF/PSF from a residual PSD and its metrics (skycov-core `psf`): the
//! `LongExposure` class and the parallel `spot_table`. Angles in rad, PSDs in nm²·m².

use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use skycov_core as core;
use skycov_core::psf::{otf, subaperture, FrequencyGrid, LongExposure, Window};

use crate::atmosphere::PyTelescope;
use crate::convert::{count, reshape2, Array2Py};
use crate::error::{invalid, Result};

/// A window by its Python shape name and full size (diameter or side, rad).
fn window(shape: &str, size_rad: f64) -> Result<Window> {
    match shape {
        "circle" => Ok(Window::Circle { diameter: size_rad }),
        "square" => Ok(Window::Square { side: size_rad }),
        other => Err(invalid("shape", format!("{other:?}"), "'circle' or 'square'")),
    }
}

/// The optional N of an N×N LO sensor from a Python integer.
fn n_sub(obj: Option<&Bound<'_, PyAny>>) -> Result<Option<usize>> {
    match obj {
        None => Ok(None),
        Some(o) => Ok(Some(count("n_sub", o, subaperture::MAX_SUBAPERTURES)?)),
    }
}

/// A square n×n PSD array as (sampling, flat values); the core checks n and dk.
pub(crate) fn psd_grid(psd: &PyReadonlyArray2<'_, f64>, dk: f64) -> Result<(FrequencyGrid, Vec<f64>)> {
    let shape = psd.shape();
    if shape[0] != shape[1] {
        return Err(invalid(
            "psd",
            format!("shape ({}, {})", shape[0], shape[1]),
            "must be a square n×n array",
        ));
    }
    let s = FrequencyGrid::new(shape[0], dk)?;
    Ok((s, psd.as_array().iter().copied().collect()))
}

/// The long-exposure OTF of one PSD at one wavelength (skycov.psf.LongExposure documents it).
#[pyclass(name = "LongExposure", module = "skycov._core", frozen)]
pub struct PyLongExposure {
    inner: LongExposure,
    tilt_variance_nm2: f64,
}

#[pymethods]
impl PyLongExposure {
    #[new]
    #[pyo3(signature = (psd_nm2m2, dk, wavelength_m, telescope, jitter_rad=(0.0, 0.0), remove_tilt=false, n_sub=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        psd_nm2m2: PyReadonlyArray2<'_, f64>,
        dk: f64,
        wavelength_m: f64,
        telescope: &PyTelescope,
        jitter_rad: (f64, f64),
        remove_tilt: bool,
        n_sub: Option<Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let (s, psd) = psd_grid(&psd_nm2m2, dk)?;
        let n_sub = self::n_sub(n_sub.as_ref())?;
        let tel = telescope.inner;
        let (inner, tilt_variance_nm2) = py.detach(|| -> core::Result<_> {
            s.check_psd(&psd)?;
            let pupil = subaperture::pupil_for(&tel, s, n_sub)?;
            let (d_w, removed) = otf::filtered_structure(&psd, &s, tel.diameter_m, remove_tilt)?;
            let le = LongExposure::from_structure(&pupil, &d_w, wavelength_m, [jitter_rad.0, jitter_rad.1])?;
            Ok((le, removed))
        })?;
        Ok(PyLongExposure {
            inner,
            tilt_variance_nm2,
        })
    }
    /// ∫OTF / ∫OTF_diffraction.
    #[getter]
    fn strehl(&self) -> f64 {
        self.inner.strehl()
    }
    /// FWHM of the x and y cuts through the peak (rad).
    fn fwhm_rad(&self, py: Python<'_>) -> Result<(f64, f64)> {
        let [x, y] = py.detach(|| self.inner.fwhm())?;
        Ok((x, y))
    }
    /// Energy fraction in a centred circle (diameter) or square (side) of `size_rad`.
    fn energy_in(&self, py: Python<'_>, size_rad: f64, shape: &str) -> Result<f64> {
        let w = window(shape, size_rad)?;
        Ok(py.detach(|| self.inner.energy_in(w))?)
    }
    /// The PSF image (energy per pixel, row = y, centre at n_pix // 2).
    #[pyo3(signature = (pixel_rad, n_pix, integrate=false))]
    fn psf<'py>(
        &self,
        py: Python<'py>,
        pixel_rad: f64,
        n_pix: Bound<'py, PyAny>,
        integrate: bool,
    ) -> Result<Array2Py<'py>> {
        let n = count("n_pix", &n_pix, core::psf::metrics::MAX_PIXELS)?;
        let img = py.detach(|| self.inner.psf_image(pixel_rad, n, integrate))?;
        Ok(reshape2(img, n, n).into_pyarray(py))
    }
    /// Strehl and square-window energy tables over jitter pairs (σx[a], σy[b]) in rad:
    /// (strehl, energy), each len(σy) × len(σx); energy NaN without `square_side_rad`.
    #[pyo3(signature = (sigma_x_rad, sigma_y_rad, square_side_rad=None))]
    fn jitter_grid<'py>(
        &self,
        py: Python<'py>,
        sigma_x_rad: PyReadonlyArray1<'py, f64>,
        sigma_y_rad: PyReadonlyArray1<'py, f64>,
        square_side_rad: Option<f64>,
    ) -> Result<(Array2Py<'py>, Array2Py<'py>)> {
        let (sx, sy) = (sigma_x_rad.as_slice()?.to_vec(), sigma_y_rad.as_slice()?.to_vec());
        let (st, ee) = py.detach(|| self.inner.jitter_grid(&sx, &sy, square_side_rad))?;
        Ok((
            reshape2(st, sy.len(), sx.len()).into_pyarray(py),
            reshape2(ee, sy.len(), sx.len()).into_pyarray(py),
        ))
    }
    /// The OTF on the n×n spatial grid (ρ = 0 at (n/2, n/2), spacing `dx_m`).
    #[getter]
    fn otf<'py>(&self, py: Python<'py>) -> Array2Py<'py> {
        let n = self.inner.sampling.n;
        reshape2(self.inner.otf.clone(), n, n).into_pyarray(py)
    }
    #[getter]
    fn dx_m(&self) -> f64 {
        self.inner.sampling.dx()
    }
    #[getter]
    fn wavelength_m(&self) -> f64 {
        self.inner.wavelength_m
    }
    /// The PSF's period on the sky λ/dx (rad).
    #[getter]
    fn field_rad(&self) -> f64 {
        self.inner.field_rad()
    }
    /// The removed global Z-tilt variance (nm², two axes; 0 when the tilt was kept).
    #[getter]
    fn tilt_variance_nm2(&self) -> f64 {
        self.tilt_variance_nm2
    }
}

/// Spot metrics for m PSDs (m×n×n) × the wavelengths, the PSDs in parallel with the GIL
/// released: (strehl, fwhm_x_rad, fwhm_y_rad, energy), each m × n_bands.
#[pyfunction]
#[pyo3(signature = (psds_nm2m2, dk, wavelengths_m, telescope, n_sub=None, remove_tilt=true, jitter_rad=None, window_rad=None, window_shape="square"))]
#[allow(clippy::too_many_arguments)]
fn spot_table<'py>(
    py: Python<'py>,
    psds_nm2m2: PyReadonlyArray3<'py, f64>,
    dk: f64,
    wavelengths_m: PyReadonlyArray1<'py, f64>,
    telescope: &PyTelescope,
    n_sub: Option<Bound<'py, PyAny>>,
    remove_tilt: bool,
    jitter_rad: Option<PyReadonlyArray2<'py, f64>>,
    window_rad: Option<f64>,
    window_shape: &str,
) -> Result<(Array2Py<'py>, Array2Py<'py>, Array2Py<'py>, Array2Py<'py>)> {
    let shape = psds_nm2m2.shape();
    let (m, n) = (shape[0], shape[1]);
    if shape[2] != n {
        return Err(invalid(
            "psds",
            format!("shape ({m}, {n}, {})", shape[2]),
            "must be m square n×n PSDs",
        ));
    }
    let s = FrequencyGrid::new(n.max(1), dk)?;
    let flat = psds_nm2m2.as_slice()?;
    let psds: Vec<&[f64]> = flat.chunks(n * n).collect();
    let bands = wavelengths_m.as_slice()?.to_vec();
    let jit: Vec<[f64; 2]> = match &jitter_rad {
        None => Vec::new(),
        Some(j) => {
            if j.shape()[1] != 2 {
                return Err(invalid(
                    "jitter",
                    format!("{} columns", j.shape()[1]),
                    "must be m × 2 (σx, σy)",
                ));
            }
            j.as_array().rows().into_iter().map(|r| [r[0], r[1]]).collect()
        }
    };
    let win = match window_rad {
        None => None,
        Some(size) => Some(window(window_shape, size)?),
    };
    let n_sub = self::n_sub(n_sub.as_ref())?;
    let tel = telescope.inner;
    let rows =
        py.detach(|| subaperture::spot_table(&psds, s, &tel, n_sub, &bands, remove_tilt, &jit, win))?;
    let nb = bands.len();
    let col = |f: &dyn Fn(&subaperture::SpotMetrics) -> f64| {
        reshape2(rows.iter().map(f).collect(), m, nb).into_pyarray(py)
    };
    Ok((
        col(&|r| r.strehl),
        col(&|r| r.fwhm_rad[0]),
        col(&|r| r.fwhm_rad[1]),
        col(&|r| r.energy),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLongExposure>()?;
    m.add_function(wrap_pyfunction!(spot_table, m)?)?;
    Ok(())
}
