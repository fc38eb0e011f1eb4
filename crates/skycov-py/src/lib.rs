//! Thin PyO3 bindings of skycov-core. No physics here: argument conversion, GIL release around
//! long computations, and core errors mapped to `ValueError` (their text names the argument,
//! the value and what is allowed). Angles are radians at this level; the Python package
//! converts the public API's arcseconds.

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skycov_core as core;

fn to_py(e: core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn reshape2(v: Vec<f64>, rows: usize, cols: usize) -> Array2<f64> {
    Array2::from_shape_vec((rows, cols), v).expect("core returns rows·cols values")
}

/// Layered Cn2 profile with von Kármán spectrum (see skycov.Atmosphere for the documented API).
#[pyclass(name = "Atmosphere", module = "skycov._core", frozen)]
#[derive(Clone)]
struct PyAtmosphere {
    inner: core::Atmosphere,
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
    ) -> PyResult<Self> {
        core::Atmosphere::new(
            &heights_m,
            &weights,
            &wind_speed_mps,
            &wind_dir_deg,
            r0_m,
            L0_m,
            zenith_deg,
        )
        .map(|inner| PyAtmosphere { inner })
        .map_err(to_py)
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
    fn r0_at(&self, wavelength_m: f64) -> PyResult<f64> {
        core::error::positive("wavelength_m", wavelength_m).map_err(to_py)?;
        Ok(self.inner.r0_at(wavelength_m))
    }
    fn seeing_arcsec(&self, wavelength_m: f64) -> PyResult<f64> {
        core::error::positive("wavelength_m", wavelength_m).map_err(to_py)?;
        Ok(self.inner.seeing_arcsec(wavelength_m))
    }
    fn seeing_kolmogorov_arcsec(&self, wavelength_m: f64) -> PyResult<f64> {
        core::error::positive("wavelength_m", wavelength_m).map_err(to_py)?;
        Ok(self.inner.seeing_kolmogorov_arcsec(wavelength_m))
    }
    fn theta0_arcsec(&self, wavelength_m: f64) -> PyResult<f64> {
        core::error::positive("wavelength_m", wavelength_m).map_err(to_py)?;
        Ok(self.inner.theta0_arcsec(wavelength_m))
    }
    fn tau0_s(&self, wavelength_m: f64) -> PyResult<f64> {
        core::error::positive("wavelength_m", wavelength_m).map_err(to_py)?;
        Ok(self.inner.tau0_s(wavelength_m))
    }
    fn mean_range_m(&self) -> f64 {
        self.inner.mean_range_m()
    }
    fn mean_wind_mps(&self) -> f64 {
        self.inner.mean_wind_mps()
    }
    /// Phase PSD at 500 nm along the line of sight, rad² m², at frequencies f (cycles/m).
    fn phase_psd<'py>(
        &self,
        py: Python<'py>,
        f: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let f = f.as_slice()?;
        Ok(f.iter()
            .map(|&v| self.inner.phase_psd(v))
            .collect::<Vec<_>>()
            .into_pyarray(py))
    }
}

#[pyclass(name = "Telescope", module = "skycov._core", frozen)]
#[derive(Clone)]
struct PyTelescope {
    inner: core::Telescope,
}

#[pymethods]
impl PyTelescope {
    #[new]
    fn new(diameter_m: f64, obstruction: f64) -> PyResult<Self> {
        core::Telescope::new(diameter_m, obstruction)
            .map(|inner| PyTelescope { inner })
            .map_err(to_py)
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

fn pairs(a: &[f64], name: &str) -> PyResult<Vec<(f64, f64)>> {
    if a.len() % 2 != 0 {
        return Err(PyValueError::new_err(format!(
            "invalid {name}: expected (x, y) pairs"
        )));
    }
    Ok(a.chunks(2).map(|c| (c[0], c[1])).collect())
}

/// Exact covariance matrix (m² OPD) between direction sets given as flat [x0, y0, x1, y1, …]
/// radians; shape (n_a·n_modes, n_b·n_modes).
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
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let da = pairs(&directions_a, "directions_a")?;
    let db = pairs(&directions_b, "directions_b")?;
    let (atm, tel) = (atm.inner.clone(), tel.inner);
    let nm = modes.len();
    let m = py
        .detach(move || {
            let model = core::CovarianceModel::new(&atm, &tel, &modes, source_height_m, source_height_b_m)?;
            model.matrix_exact(&da, &db)
        })
        .map_err(to_py)?;
    Ok(reshape2(m, directions_a.len() / 2 * nm, directions_b.len() / 2 * nm).into_pyarray(py))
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
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (atm, tel) = (atm.inner.clone(), tel.inner);
    let nm = modes.len();
    let m = py
        .detach(move || {
            let model = core::CovarianceModel::new(&atm, &tel, &modes, f64::INFINITY, f64::INFINITY)?;
            let mut out = vec![0.0; nm * nm];
            model.block_exact_displaced(&displacements_m, &mut out)?;
            Ok::<_, core::Error>(out)
        })
        .map_err(to_py)?;
    Ok(reshape2(m, nm, nm).into_pyarray(py))
}

/// Tabulated radial covariance functions for one system (profile, telescope, modes, sources).
#[pyclass(name = "CovarianceTable", module = "skycov._core", frozen)]
struct PyCovarianceTable {
    inner: core::CovarianceTable,
    modes: Vec<u32>,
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
        n_nodes: Option<usize>,
    ) -> PyResult<Self> {
        let (atm, tel) = (atm.inner.clone(), tel.inner);
        let m2 = modes.clone();
        let inner = py
            .detach(move || {
                let model = core::CovarianceModel::new(&atm, &tel, &m2, source_height_m, source_height_b_m)?;
                model.table(max_separation_rad, n_nodes)
            })
            .map_err(to_py)?;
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
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let da = pairs(&directions_a, "directions_a")?;
        let db = pairs(&directions_b, "directions_b")?;
        let nm = self.modes.len();
        let m = py.detach(|| self.inner.matrix(&da, &db)).map_err(to_py)?;
        Ok(reshape2(m, da.len() * nm, db.len() * nm).into_pyarray(py))
    }
    /// Blocks for separation vectors (dx[k], dy[k]) radians: array (N, n_modes, n_modes).
    fn blocks<'py>(
        &self,
        py: Python<'py>,
        dx: PyReadonlyArray1<'py, f64>,
        dy: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let (dx, dy) = (dx.as_slice()?, dy.as_slice()?);
        let nm = self.modes.len();
        let mut out = vec![0.0; dx.len() * nm * nm];
        py.detach(|| self.inner.blocks(dx, dy, &mut out)).map_err(to_py)?;
        Ok(Array3::from_shape_vec((dx.len(), nm, nm), out)
            .expect("sized above")
            .into_pyarray(py))
    }
}

type ArrayPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);
type SeriesPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);
type SeriesTriple<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// Zernike-to-average-slope matrix: returns (D with shape (2·n_valid, n_modes),
/// sub-apertures with columns ix, iy, x_centre, y_centre, fill; normalised pupil units).
#[pyfunction]
fn slope_matrix<'py>(
    py: Python<'py>,
    n_subapertures: usize,
    obstruction: f64,
    fill_threshold: f64,
    modes: Vec<u32>,
) -> PyResult<ArrayPair<'py>> {
    let nm = modes.len();
    let (d, subs) = py
        .detach(|| core::wfs::slope_matrix(n_subapertures, obstruction, fill_threshold, &modes))
        .map_err(to_py)?;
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

#[pyfunction]
fn noll_to_nm(j: u32) -> PyResult<(u32, u32)> {
    let m = core::Mode::from_noll(j).map_err(to_py)?;
    Ok((m.n, m.m))
}

/// Noll index of (n, m); `sine` selects the sin(mθ) member of an m > 0 pair.
#[pyfunction]
#[pyo3(signature = (n, m, sine=false))]
fn nm_to_noll(n: u32, m: u32, sine: bool) -> PyResult<u32> {
    let az = if sine {
        core::zernike::Azimuth::Sin
    } else {
        core::zernike::Azimuth::Cos
    };
    core::zernike::nm_to_noll(n, m, az).map_err(to_py)
}

#[pyfunction]
fn zernike_radial<'py>(
    py: Python<'py>,
    n: u32,
    m: u32,
    rho: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    if m > n || (n - m) % 2 == 1 {
        return Err(PyValueError::new_err(format!(
            "invalid m = {m}: need 0 ≤ m ≤ n and n − m even (n = {n})"
        )));
    }
    let rho = rho.as_slice()?;
    Ok(rho
        .iter()
        .map(|&r| core::zernike::radial(n, m, r))
        .collect::<Vec<_>>()
        .into_pyarray(py))
}

/// Modes on an n_pix × n_pix grid over [−1, 1]²: array (n_modes, n_pix, n_pix).
#[pyfunction]
fn zernike_grid<'py>(
    py: Python<'py>,
    modes: Vec<u32>,
    n_pix: usize,
    obstruction: f64,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    if n_pix == 0 {
        return Err(PyValueError::new_err(
            "invalid n_pix = 0: need at least one pixel",
        ));
    }
    if !(obstruction.is_finite() && (0.0..1.0).contains(&obstruction)) {
        return Err(PyValueError::new_err(format!(
            "invalid obstruction = {obstruction}: must be in [0, 1)"
        )));
    }
    let ms: Vec<core::Mode> = modes
        .iter()
        .map(|&j| core::Mode::from_noll(j))
        .collect::<Result<_, _>>()
        .map_err(to_py)?;
    let v = core::zernike::eval_grid(&ms, n_pix, obstruction);
    Ok(Array3::from_shape_vec((ms.len(), n_pix, n_pix), v)
        .expect("sized")
        .into_pyarray(py))
}

/// Pupil Fourier transform M_j(f, φ) for diameter D (complex array).
#[pyfunction]
fn zernike_ft<'py>(
    py: Python<'py>,
    j: u32,
    f: PyReadonlyArray1<'py, f64>,
    phi: PyReadonlyArray1<'py, f64>,
    diameter_m: f64,
) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
    let mode = core::Mode::from_noll(j).map_err(to_py)?;
    let (f, phi) = (f.as_slice()?, phi.as_slice()?);
    if f.len() != phi.len() {
        return Err(PyValueError::new_err("invalid phi: must have the length of f"));
    }
    let v: Vec<numpy::Complex64> = f
        .iter()
        .zip(phi)
        .map(|(&f, &p)| {
            let (re, im) = core::zernike::fourier_transform(&mode, f, p, diameter_m);
            numpy::Complex64::new(re, im)
        })
        .collect();
    Ok(v.into_pyarray(py))
}

/// Bessel J_n(x) (exposed for tests against scipy).
#[pyfunction]
fn bessel_j<'py>(
    py: Python<'py>,
    n: usize,
    x: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    if n > core::special::BESSEL_MAX_ORDER {
        return Err(PyValueError::new_err(format!(
            "invalid n = {n}: order ≤ {}",
            core::special::BESSEL_MAX_ORDER
        )));
    }
    let x = x.as_slice()?;
    Ok(x.iter()
        .map(|&v| core::special::bessel_j(n, v))
        .collect::<Vec<_>>()
        .into_pyarray(py))
}

fn controller_from(kind: &str, params: &[f64]) -> PyResult<core::control::Controller> {
    use core::control::{ArModel, Controller};
    let need = |n: usize| -> PyResult<()> {
        if params.len() < n {
            Err(PyValueError::new_err(format!(
                "invalid params for {kind}: expected {n} values, got {}",
                params.len()
            )))
        } else {
            Ok(())
        }
    };
    if let Some(inner) = kind.strip_prefix("cascaded:") {
        need(4)?;
        let v = params[0];
        if !(v.is_finite() && v.fract() == 0.0 && (1.0..=3.0).contains(&v)) {
            return Err(PyValueError::new_err(format!(
                "invalid variant = {v}: cascaded handover variants are 1, 2, 3"
            )));
        }
        return Ok(Controller::Cascaded {
            variant: v as u8,
            gamma: params[1],
            g4: params[2],
            g5: params[3],
            instrument: Box::new(controller_from(inner, &params[4..])?),
        });
    }
    Ok(match kind {
        "integrator" => {
            need(2)?;
            Controller::Integrator {
                gain: params[0],
                leak: params[1],
            }
        }
        "di_lead" => {
            need(3)?;
            Controller::DoubleIntegratorLead {
                gain: params[0],
                nu0_hz: params[1],
                a: params[2],
            }
        }
        "lqg" => {
            need(3)?;
            Controller::Lqg {
                noise_var: params[0],
                model: ArModel {
                    noise_var: params[1],
                    coefs: params[2..].to_vec(),
                },
            }
        }
        "double_stage" => {
            need(2)?;
            Controller::DoubleStage {
                g4: params[0],
                g5: params[1],
            }
        }
        _ => {
            return Err(PyValueError::new_err(format!(
                "invalid controller kind {kind:?}: integrator, di_lead, lqg, double_stage, cascaded:<instrument kind>"
            )))
        }
    })
}

/// (low_pass_hz, m4_hz, m4_damping, m5_hz) → mirror model.
fn mirrors_from(m: Option<(f64, f64, f64, f64)>) -> Option<core::control::Mirrors> {
    m.map(|(low_pass_hz, m4_hz, m4_damping, m5_hz)| core::control::Mirrors {
        low_pass_hz,
        m4_hz,
        m4_damping,
        m5_hz,
    })
}

fn complex_array<'py>(py: Python<'py>, v: Vec<faer::c64>) -> Bound<'py, PyArray1<numpy::Complex64>> {
    v.into_iter()
        .map(|c| numpy::Complex64::new(c.re, c.im))
        .collect::<Vec<_>>()
        .into_pyarray(py)
}

/// A tip/tilt loop (skycov.control.Loop documents the API).
#[pyclass(name = "Loop", module = "skycov._core", frozen)]
struct PyLoop {
    inner: core::control::Loop,
}

#[pymethods]
impl PyLoop {
    #[new]
    #[pyo3(signature = (kind, params, frame_rate_hz, delay_frames, mirrors=None))]
    fn new(
        kind: &str,
        params: Vec<f64>,
        frame_rate_hz: f64,
        delay_frames: f64,
        mirrors: Option<(f64, f64, f64, f64)>,
    ) -> PyResult<Self> {
        let c = controller_from(kind, &params)?;
        let m = mirrors_from(mirrors);
        core::control::Loop::new(c, frame_rate_hz, delay_frames, m)
            .map(|inner| PyLoop { inner })
            .map_err(to_py)
    }
    fn open_loop<'py>(
        &self,
        py: Python<'py>,
        f_hz: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
        Ok(complex_array(
            py,
            f_hz.as_slice()?
                .iter()
                .map(|&f| self.inner.open_loop(f))
                .collect(),
        ))
    }
    fn rtf<'py>(
        &self,
        py: Python<'py>,
        f_hz: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
        Ok(complex_array(
            py,
            f_hz.as_slice()?.iter().map(|&f| self.inner.rtf(f)).collect(),
        ))
    }
    fn ntf<'py>(
        &self,
        py: Python<'py>,
        f_hz: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
        Ok(complex_array(
            py,
            f_hz.as_slice()?.iter().map(|&f| self.inner.ntf(f)).collect(),
        ))
    }
    fn noise_propagation(&self, py: Python<'_>) -> PyResult<f64> {
        py.detach(|| self.inner.noise_propagation()).map_err(to_py)
    }
    /// (τ*, residual): the pure delay in [−cap, cap] frames best fitting T = 1 − RTF on `psd`.
    #[pyo3(signature = (f_hz, psd, cap=10.0))]
    fn horizon_frames(
        &self,
        f_hz: PyReadonlyArray1<'_, f64>,
        psd: PyReadonlyArray1<'_, f64>,
        cap: f64,
    ) -> PyResult<(f64, f64)> {
        self.inner
            .horizon_frames(f_hz.as_slice()?, psd.as_slice()?, cap)
            .map_err(to_py)
    }
    /// Low-frequency group delay of the correction T = 1 − RTF, frames.
    fn lag_frames(&self) -> PyResult<f64> {
        self.inner.lag_frames().map_err(to_py)
    }
    /// ∫|RTF|²·PSD; with `advance_frames` > 0, ∫|1 − e^{i2πfΔ}(1 − RTF)|²·PSD (input predicted).
    #[pyo3(signature = (f_hz, psd, advance_frames=0.0))]
    fn residual_variance(
        &self,
        f_hz: PyReadonlyArray1<'_, f64>,
        psd: PyReadonlyArray1<'_, f64>,
        advance_frames: f64,
    ) -> PyResult<f64> {
        self.inner
            .residual_variance_advanced(f_hz.as_slice()?, psd.as_slice()?, advance_frames)
            .map_err(to_py)
    }
    /// (gain_db, gain_hz, phase_deg, phase_hz, modulus, modulus_hz)
    fn margins(&self, py: Python<'_>) -> PyResult<(f64, f64, f64, f64, f64, f64)> {
        let m = py.detach(|| self.inner.margins()).map_err(to_py)?;
        Ok((
            m.gain_db,
            m.gain_hz,
            m.phase_deg,
            m.phase_hz,
            m.modulus,
            m.modulus_hz,
        ))
    }
    fn closed_loop_poles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
        Ok(complex_array(py, self.inner.closed_loop_poles().map_err(to_py)?))
    }
    fn is_stable(&self) -> PyResult<bool> {
        self.inner.is_stable().map_err(to_py)
    }
    /// Closed-loop poles at z = 1 the residual cannot see (drift between two integrators).
    fn neutral_modes(&self) -> PyResult<usize> {
        self.inner.neutral_modes().map_err(to_py)
    }
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        disturbance: PyReadonlyArray1<'py, f64>,
        noise: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<SeriesPair<'py>> {
        let (d, n) = (disturbance.as_slice()?, noise.as_slice()?);
        let (r, u) = py.detach(|| self.inner.simulate(d, n)).map_err(to_py)?;
        Ok((r.into_pyarray(py), u.into_pyarray(py)))
    }
    /// Controller realisation (A, B, C, D).
    fn state_space<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray2<f64>>, Vec<f64>, Vec<f64>, f64) {
        let ss = &self.inner.ss;
        (
            reshape2(ss.a.clone(), ss.n, ss.n).into_pyarray(py),
            ss.b.clone(),
            ss.c.clone(),
            ss.d,
        )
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
    order: usize,
) -> PyResult<(Vec<f64>, f64)> {
    let m = core::control::ArModel::fit(f_hz.as_slice()?, psd.as_slice()?, period_s, order).map_err(to_py)?;
    Ok((m.coefs, m.noise_var))
}

/// Discrete algebraic Riccati equation, control form (as scipy.linalg.solve_discrete_are).
#[pyfunction]
fn solve_dare<'py>(
    py: Python<'py>,
    a: numpy::PyReadonlyArray2<'py, f64>,
    b: numpy::PyReadonlyArray2<'py, f64>,
    q: numpy::PyReadonlyArray2<'py, f64>,
    r: numpy::PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = a.as_array().shape()[0];
    let m = b.as_array().shape()[1];
    let flat = |x: &numpy::PyReadonlyArray2<'py, f64>| -> Vec<f64> { x.as_array().iter().copied().collect() };
    if a.as_array().shape() != [n, n]
        || b.as_array().shape()[0] != n
        || q.as_array().shape() != [n, n]
        || r.as_array().shape() != [m, m]
    {
        return Err(PyValueError::new_err(
            "invalid shapes: A n×n, B n×m, Q n×n, R m×m",
        ));
    }
    let x = core::control::solve_dare(&flat(&a), &flat(&b), &flat(&q), &flat(&r), n, m).map_err(to_py)?;
    Ok(reshape2(x, n, n).into_pyarray(py))
}

/// Frozen-flow tip and tilt PSDs (mas²/Hz, one-sided) and the static-layer variance (mas²).
#[pyfunction]
fn turbulence_tilt<'py>(
    py: Python<'py>,
    atm: &PyAtmosphere,
    tel: &PyTelescope,
    f_hz: PyReadonlyArray1<'py, f64>,
) -> PyResult<(SeriesPair<'py>, f64)> {
    let f = f_hz.as_slice()?;
    let r = py
        .detach(|| core::psd::turbulence_tilt(&atm.inner, &tel.inner, f))
        .map_err(to_py)?;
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
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(core::psd::vibration(f_hz.as_slice()?, f0_hz, rms_mas, damping)
        .map_err(to_py)?
        .into_pyarray(py))
}

/// Validate a tabulated PSD (strictly increasing finite frequencies, finite values ≥ 0).
#[pyfunction]
fn check_psd(name: &str, f_hz: PyReadonlyArray1<'_, f64>, psd: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
    core::psd::check_psd(name, f_hz.as_slice()?, psd.as_slice()?).map_err(to_py)
}

fn controller_spec(c: &core::control::Controller) -> (&'static str, Vec<f64>) {
    use core::control::Controller;
    match c {
        Controller::Integrator { gain, leak } => ("integrator", vec![*gain, *leak]),
        Controller::DoubleIntegratorLead { gain, nu0_hz, a } => ("di_lead", vec![*gain, *nu0_hz, *a]),
        Controller::Lqg { model, noise_var } => {
            let mut v = vec![*noise_var, model.noise_var];
            v.extend(&model.coefs);
            ("lqg", v)
        }
        Controller::DoubleStage { g4, g5 } => ("double_stage", vec![*g4, *g5]),
        Controller::Cascaded {
            variant,
            gamma,
            instrument,
            g4,
            g5,
        } => {
            let (ik, ip) = controller_spec(instrument);
            let kind = match ik {
                "integrator" => "cascaded:integrator",
                "di_lead" => "cascaded:di_lead",
                _ => "cascaded:lqg",
            };
            let mut v = vec![f64::from(*variant), *gamma, *g4, *g5];
            v.extend(ip);
            (kind, v)
        }
    }
}

type TuneOut = (
    (&'static str, Vec<f64>),
    (f64, f64, f64),
    (f64, f64, f64, f64, f64, f64),
);

/// Tune a controller kind for a disturbance PSD and noise variance under margin constraints:
/// returns ((kind, params), (residual_var, noise_propagation, total_var), margins).
#[pyfunction]
#[pyo3(signature = (kind, params, f_hz, psd, noise_var, frame_rate_hz, delay_frames, mirrors, min_gain_margin_db, min_phase_margin_deg))]
#[allow(clippy::too_many_arguments)]
fn tune(
    py: Python<'_>,
    kind: &str,
    params: Vec<f64>,
    f_hz: PyReadonlyArray1<'_, f64>,
    psd: PyReadonlyArray1<'_, f64>,
    noise_var: f64,
    frame_rate_hz: f64,
    delay_frames: f64,
    mirrors: Option<(f64, f64, f64, f64)>,
    min_gain_margin_db: f64,
    min_phase_margin_deg: f64,
) -> PyResult<TuneOut> {
    let template = controller_from(kind, &params)?;
    let (f, p) = (f_hz.as_slice()?, psd.as_slice()?);
    let mirrors = mirrors_from(mirrors);
    let problem = core::control::TuneProblem {
        f_hz: f,
        psd: p,
        noise_var,
        frame_rate_hz,
        delay_frames,
        mirrors,
        min_gain_margin_db,
        min_phase_margin_deg,
    };
    let t = py
        .detach(|| core::control::tune(&template, &problem))
        .map_err(to_py)?;
    let m = t.margins;
    Ok((
        controller_spec(&t.controller),
        (t.residual_var, t.noise_propagation, t.total_var),
        (
            m.gain_db,
            m.gain_hz,
            m.phase_deg,
            m.phase_hz,
            m.modulus,
            m.modulus_hz,
        ),
    ))
}

/// M1-3 off-load transient series (see skycov.psd.offload_transient).
#[pyfunction]
fn offload_transient<'py>(
    py: Python<'py>,
    n: usize,
    frame_rate_hz: f64,
    amplitude: f64,
    rise_s: f64,
    period_s: f64,
    start_s: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(
        core::control::offload_transient(n, frame_rate_hz, amplitude, rise_s, period_s, start_s)
            .map_err(to_py)?
            .into_pyarray(py),
    )
}

/// Gaussian time series with a one-sided PSD (see skycov.psd.timeseries).
#[pyfunction]
fn psd_timeseries<'py>(
    py: Python<'py>,
    f_hz: PyReadonlyArray1<'py, f64>,
    psd: PyReadonlyArray1<'py, f64>,
    frame_rate_hz: f64,
    n: usize,
    seed: u64,
    frame_average: bool,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (f, p) = (f_hz.as_slice()?, psd.as_slice()?);
    let x = py
        .detach(|| core::psd::timeseries(f, p, frame_rate_hz, n, seed, frame_average))
        .map_err(to_py)?;
    Ok(x.into_pyarray(py))
}

/// Prepared controller tables (see skycov.control.ControllerTable).
#[pyclass(name = "ControllerTable", module = "skycov._core", frozen)]
struct PyControllerTable {
    inner: core::control::ControllerTable,
}

#[pymethods]
impl PyControllerTable {
    #[new]
    #[pyo3(signature = (kind, params, f_hz, psd, frame_rates_hz, delay_frames, mirrors, min_gain_margin_db, min_phase_margin_deg, noise_min, noise_max, n_noise))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        kind: &str,
        params: Vec<f64>,
        f_hz: PyReadonlyArray1<'_, f64>,
        psd: PyReadonlyArray1<'_, f64>,
        frame_rates_hz: Vec<f64>,
        delay_frames: f64,
        mirrors: Option<(f64, f64, f64, f64)>,
        min_gain_margin_db: f64,
        min_phase_margin_deg: f64,
        noise_min: f64,
        noise_max: f64,
        n_noise: usize,
    ) -> PyResult<Self> {
        let template = controller_from(kind, &params)?;
        let (f, p) = (f_hz.as_slice()?, psd.as_slice()?);
        let mirrors = mirrors_from(mirrors);
        let inner = py
            .detach(|| {
                core::control::ControllerTable::build(
                    &template,
                    f,
                    p,
                    &frame_rates_hz,
                    delay_frames,
                    mirrors,
                    min_gain_margin_db,
                    min_phase_margin_deg,
                    noise_min,
                    noise_max,
                    n_noise,
                )
            })
            .map_err(to_py)?;
        Ok(PyControllerTable { inner })
    }
    #[getter]
    fn frame_rates_hz(&self) -> Vec<f64> {
        self.inner.frame_rates_hz.clone()
    }
    #[getter]
    fn noise_nodes(&self) -> Vec<f64> {
        (0..self.inner.n_noise)
            .map(|k| self.inner.noise_node(k))
            .collect()
    }
    fn lookup(&self, rate: usize, noise_var: f64) -> PyResult<(f64, f64, f64)> {
        self.check_rate(rate)?;
        Ok(self.inner.lookup(rate, noise_var))
    }
    /// Vectorised look-up: arrays of rate indices and noise variances → (total, residual, npc).
    fn lookup_many<'py>(
        &self,
        py: Python<'py>,
        rate: PyReadonlyArray1<'py, i64>,
        noise_var: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<SeriesTriple<'py>> {
        let (r, n) = (rate.as_slice()?, noise_var.as_slice()?);
        if r.len() != n.len() {
            return Err(PyValueError::new_err(
                "invalid noise_var: must have the length of rate",
            ));
        }
        let nr = self.inner.frame_rates_hz.len() as i64;
        if let Some(bad) = r.iter().find(|&&x| x < 0 || x >= nr) {
            return Err(PyValueError::new_err(format!(
                "invalid rate index {bad}: 0 ≤ rate < {nr}"
            )));
        }
        let mut t = Vec::with_capacity(r.len());
        let mut re = Vec::with_capacity(r.len());
        let mut p = Vec::with_capacity(r.len());
        for (&ri, &ni) in r.iter().zip(n) {
            let (a, b, c) = self.inner.lookup(ri as usize, ni);
            t.push(a);
            re.push(b);
            p.push(c);
        }
        Ok((t.into_pyarray(py), re.into_pyarray(py), p.into_pyarray(py)))
    }
    /// A copy with every node's residual split over the disturbance components (PSDs on f_hz);
    /// `turbulence` (the atmosphere's index) books the first-order lag at each node's horizon.
    #[pyo3(signature = (f_hz, components, delay_frames, mirrors, turbulence=None))]
    fn with_components(
        &self,
        py: Python<'_>,
        f_hz: PyReadonlyArray1<'_, f64>,
        components: Vec<PyReadonlyArray1<'_, f64>>,
        delay_frames: f64,
        mirrors: Option<(f64, f64, f64, f64)>,
        turbulence: Option<usize>,
    ) -> PyResult<Self> {
        let f = f_hz.as_slice()?.to_vec();
        let comps: Vec<Vec<f64>> = components
            .iter()
            .map(|c| c.as_slice().map(|s| s.to_vec()))
            .collect::<Result<_, _>>()?;
        let t = self.inner.clone();
        let mir = mirrors_from(mirrors);
        let inner = py
            .detach(move || match turbulence {
                Some(c) => t.with_turbulence_horizon(&f, &comps, c, delay_frames, mir),
                None => t.with_components(&f, &comps, delay_frames, mir),
            })
            .map_err(to_py)?;
        Ok(PyControllerTable { inner })
    }
    /// (kind, params) of the controller chosen at (rate, noise_var), or None if infeasible.
    fn controller(&self, rate: usize, noise_var: f64) -> PyResult<Option<(&'static str, Vec<f64>)>> {
        self.check_rate(rate)?;
        Ok(self.inner.controller(rate, noise_var).map(controller_spec))
    }
}

impl PyControllerTable {
    fn check_rate(&self, rate: usize) -> PyResult<()> {
        let nr = self.inner.frame_rates_hz.len();
        if rate >= nr {
            return Err(PyValueError::new_err(format!(
                "invalid rate index {rate}: 0 ≤ rate < {nr}"
            )));
        }
        Ok(())
    }
}

#[pyfunction]
fn vk_constant() -> f64 {
    core::atmosphere::vk_constant()
}

fn centroider_from(name: &str, window_px: u32) -> PyResult<core::noise::Centroider> {
    match name {
        "quad_cell" => Ok(core::noise::Centroider::QuadCell),
        "cog" => Ok(core::noise::Centroider::Cog { window_px }),
        other => Err(PyValueError::new_err(format!(
            "invalid centroider = {other:?}: 'quad_cell' or 'cog'"
        ))),
    }
}

/// The asterism kernel's prepared system (see skycov.System for the documented API).
#[pyclass(name = "PreparedSystem", module = "skycov._core", frozen)]
struct PyPreparedSystem {
    inner: core::budget::System,
}

type StarArrays<'py> = (
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray1<'py, f64>,
);

fn stars_from(a: &StarArrays<'_>) -> PyResult<Vec<core::budget::Star>> {
    let (x, y, flux, strehl, core_fwhm, halo) = (
        a.0.as_slice()?,
        a.1.as_slice()?,
        a.2.as_slice()?,
        a.3.as_slice()?,
        a.4.as_slice()?,
        a.5.as_slice()?,
    );
    let n = x.len();
    for (name, v) in [
        ("y", y),
        ("flux", flux),
        ("strehl", strehl),
        ("core_fwhm", core_fwhm),
        ("halo_fwhm", halo),
    ] {
        if v.len() != n {
            return Err(PyValueError::new_err(format!(
                "invalid {name}: {} values, expected {n} (one per star)",
                v.len()
            )));
        }
    }
    Ok((0..n)
        .map(|i| core::budget::Star {
            x: x[i],
            y: y[i],
            flux_e_per_s: flux[i],
            spot: core::noise::Spot {
                strehl: strehl[i],
                core_fwhm: core_fwhm[i],
                halo_fwhm: halo[i],
            },
        })
        .collect())
}

/// One per-asterism number of a [`core::budget::Budget`].
type BudgetField<'a> = dyn Fn(&core::budget::Budget) -> f64 + 'a;

fn budget_dict<'py>(
    py: Python<'py>,
    b: &[core::budget::Budget],
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let d = pyo3::types::PyDict::new(py);
    let col = |f: &BudgetField<'_>| -> Vec<f64> { b.iter().map(f).collect() };
    let icol =
        |f: &dyn Fn(&core::budget::Budget) -> usize| -> Vec<i64> { b.iter().map(|x| f(x) as i64).collect() };
    d.set_item(
        "valid",
        b.iter().map(|x| x.valid).collect::<Vec<bool>>().into_pyarray(py),
    )?;
    d.set_item("rate_index", icol(&|x| x.rate).into_pyarray(py))?;
    d.set_item("n_used", icol(&|x| x.n_used).into_pyarray(py))?;
    for (a, ax) in ["x", "y"].iter().enumerate() {
        d.set_item(format!("node_{ax}"), icol(&|x| x.nodes[a]).into_pyarray(py))?;
        let terms: [(&str, &BudgetField<'_>); 6] = [
            ("tomography", &|x| x.tomography[a]),
            ("noise", &|x| x.noise[a]),
            ("atmosphere", &|x| x.atmosphere[a]),
            ("windshake", &|x| x.windshake[a]),
            ("vibration", &|x| x.vibration[a]),
            ("horizon_s", &|x| x.horizon_s[a]),
        ];
        for (name, f) in terms {
            d.set_item(format!("{name}_{ax}"), col(f).into_pyarray(py))?;
        }
    }
    Ok(d)
}

#[pymethods]
impl PyPreparedSystem {
    #[new]
    #[pyo3(signature = (diameter_m, covariance, table_x, table_y, centroider, window_px, pixel_scale_rad, read_noise_e, excess_noise, aliasing_var, slope_matrix, background_e_per_s, snr_min, reconstructor, vdm_altitude_m, open_loop, wind=None, predict=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        diameter_m: f64,
        covariance: &PyCovarianceTable,
        table_x: &PyControllerTable,
        table_y: &PyControllerTable,
        centroider: &str,
        window_px: u32,
        pixel_scale_rad: f64,
        read_noise_e: f64,
        excess_noise: f64,
        aliasing_var: f64,
        slope_matrix: Vec<f64>,
        background_e_per_s: f64,
        snr_min: f64,
        reconstructor: &str,
        vdm_altitude_m: f64,
        open_loop: [[f64; 3]; 2],
        wind: Option<Vec<(f64, f64)>>,
        predict: bool,
    ) -> PyResult<Self> {
        use core::tomography::Reconstructor;
        let centroider = centroider_from(centroider, window_px)?;
        let reconstructor = match reconstructor {
            "mmse" => Reconstructor::Mmse,
            "glao" => Reconstructor::GlaoAverage,
            "virtual_dm" => Reconstructor::VirtualDm {
                altitude_m: vdm_altitude_m,
            },
            other => {
                return Err(PyValueError::new_err(format!(
                    "invalid reconstructor = {other:?}: 'mmse', 'glao' or 'virtual_dm'"
                )))
            }
        };
        let detector = core::noise::Detector {
            centroider,
            pixel_scale: pixel_scale_rad,
            read_noise_e,
            excess_noise,
            aliasing_var,
        };
        let n_modes = covariance.modes.len();
        let (sensor, tilt) = core::budget::Sensor::new(
            detector,
            &slope_matrix,
            n_modes,
            diameter_m,
            background_e_per_s,
            snr_min,
        )
        .map_err(to_py)?;
        // loop-horizon bookkeeping (and temporal prediction): the science–star covariances
        // over the horizons of the tables' nodes, from the wind (vx, vy) per profile layer
        let horizon = match wind {
            None => None,
            Some(wind) => {
                let model = covariance.inner.model().clone();
                let smax = covariance.inner.max_separation();
                let (ax, bx) = table_x.inner.horizon_range_s();
                let (ay, by) = table_y.inner.horizon_range_s();
                Some(
                    py.detach(move || model.predicted_cross_table(&wind, ax.min(ay), bx.max(by), smax, None))
                        .map_err(to_py)?,
                )
            }
        };
        let inner = core::budget::System {
            diameter_m,
            covariance: covariance.inner.clone(),
            sensor,
            tables: [table_x.inner.clone(), table_y.inner.clone()],
            reconstructor,
            tilt,
            open_loop,
            horizon,
            predict,
        };
        inner.check().map_err(to_py)?;
        Ok(PyPreparedSystem { inner })
    }
    #[getter]
    fn frame_rates_hz(&self) -> Vec<f64> {
        self.inner.frame_rates_hz().to_vec()
    }
    /// One asterism: (budget dict of length-1 arrays, per-star (photons, snr, sigma_rad, usable)).
    #[allow(clippy::type_complexity)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        science: (f64, f64),
    ) -> PyResult<(
        Bound<'py, pyo3::types::PyDict>,
        (Vec<f64>, Vec<f64>, Vec<f64>, Vec<bool>),
    )> {
        let st = stars_from(&stars)?;
        let mut reports = Vec::new();
        let b = py
            .detach(|| {
                let mut sc = core::budget::Scratch::default();
                self.inner.evaluate(&st, science, &mut sc, Some(&mut reports))
            })
            .map_err(to_py)?;
        let rep = (
            reports.iter().map(|r| r.photons_per_subap_frame).collect(),
            reports.iter().map(|r| r.snr).collect(),
            reports.iter().map(|r| r.sigma_rad).collect(),
            reports.iter().map(|r| r.usable).collect(),
        );
        Ok((budget_dict(py, &[b])?, rep))
    }
    /// Many asterisms (CSR: offsets, star indices), one science direction or one per asterism.
    fn evaluate_batch<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        offsets: PyReadonlyArray1<'py, i64>,
        indices: PyReadonlyArray1<'py, i64>,
        science_x: PyReadonlyArray1<'py, f64>,
        science_y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let st = stars_from(&stars)?;
        let off = offsets.as_slice()?;
        let idx = indices.as_slice()?;
        if let Some(bad) = off.iter().chain(idx).find(|&&v| v < 0 || v > u32::MAX as i64) {
            return Err(PyValueError::new_err(format!(
                "invalid offsets/indices value {bad}: must be in [0, 2³²)"
            )));
        }
        let off: Vec<usize> = off.iter().map(|&v| v as usize).collect();
        let idx: Vec<u32> = idx.iter().map(|&v| v as u32).collect();
        let (sx, sy) = (science_x.as_slice()?, science_y.as_slice()?);
        if sx.len() != sy.len() {
            return Err(PyValueError::new_err(
                "invalid science_y: must have the length of science_x",
            ));
        }
        let sci: Vec<(f64, f64)> = sx.iter().zip(sy).map(|(&a, &b)| (a, b)).collect();
        let out = py
            .detach(|| self.inner.evaluate_batch(&st, &off, &idx, &sci))
            .map_err(to_py)?;
        budget_dict(py, &out)
    }
    /// Best asterism per field (CSR offsets over the stars): budget columns plus best_stars
    /// (n_fields × 4, −1 pads), n_ngs, n_stars (after keep-out merging), n_usable.
    #[allow(clippy::too_many_arguments)]
    fn search_fields<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        offsets: PyReadonlyArray1<'py, i64>,
        science: (f64, f64),
        keepout_rad: f64,
        max_stars: usize,
        max_ngs: usize,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let st = stars_from(&stars)?;
        let off = offsets.as_slice()?;
        if let Some(bad) = off.iter().find(|&&v| v < 0) {
            return Err(PyValueError::new_err(format!(
                "invalid offsets value {bad}: must be ≥ 0"
            )));
        }
        let off: Vec<usize> = off.iter().map(|&v| v as usize).collect();
        let cfg = core::search::SearchConfig {
            keepout: keepout_rad,
            max_stars,
            max_ngs,
        };
        let out = py
            .detach(|| self.inner.search_fields(&st, &off, science, &cfg))
            .map_err(to_py)?;
        let budgets: Vec<core::budget::Budget> = out.iter().map(|f| f.budget).collect();
        let d = budget_dict(py, &budgets)?;
        let n = out.len();
        let mut best = Vec::with_capacity(4 * n);
        for f in &out {
            best.extend(f.stars.iter().map(|&i| if i == u32::MAX { -1 } else { i as i64 }));
        }
        let best = Array2::from_shape_vec((n, 4), best).expect("n × 4");
        d.set_item("best_stars", best.into_pyarray(py))?;
        let ints = |g: &dyn Fn(&core::search::FieldResult) -> usize| -> Vec<i64> {
            out.iter().map(|f| g(f) as i64).collect()
        };
        d.set_item("n_ngs", ints(&|f| f.n_ngs).into_pyarray(py))?;
        d.set_item("n_stars", ints(&|f| f.n_stars).into_pyarray(py))?;
        d.set_item("n_usable", ints(&|f| f.n_usable).into_pyarray(py))?;
        Ok(d)
    }
    /// (kind, params) of a table node's controller for axis 0 (tip) or 1 (tilt).
    fn node_controller(&self, axis: usize, node: usize) -> PyResult<Option<(&'static str, Vec<f64>)>> {
        let t =
            self.inner.tables.get(axis).ok_or_else(|| {
                PyValueError::new_err(format!("invalid axis = {axis}: 0 (tip) or 1 (tilt)"))
            })?;
        if node >= t.frame_rates_hz.len() * t.n_noise {
            return Err(PyValueError::new_err(format!("invalid node = {node}")));
        }
        Ok(t.node_controller(node).map(controller_spec))
    }
}

/// Error terms (aniso[2], noise[2]) and reconstructor (2 × nm) of a linear tip/tilt estimate:
/// MMSE when `r` is None, else the given reconstructor (see skycov-core tomography).
#[pyfunction]
#[pyo3(signature = (cxx, cyx, cyy, noise, h=None, r=None))]
#[allow(clippy::type_complexity)]
fn tomography_terms<'py>(
    py: Python<'py>,
    cxx: numpy::PyReadonlyArray2<'py, f64>,
    cyx: numpy::PyReadonlyArray2<'py, f64>,
    cyy: numpy::PyReadonlyArray2<'py, f64>,
    noise: numpy::PyReadonlyArray2<'py, f64>,
    h: Option<numpy::PyReadonlyArray2<'py, f64>>,
    r: Option<numpy::PyReadonlyArray2<'py, f64>>,
) -> PyResult<(([f64; 2], [f64; 2]), Bound<'py, PyArray2<f64>>)> {
    let flat = |x: &numpy::PyReadonlyArray2<'py, f64>| -> Vec<f64> { x.as_array().iter().copied().collect() };
    let nx = cxx.as_array().shape()[0];
    let nm = noise.as_array().shape()[0];
    let (c, y, yy, n) = (flat(&cxx), flat(&cyx), flat(&cyy), flat(&noise));
    let hv = h.as_ref().map(flat);
    let p = core::tomography::Problem {
        nx,
        nm,
        cxx: &c,
        cyx: &y,
        cyy: &yy,
        h: hv.as_deref(),
        noise: &n,
    };
    let mut ws = core::tomography::Workspace::default();
    let (t, rec) = match r {
        None => {
            let t = p.mmse_terms(&mut ws).map_err(to_py)?;
            (t, ws.r[..2 * nm].to_vec())
        }
        Some(r) => {
            let rv = flat(&r);
            (p.assess(&rv, &mut ws).map_err(to_py)?, rv)
        }
    };
    Ok(((t.aniso, t.noise), reshape2(rec, 2, nm).into_pyarray(py)))
}

/// GLAO-average ("glao") or two-layer virtual-DM ("virtual_dm") reconstructor (2 × 2K) from
/// the stars' tip/tilt estimates: directions (rad), their 2×2 noise covariances (flat, m²).
#[pyfunction]
fn tilt_reconstructor<'py>(
    py: Python<'py>,
    kind: &str,
    directions: Vec<(f64, f64)>,
    tilt_noise: Vec<[f64; 4]>,
    science: (f64, f64),
    pupil_radius_m: f64,
    altitude_m: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    use core::tomography::Reconstructor;
    let kind = match kind {
        "glao" => Reconstructor::GlaoAverage,
        "virtual_dm" => Reconstructor::VirtualDm { altitude_m },
        other => {
            return Err(PyValueError::new_err(format!(
                "invalid kind = {other:?}: 'glao' or 'virtual_dm'"
            )))
        }
    };
    if directions.len() != tilt_noise.len() {
        return Err(PyValueError::new_err(
            "invalid tilt_noise: one 2×2 covariance per direction",
        ));
    }
    let eye = [1.0, 0.0, 0.0, 1.0];
    let stars: Vec<core::tomography::StarTilt> = directions
        .iter()
        .zip(&tilt_noise)
        .map(|(&dir, &n)| core::tomography::StarTilt {
            dir,
            extract: &eye,
            tilt_noise: n,
        })
        .collect();
    let mut r = Vec::new();
    core::tomography::tilt_reconstructor(kind, &stars, science, pupil_radius_m, &mut r).map_err(to_py)?;
    let k = directions.len();
    Ok(reshape2(r, 2, 2 * k).into_pyarray(py))
}

/// Slope noise variance (rad² per axis) and SNR of one sub-aperture for arrays of photon
/// counts and spots (see skycov-core noise).
#[pyfunction]
#[pyo3(signature = (centroider, window_px, pixel_scale_rad, read_noise_e, excess_noise, aliasing_var, n_ph, background_e, strehl, core_fwhm_rad, halo_fwhm_rad))]
#[allow(clippy::too_many_arguments)]
fn slope_noise<'py>(
    py: Python<'py>,
    centroider: &str,
    window_px: u32,
    pixel_scale_rad: f64,
    read_noise_e: f64,
    excess_noise: f64,
    aliasing_var: f64,
    n_ph: PyReadonlyArray1<'py, f64>,
    background_e: f64,
    strehl: f64,
    core_fwhm_rad: f64,
    halo_fwhm_rad: f64,
) -> PyResult<SeriesPair<'py>> {
    use core::noise::{Detector, Spot};
    let centroider = centroider_from(centroider, window_px)?;
    let det = Detector {
        centroider,
        pixel_scale: pixel_scale_rad,
        read_noise_e,
        excess_noise,
        aliasing_var,
    };
    det.check().map_err(to_py)?;
    let spot = Spot {
        strehl,
        core_fwhm: core_fwhm_rad,
        halo_fwhm: halo_fwhm_rad,
    };
    let (v, s): (Vec<f64>, Vec<f64>) = n_ph
        .as_slice()?
        .iter()
        .map(|&n| {
            let r = det.slope_noise(n, background_e, &spot);
            (r.var, r.snr)
        })
        .unzip();
    Ok((v.into_pyarray(py), s.into_pyarray(py)))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyAtmosphere>()?;
    m.add_class::<PyTelescope>()?;
    m.add_class::<PyCovarianceTable>()?;
    m.add_function(wrap_pyfunction!(zernike_covariance_exact, m)?)?;
    m.add_function(wrap_pyfunction!(slope_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(noll_to_nm, m)?)?;
    m.add_function(wrap_pyfunction!(nm_to_noll, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_radial, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_grid, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_ft, m)?)?;
    m.add_function(wrap_pyfunction!(bessel_j, m)?)?;
    m.add_function(wrap_pyfunction!(vk_constant, m)?)?;
    m.add_class::<PyLoop>()?;
    m.add_function(wrap_pyfunction!(ar_fit, m)?)?;
    m.add_function(wrap_pyfunction!(solve_dare, m)?)?;
    m.add_function(wrap_pyfunction!(turbulence_tilt, m)?)?;
    m.add_function(wrap_pyfunction!(vibration, m)?)?;
    m.add_function(wrap_pyfunction!(check_psd, m)?)?;
    m.add_function(wrap_pyfunction!(tune, m)?)?;
    m.add_function(wrap_pyfunction!(offload_transient, m)?)?;
    m.add_function(wrap_pyfunction!(psd_timeseries, m)?)?;
    m.add_class::<PyControllerTable>()?;
    m.add_class::<PyPreparedSystem>()?;
    m.add_function(wrap_pyfunction!(tomography_terms, m)?)?;
    m.add_function(wrap_pyfunction!(tilt_reconstructor, m)?)?;
    m.add_function(wrap_pyfunction!(slope_noise, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_covariance_displaced, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
