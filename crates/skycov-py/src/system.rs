//! The asterism kernel's prepared system (core `budget::PreparedSystem`), built in one core
//! call from the typed inputs of `prepare.rs`: one asterism, batches of asterisms, and the
//! best-asterism search per field, each as budget columns; getters for the tables the Python
//! side reads.

use std::sync::Arc;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use skycov_core as core;

use core::budget::{AxisSpec, PrepareSpec};

use crate::atmosphere::{PyAtmosphere, PyTelescope};
use crate::controller::{PyController, PyMirrors};
use crate::convert::{chunked, count, integer, interruptible, offsets, MAX_ELEMENTS};
use crate::covariance::PyCovarianceTable;
use crate::error::{invalid, Result};
use crate::prepare::{PyLoopSpec, PyReconstructor, PySensorSpec};
use crate::tuning::PyControllerTable;

/// The asterism kernel's prepared system (see skycov.System for the documented API).
#[pyclass(name = "PreparedSystem", module = "skycov._core", frozen)]
pub(crate) struct PyPreparedSystem {
    pub(crate) inner: core::budget::PreparedSystem,
    /// The spec it was prepared from (the loop, atmosphere and disturbance PSDs): what
    /// `_core.EndToEnd` runs the loop with, shared by the copies.
    pub(crate) spec: Arc<PrepareSpec>,
    /// The pick-off arms' smallest separation (rad): the default of `search_fields`.
    min_separation_rad: f64,
    /// Whether the system's centroid noise is the measured window response (`[lowfs]
    /// noise_model = "physical"`): its star arrays must then carry the responses.
    physical_noise: bool,
}

/// Whether `noise_model` ("analytic" or "physical") makes the star arrays carry the responses.
fn physical_noise(noise_model: &str) -> Result<bool> {
    match noise_model {
        "analytic" => Ok(false),
        "physical" => Ok(true),
        other => Err(invalid(
            "noise_model",
            format!("{other:?}"),
            "\"analytic\" or \"physical\" (the star arrays then carry the window responses)",
        )),
    }
}

impl PyPreparedSystem {
    /// The kernel's stars from `a`, refusing the six arrays of the analytic noise for a
    /// physical-noise system (they would silently book the Gaussian spot's noise; no star, no
    /// noise booked: six empty arrays pass).
    fn stars(&self, a: &StarArrays<'_>) -> Result<Vec<core::budget::Star>> {
        let st = stars_from(a)?;
        if self.physical_noise && a.len() != 7 && !st.is_empty() {
            return Err(invalid(
                "stars",
                format!("a tuple of {} arrays", a.len()),
                format!(
                    "7 arrays for a system with noise_model = \"physical\": x, y, flux, strehl, core_fwhm, halo_fwhm and the measured window responses (n × {}, skycov.system.physics.star_arrays)",
                    WINDOW_COLUMNS.len()
                ),
            ));
        }
        Ok(st)
    }
}

/// Star columns: x, y (rad), flux (e⁻/s), strehl, core and halo FWHM (rad), and optionally
/// a seventh, the window responses measured on the physical-optics images (n × 9:
/// in_window, then gain, moment, pixel_moment, floor per photon of the star each radial and
/// tangential, core noise::WindowResponse; `[lowfs] noise_model = "physical"`; a row whose
/// in_window is NaN — no measured response at the star's position — keeps the analytic
/// response). The one reader of the kernel's star arrays.
pub(crate) type StarArrays<'py> = Bound<'py, PyTuple>;

/// Column names of the star arrays (for the errors).
const STAR_COLUMNS: [&str; 6] = ["x", "y", "flux", "strehl", "core_fwhm", "halo_fwhm"];
/// Columns of the window responses (skycov.system.physics.WINDOW_RESPONSE_FIELDS).
pub(crate) const WINDOW_COLUMNS: [&str; 9] = [
    "in_window",
    "gain_r",
    "gain_t",
    "moment_r",
    "moment_t",
    "pixel_moment_r",
    "pixel_moment_t",
    "floor_r",
    "floor_t",
];

pub(crate) fn stars_from(a: &StarArrays<'_>) -> Result<Vec<core::budget::Star>> {
    let k = a.len();
    if !(k == 6 || k == 7) {
        return Err(invalid(
            "stars",
            format!("a tuple of {k} arrays"),
            format!("6 arrays (x, y, flux, strehl, core_fwhm, halo_fwhm) or 7 (and the measured window responses, n × {})", WINDOW_COLUMNS.len()),
        ));
    }
    let mut cols: Vec<PyReadonlyArray1<'_, f64>> = Vec::with_capacity(6);
    for (i, name) in STAR_COLUMNS.iter().enumerate() {
        let item = a.get_item(i)?;
        cols.push(item.extract().map_err(|_| {
            invalid(
                *name,
                item.get_type().name().map(|t| t.to_string()).unwrap_or_default(),
                "a 1-D float64 array",
            )
        })?);
    }
    let cols: Vec<&[f64]> = cols
        .iter()
        .map(|c| c.as_slice())
        .collect::<std::result::Result<_, _>>()?;
    let n = cols[0].len();
    for (name, v) in STAR_COLUMNS.iter().zip(&cols).skip(1) {
        if v.len() != n {
            return Err(invalid(
                *name,
                format!("{} values", v.len()),
                format!("expected {n} (one per star)"),
            ));
        }
    }
    let window: Option<PyReadonlyArray2<'_, f64>> = if k == 7 {
        let item = a.get_item(6)?;
        Some(item.extract().map_err(|_| {
            invalid(
                "window_response",
                item.get_type().name().map(|t| t.to_string()).unwrap_or_default(),
                format!("a 2-D float64 array (n × {})", WINDOW_COLUMNS.len()),
            )
        })?)
    } else {
        None
    };
    let window = match &window {
        Some(w) => {
            let shape = w.shape();
            if shape != [n, WINDOW_COLUMNS.len()] {
                return Err(invalid(
                    "window_response",
                    format!("shape {shape:?}"),
                    format!(
                        "({n}, {}): {} per star",
                        WINDOW_COLUMNS.len(),
                        WINDOW_COLUMNS.join(", ")
                    ),
                ));
            }
            Some(w.as_array())
        }
        None => None,
    };
    Ok((0..n)
        .map(|i| core::budget::Star {
            x: cols[0][i],
            y: cols[1][i],
            flux_e_per_s: cols[2][i],
            spot: core::noise::Spot {
                strehl: cols[3][i],
                core_fwhm: cols[4][i],
                halo_fwhm: cols[5][i],
            },
            window: window
                .as_ref()
                .filter(|w| !w[[i, 0]].is_nan())
                .map(|w| core::noise::WindowResponse {
                    in_window: w[[i, 0]],
                    gain: [w[[i, 1]], w[[i, 2]]],
                    moment: [w[[i, 3]], w[[i, 4]]],
                    pixel_moment: [w[[i, 5]], w[[i, 6]]],
                    floor: [w[[i, 7]], w[[i, 8]]],
                }),
        })
        .collect())
}

/// One per-asterism number of a [`core::budget::Budget`].
type BudgetField<'a> = dyn Fn(&core::budget::Budget) -> f64 + 'a;

/// Budget columns (one array per field of [`core::budget::Budget`], per axis x/y).
fn budget_dict<'py>(py: Python<'py>, b: &[core::budget::Budget]) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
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
        let terms: [(&str, &BudgetField<'_>); 7] = [
            ("tomography", &|x| x.tomography[a]),
            ("noise", &|x| x.noise[a]),
            ("temporal", &|x| x.temporal[a]),
            ("windshake", &|x| x.windshake[a]),
            ("vibration", &|x| x.vibration[a]),
            ("telescope_jitter", &|x| x.telescope_jitter[a]),
            ("horizon_s", &|x| x.horizon_s[a]),
        ];
        for (name, f) in terms {
            d.set_item(format!("{name}_{ax}"), col(f).into_pyarray(py))?;
        }
    }
    Ok(d)
}

type StarReport = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<bool>);

/// The core's preparation spec from the binding's typed inputs (kept by `_core.PreparedSystem`
/// for `_core.EndToEnd`: the simulation runs the budget's own design).
#[allow(clippy::too_many_arguments)]
fn prepare_spec(
    atmosphere: &PyAtmosphere,
    telescope: &PyTelescope,
    modes: Vec<u32>,
    max_separation_rad: f64,
    sensor: &PySensorSpec,
    reconstructor: &PyReconstructor,
    loop_spec: &PyLoopSpec,
    controllers: (PyRef<'_, PyController>, PyRef<'_, PyController>),
    f_hz: PyReadonlyArray1<'_, f64>,
    disturbance: [[PyReadonlyArray1<'_, f64>; 3]; 2],
    open_loop: [[f64; 3]; 2],
    horizon: bool,
    predict: bool,
    tomography: &str,
) -> Result<PrepareSpec> {
    let axis = |template: &PyController, psds: &[PyReadonlyArray1<'_, f64>; 3]| -> Result<AxisSpec> {
        Ok(AxisSpec {
            template: template.inner.clone(),
            components: [
                psds[0].as_slice()?.to_vec(),
                psds[1].as_slice()?.to_vec(),
                psds[2].as_slice()?.to_vec(),
            ],
        })
    };
    Ok(PrepareSpec {
        atmosphere: atmosphere.inner.clone(),
        telescope: telescope.inner,
        modes,
        max_separation_rad,
        sensor: sensor.inner.clone(),
        reconstructor: reconstructor.inner,
        control: loop_spec.inner.clone(),
        f_hz: f_hz.as_slice()?.to_vec(),
        axes: [
            axis(&controllers.0, &disturbance[0])?,
            axis(&controllers.1, &disturbance[1])?,
        ],
        open_loop,
        horizon,
        predict,
        tomography: core::budget::TomographyBooking::parse(tomography)?,
    })
}

#[pymethods]
impl PyPreparedSystem {
    /// Prepare the system in one core call (seconds: the covariance, controller and
    /// loop-horizon tables; Ctrl-C stops it). `controllers`: the (tip, tilt) table templates;
    /// `disturbance`: per axis the [atmosphere, wind shake, vibrations] PSDs (mas²/Hz) on
    /// `f_hz`; `open_loop`: the variance reported for invalid asterisms, split alike.
    #[new]
    #[pyo3(signature = (atmosphere, telescope, modes, max_separation_rad, sensor, reconstructor, loop_spec, controllers, f_hz, disturbance, open_loop, horizon=true, predict=false, tomography="horizon", noise_model="analytic"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        atmosphere: &PyAtmosphere,
        telescope: &PyTelescope,
        modes: Vec<u32>,
        max_separation_rad: f64,
        sensor: &PySensorSpec,
        reconstructor: &PyReconstructor,
        loop_spec: &PyLoopSpec,
        controllers: (PyRef<'_, PyController>, PyRef<'_, PyController>),
        f_hz: PyReadonlyArray1<'_, f64>,
        disturbance: [[PyReadonlyArray1<'_, f64>; 3]; 2],
        open_loop: [[f64; 3]; 2],
        horizon: bool,
        predict: bool,
        tomography: &str,
        noise_model: &str,
    ) -> Result<Self> {
        let physical_noise = physical_noise(noise_model)?;
        let spec = prepare_spec(
            atmosphere,
            telescope,
            modes,
            max_separation_rad,
            sensor,
            reconstructor,
            loop_spec,
            controllers,
            f_hz,
            disturbance,
            open_loop,
            horizon,
            predict,
            tomography,
        )?;
        let inner = interruptible(py, |cancel| core::budget::PreparedSystem::prepare(&spec, cancel))?;
        Ok(PyPreparedSystem {
            inner,
            spec: Arc::new(spec),
            min_separation_rad: 0.0,
            physical_noise,
        })
    }
    /// A copy with the telescope jitter of the residual floor (mas² per axis): `residual`
    /// added after the loop, `open_loop` for invalid asterisms, and optionally a jitter PSD
    /// per axis (`psd_x`, `psd_y` in mas²/Hz on `f_hz`) through each node's controller with
    /// the loop's `delay_frames` and `mirrors` (core `PreparedSystem::with_telescope_jitter`).
    #[pyo3(signature = (residual, open_loop, f_hz=None, psd_x=None, psd_y=None, delay_frames=1.0, mirrors=None))]
    #[allow(clippy::too_many_arguments)]
    fn with_telescope_jitter(
        &self,
        py: Python<'_>,
        residual: [f64; 2],
        open_loop: [f64; 2],
        f_hz: Option<PyReadonlyArray1<'_, f64>>,
        psd_x: Option<PyReadonlyArray1<'_, f64>>,
        psd_y: Option<PyReadonlyArray1<'_, f64>>,
        delay_frames: f64,
        mirrors: Option<&PyMirrors>,
    ) -> Result<Self> {
        let arrays = match (&f_hz, &psd_x, &psd_y) {
            (Some(f), Some(x), Some(y)) => Some((f.as_slice()?, x.as_slice()?, y.as_slice()?)),
            (None, None, None) => None,
            _ => {
                return Err(invalid(
                    "telescope_jitter",
                    "a partial PSD",
                    "give f_hz, psd_x and psd_y together (or none of them)",
                ))
            }
        };
        let mir = crate::controller::mirrors(mirrors);
        let inner = self.inner.clone();
        let inner = interruptible(py, |cancel| {
            let psd = arrays.map(|(f, x, y)| core::budget::system::JitterPsd {
                f_hz: f,
                psd: [x, y],
                delay_frames,
                mirrors: mir,
            });
            inner.with_telescope_jitter(residual, open_loop, psd, cancel)
        })?;
        Ok(PyPreparedSystem {
            inner,
            spec: Arc::clone(&self.spec),
            min_separation_rad: self.min_separation_rad,
            physical_noise: self.physical_noise,
        })
    }
    /// A copy whose `search_fields` refuses asterisms with two stars closer than
    /// `min_separation_rad` by default (the pick-off arms; 0: no limit).
    fn with_min_separation(&self, min_separation_rad: f64) -> Result<Self> {
        if !(min_separation_rad.is_finite() && min_separation_rad >= 0.0) {
            return Err(invalid(
                "min_separation_rad",
                min_separation_rad,
                "must be finite and ≥ 0",
            ));
        }
        Ok(PyPreparedSystem {
            inner: self.inner.clone(),
            spec: Arc::clone(&self.spec),
            min_separation_rad,
            physical_noise: self.physical_noise,
        })
    }
    /// A copy that reads its star arrays for `noise_model` ("analytic": six arrays accepted;
    /// "physical": the seventh, the window responses, required).
    fn with_noise_model(&self, noise_model: &str) -> Result<Self> {
        Ok(PyPreparedSystem {
            inner: self.inner.clone(),
            spec: Arc::clone(&self.spec),
            min_separation_rad: self.min_separation_rad,
            physical_noise: physical_noise(noise_model)?,
        })
    }
    /// The telescope jitter of the residual floor: (residual, open_loop) mas² per axis and
    /// whether a loop-filtered PSD is included.
    #[getter]
    fn telescope_jitter(&self) -> ([f64; 2], [f64; 2], bool) {
        let j = &self.inner.telescope_jitter;
        (j.residual, j.open_loop, !j.filtered[0].is_empty())
    }
    /// The default smallest separation of `search_fields` (rad).
    #[getter]
    fn min_separation_rad(&self) -> f64 {
        self.min_separation_rad
    }
    /// The (tip, tilt) controller tables, residuals split over the disturbance components.
    #[getter]
    fn tables(&self) -> (PyControllerTable, PyControllerTable) {
        let [x, y] = &self.inner.tables;
        (
            PyControllerTable { inner: x.clone() },
            PyControllerTable { inner: y.clone() },
        )
    }
    /// The natural-star covariance table of the modes.
    #[getter]
    fn covariance(&self) -> PyCovarianceTable {
        let inner = self.inner.covariance.clone();
        let modes = inner.model().modes().iter().map(|m| m.j).collect();
        PyCovarianceTable { inner, modes }
    }
    /// Valid sub-apertures of the low-order sensor.
    #[getter]
    fn n_valid(&self) -> usize {
        self.inner.sensor.n_valid
    }
    /// Open-loop variance per axis (mas²): [atmosphere, wind shake, vibrations].
    #[getter]
    fn open_loop(&self) -> [[f64; 3]; 2] {
        self.inner.open_loop
    }
    #[getter]
    fn reconstructor(&self) -> PyReconstructor {
        PyReconstructor {
            inner: self.inner.reconstructor,
        }
    }
    /// Whether the tomography is assessed at the loop horizon (a frozen-flow table exists).
    #[getter]
    fn horizon(&self) -> bool {
        self.inner.horizon.is_some()
    }
    #[getter]
    fn predict(&self) -> bool {
        self.inner.predict
    }
    #[getter]
    fn frame_rates_hz(&self) -> Vec<f64> {
        self.inner.frame_rates_hz().to_vec()
    }
    /// One asterism: (budget dict of length-1 arrays, per-star (photons, snr, sigma_rad, usable)).
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        science: (f64, f64),
    ) -> Result<(Bound<'py, PyDict>, StarReport)> {
        let st = self.stars(&stars)?;
        let mut reports = Vec::new();
        let b = py.detach(|| {
            let mut sc = core::budget::Scratch::default();
            self.inner.evaluate(&st, science, &mut sc, Some(&mut reports))
        })?;
        let rep = (
            reports.iter().map(|r| r.photons_per_subap_frame).collect(),
            reports.iter().map(|r| r.snr).collect(),
            reports.iter().map(|r| r.sigma_rad).collect(),
            reports.iter().map(|r| r.usable).collect(),
        );
        Ok((budget_dict(py, &[b])?, rep))
    }
    /// Each star's tip/tilt-estimate noise block (n × 2 × 2, m² of Zernike coefficient) at
    /// frame-rate index `rate_index`: the core's per-star slope noise (radial/tangential
    /// response rotated by the position angle) through the sensor's tilt extraction.
    #[pyo3(signature = (stars, rate_index=0))]
    fn tilt_noise_blocks<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        rate_index: usize,
    ) -> Result<Bound<'py, numpy::PyArray3<f64>>> {
        let st = self.stars(&stars)?;
        let blocks = self.inner.tilt_noise_blocks(&st, rate_index)?;
        let flat: Vec<f64> = blocks.iter().flatten().copied().collect();
        let arr = numpy::ndarray::Array3::from_shape_vec((blocks.len(), 2, 2), flat)
            .map_err(|e| invalid("stars", blocks.len(), e.to_string()))?;
        Ok(arr.into_pyarray(py))
    }
    /// Many asterisms (CSR: offsets, star indices), one science direction or one per asterism;
    /// evaluated in chunks of asterisms with the GIL released (Ctrl-C is seen between chunks).
    fn evaluate_batch<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        offsets: PyReadonlyArray1<'py, i64>,
        indices: PyReadonlyArray1<'py, i64>,
        science_x: PyReadonlyArray1<'py, f64>,
        science_y: PyReadonlyArray1<'py, f64>,
    ) -> Result<Bound<'py, PyDict>> {
        let st = self.stars(&stars)?;
        let idx = indices.as_slice()?;
        if let Some(bad) = idx.iter().find(|&&v| v < 0 || v > u32::MAX as i64) {
            return Err(invalid("indices", bad, "values must be in [0, 2³²)"));
        }
        let idx: Vec<u32> = idx.iter().map(|&v| v as u32).collect();
        let off = self::offsets(offsets.as_slice()?, idx.len(), "len(indices)")?;
        let (sx, sy) = (science_x.as_slice()?, science_y.as_slice()?);
        if sx.len() != sy.len() {
            return Err(invalid(
                "science_y",
                format!("{} values", sy.len()),
                format!("must have the length of science_x ({})", sx.len()),
            ));
        }
        let sci: Vec<(f64, f64)> = sx.iter().zip(sy).map(|(&a, &b)| (a, b)).collect();
        let n = off.len() - 1;
        if !(sci.len() == 1 || sci.len() == n) {
            return Err(invalid(
                "science",
                format!("{} directions", sci.len()),
                format!("give one direction or one per asterism ({n})"),
            ));
        }
        // a chunk of asterisms reads its own slice of indices, offsets rebased to it
        let out = chunked(py, n, |r| {
            let (a, b) = (off[r.start], off[r.end]);
            let local: Vec<usize> = off[r.start..=r.end].iter().map(|&o| o - a).collect();
            let sci_r = if sci.len() == 1 { &sci[..] } else { &sci[r] };
            self.inner.evaluate_batch(&st, &local, &idx[a..b], sci_r)
        })?;
        budget_dict(py, &out)
    }
    /// Best asterism per field (CSR offsets over the stars): budget columns plus best_stars
    /// (n_fields × 4, −1 pads), n_ngs, n_stars (after keep-out merging), n_usable. Fields are
    /// searched in chunks with the GIL released (Ctrl-C is seen between chunks).
    /// `min_separation_rad`: no two stars of an asterism closer (default: the system's).
    #[pyo3(signature = (stars, offsets, science, keepout_rad, max_stars, max_ngs, min_separation_rad=None))]
    #[allow(clippy::too_many_arguments)]
    fn search_fields<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        offsets: PyReadonlyArray1<'py, i64>,
        science: (f64, f64),
        keepout_rad: f64,
        max_stars: Bound<'py, PyAny>,
        max_ngs: Bound<'py, PyAny>,
        min_separation_rad: Option<f64>,
    ) -> Result<Bound<'py, PyDict>> {
        let st = self.stars(&stars)?;
        let off = self::offsets(offsets.as_slice()?, st.len(), "the number of stars")?;
        let cfg = core::search::SearchConfig {
            keepout: keepout_rad,
            max_stars: count("max_stars", &max_stars, MAX_ELEMENTS)?,
            max_ngs: count("max_ngs", &max_ngs, MAX_ELEMENTS)?,
            min_separation: min_separation_rad.unwrap_or(self.min_separation_rad),
        };
        cfg.check()?;
        // a chunk of fields reads its own stars; offsets rebased to them (results index the
        // field's own stars, so they do not depend on the chunking)
        let out = chunked(py, off.len() - 1, |r| {
            let base = off[r.start];
            let local: Vec<usize> = off[r.start..=r.end].iter().map(|&o| o - base).collect();
            self.inner
                .search_fields(&st[base..off[r.end]], &local, science, &cfg)
        })?;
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
    /// The controller of a table node for axis 0 (tip) or 1 (tilt), or None if infeasible.
    fn node_controller(
        &self,
        axis: Bound<'_, PyAny>,
        node: Bound<'_, PyAny>,
    ) -> Result<Option<PyController>> {
        Ok(self
            .node(&axis, &node)?
            .map(|c| PyController { inner: c.clone() }))
    }
}

impl PyPreparedSystem {
    fn node(
        &self,
        axis: &Bound<'_, PyAny>,
        node: &Bound<'_, PyAny>,
    ) -> Result<Option<&core::control::Controller>> {
        let a = integer("axis", axis)?;
        let t = usize::try_from(a)
            .ok()
            .and_then(|a| self.inner.tables.get(a))
            .ok_or_else(|| invalid("axis", a, "0 (tip) or 1 (tilt)"))?;
        let n_nodes = t.frame_rates_hz.len() * t.n_noise;
        let k = integer("node", node)?;
        match usize::try_from(k) {
            Ok(k) if k < n_nodes => Ok(t.node_controller(k)),
            _ => Err(invalid("node", k, format!("a node index in [0, {n_nodes})"))),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPreparedSystem>()?;
    Ok(())
}
