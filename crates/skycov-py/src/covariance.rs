//! Zernike covariances of the turbulence between directions: exact matrices, frozen-flow
//! displaced blocks and the tabulated radial functions the kernel reads.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use skycov_core as core;

use crate::atmosphere::{PyAtmosphere, PyTelescope};
use crate::convert::{
    chunked, count, directions, interruptible, reshape2, reshape3, Array2Py, Array3Py, MAX_ELEMENTS,
};
use crate::error::Result;

/// Exact covariance matrix (m² OPD) between direction sets given as flat [x0, y0, x1, y1, …]
/// radians; shape (n_a·n_modes, n_b·n_modes). Computed in chunks of directions_a (Ctrl-C is
/// seen between chunks).
#[pyfunction]
#[pyo3(signature = (atm, tel, modes, directions_a, directions_b, source_height_m, source_height_b_m))]
#[allow(clippy::too_many_arguments)]
fn zernike_covariance_exact<'py>(
    py: Python<'py>,
    atm: &PyAtmosphere,
    tel: &PyTelescope,
    modes: Vec<u32>,
    directions_a: Vec<f64>,
    directions_b: Vec<f64>,
    source_height_m: f64,
    source_height_b_m: f64,
) -> Result<Array2Py<'py>> {
    let da = directions("directions_a", &directions_a)?;
    let db = directions("directions_b", &directions_b)?;
    let nm = modes.len();
    let model = py.detach(|| {
        core::CovarianceModel::new(&atm.inner, &tel.inner, &modes, source_height_m, source_height_b_m)
    })?;
    // Directions of A are checked whole first, so an error names its index in the whole set
    // (the chunks below see slices); the empty B only stops the call after that check.
    if let Err(e @ core::Error::InvalidArgument { .. }) = model.matrix_exact(&da, &[]) {
        let core::Error::InvalidArgument { name, .. } = &e;
        if name.starts_with("directions_a") {
            return Err(e.into());
        }
    }
    let m = match farthest_from_b(&da, &db) {
        // the quadrature is set by the largest separation of the call (CovarianceModel::
        // prepare): each chunk carries the direction of A that reaches it, so every chunk
        // integrates on the same grid and the rows equal one unchunked call, bit for bit
        Some(star) => chunked(py, da.len(), |r| {
            let mut chunk = da[r.clone()].to_vec();
            chunk.push(da[star]);
            let mut rows = model.matrix_exact(&chunk, &db)?;
            rows.truncate(r.len() * nm * db.len() * nm);
            Ok(rows)
        })?,
        None => py.detach(|| model.matrix_exact(&da, &db))?,
    };
    Ok(reshape2(m, da.len() * nm, db.len() * nm).into_pyarray(py))
}

/// Index of the direction of A farthest from any direction of B (None if a set is empty).
fn farthest_from_b(da: &[(f64, f64)], db: &[(f64, f64)]) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, a) in da.iter().enumerate() {
        let s = db
            .iter()
            .map(|b| (b.0 - a.0).hypot(b.1 - a.1))
            .fold(f64::NEG_INFINITY, f64::max);
        if best.is_none_or(|(_, m)| s > m) {
            best = Some((i, s));
        }
    }
    best.filter(|_| !db.is_empty()).map(|(i, _)| i)
}

/// Exact natural-star covariance block with one footprint displacement (metres) per profile
/// layer: temporal prediction under frozen flow (see CovarianceModel::block_exact_displaced).
#[pyfunction]
fn zernike_covariance_displaced<'py>(
    py: Python<'py>,
    atm: &PyAtmosphere,
    tel: &PyTelescope,
    modes: Vec<u32>,
    displacements_m: Vec<(f64, f64)>,
) -> Result<Array2Py<'py>> {
    let nm = modes.len();
    let m = py.detach(|| {
        let model = core::CovarianceModel::new(&atm.inner, &tel.inner, &modes, f64::INFINITY, f64::INFINITY)?;
        let mut out = vec![0.0; nm * nm];
        model.block_exact_displaced(&displacements_m, &mut out)?;
        Ok::<_, core::Error>(out)
    })?;
    Ok(reshape2(m, nm, nm).into_pyarray(py))
}

/// Tabulated radial covariance functions for one system (profile, telescope, modes, sources).
#[pyclass(name = "CovarianceTable", module = "skycov._core", frozen)]
pub struct PyCovarianceTable {
    pub inner: core::CovarianceTable,
    pub modes: Vec<u32>,
}

#[pymethods]
impl PyCovarianceTable {
    #[new]
    #[pyo3(signature = (atm, tel, modes, max_separation_rad, source_height_m, source_height_b_m, n_nodes=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        atm: &PyAtmosphere,
        tel: &PyTelescope,
        modes: Vec<u32>,
        max_separation_rad: f64,
        source_height_m: f64,
        source_height_b_m: f64,
        n_nodes: Option<Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let n_nodes = n_nodes.map(|n| count("n_nodes", &n, MAX_ELEMENTS)).transpose()?;
        // seconds for a wide field: Ctrl-C stops it
        let inner = interruptible(py, |cancel| {
            let model = core::CovarianceModel::new(
                &atm.inner,
                &tel.inner,
                &modes,
                source_height_m,
                source_height_b_m,
            )?;
            model.table_interruptible(max_separation_rad, n_nodes, cancel)
        })?;
        Ok(PyCovarianceTable { inner, modes })
    }
    #[getter]
    fn modes(&self) -> Vec<u32> {
        self.modes.clone()
    }
    #[getter]
    fn max_separation_rad(&self) -> f64 {
        self.inner.max_separation()
    }
    #[getter]
    fn n_nodes(&self) -> usize {
        self.inner.n_nodes()
    }
    /// Matrix between direction sets (flat [x0, y0, …] radians).
    fn matrix<'py>(
        &self,
        py: Python<'py>,
        directions_a: Vec<f64>,
        directions_b: Vec<f64>,
    ) -> Result<Array2Py<'py>> {
        let da = directions("directions_a", &directions_a)?;
        let db = directions("directions_b", &directions_b)?;
        let nm = self.modes.len();
        let m = py.detach(|| self.inner.matrix(&da, &db))?;
        Ok(reshape2(m, da.len() * nm, db.len() * nm).into_pyarray(py))
    }
    /// Blocks for separation vectors (dx[k], dy[k]) radians: array (N, n_modes, n_modes).
    fn blocks<'py>(
        &self,
        py: Python<'py>,
        dx: PyReadonlyArray1<'py, f64>,
        dy: PyReadonlyArray1<'py, f64>,
    ) -> Result<Array3Py<'py>> {
        let (dx, dy) = (dx.as_slice()?, dy.as_slice()?);
        let nm = self.modes.len();
        let mut out = vec![0.0; dx.len() * nm * nm];
        py.detach(|| self.inner.blocks(dx, dy, &mut out))?;
        Ok(reshape3(out, (dx.len(), nm, nm)).into_pyarray(py))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCovarianceTable>()?;
    m.add_function(wrap_pyfunction!(zernike_covariance_exact, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_covariance_displaced, m)?)?;
    Ok(())
}
