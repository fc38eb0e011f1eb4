//! Shack–Hartmann geometry: the Zernike-to-average-slope matrix of the valid sub-apertures.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use skycov_core as core;

use crate::convert::{count, elements, reshape2, Array2Py, MAX_ELEMENTS};
use crate::error::Result;

/// Zernike-to-average-slope matrix: returns (D with shape (2·n_valid, n_modes),
/// sub-apertures with columns ix, iy, x_centre, y_centre, fill; normalised pupil units).
#[pyfunction]
fn slope_matrix<'py>(
    py: Python<'py>,
    n_subapertures: Bound<'py, PyAny>,
    obstruction: f64,
    fill_threshold: f64,
    modes: Vec<u32>,
) -> Result<(Array2Py<'py>, Array2Py<'py>)> {
    let n = count("n_subapertures", &n_subapertures, MAX_ELEMENTS)?;
    elements(
        "n_subapertures",
        n,
        &[2, n, n, modes.len().max(1)],
        "the slope matrix (2·n² × n_modes)",
    )?;
    let nm = modes.len();
    let (d, subs) = py.detach(|| core::wfs::slope_matrix(n, obstruction, fill_threshold, &modes))?;
    let nv = subs.len();
    let table: Vec<f64> = subs
        .iter()
        .flat_map(|s| {
            [
                s.ix as f64,
                s.iy as f64,
                0.5 * (s.x0 + s.x1),
                0.5 * (s.y0 + s.y1),
                s.fill,
            ]
        })
        .collect();
    Ok((
        reshape2(d, 2 * nv, nm).into_pyarray(py),
        reshape2(table, nv, 5).into_pyarray(py),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(slope_matrix, m)?)?;
    Ok(())
}
