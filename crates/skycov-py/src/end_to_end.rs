//! The end-to-end Monte Carlo of the tip/tilt loop (core `end_to_end`): `_core.EndToEnd`
//! prepares the system from the same typed inputs as `_core.PreparedSystem` (the budget's design
//! comes from that preparation) and runs asterisms, the GIL released and Ctrl-C honoured.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use skycov_core as core;

use core::budget::PrepareSpec;
use core::end_to_end::{simulate_asterism, SimConfig, Terms};

use crate::atmosphere::{PyAtmosphere, PyTelescope};
use crate::controller::PyController;
use crate::convert::{interruptible, seed_u64};
use crate::error::{invalid, Result};
use crate::prepare::{PyLoopSpec, PyReconstructor, PySensorSpec};
use crate::system::{stars_from, StarArrays};

/// Star columns: x, y (rad), flux (e⁻/s), strehl, core and halo FWHM (rad).
/// A size argument ≥ 0 (its range is the core's check).
fn size(name: &str, v: i64) -> Result<usize> {
    usize::try_from(v).map_err(|_| invalid(name, v, "must be ≥ 0"))
}

/// The prepared system with the spec it was prepared from (the same typed inputs as
/// `_core.PreparedSystem`): the budget's design and the loop's disturbances in one object, so
/// that several runs share one preparation.
#[pyclass(name = "EndToEnd", module = "skycov._core", frozen)]
struct PyEndToEnd {
    spec: PrepareSpec,
    sys: core::budget::PreparedSystem,
}

#[pymethods]
impl PyEndToEnd {
    #[new]
    #[pyo3(signature = (atmosphere, telescope, modes, max_separation_rad, sensor, reconstructor, loop_spec, controllers, f_hz, disturbance, open_loop, horizon=true, predict=false, tomography="horizon"))]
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
    ) -> Result<Self> {
        let spec = crate::system::prepare_spec(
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
        let sys = interruptible(py, |cancel| core::budget::PreparedSystem::prepare(&spec, cancel))?;
        Ok(PyEndToEnd { spec, sys })
    }

    /// Run the loop of one asterism. `terms`: (turbulence, noise, windshake, vibration).
    /// None when no star is usable, else a dict: mean_square, std_error, open_loop,
    /// reconstruction, estimate_noise (mas², [x, y]), common_gain, rate_hz, n_frames, used, nodes, and the
    /// budget's terms budget_<term> (mas², [x, y]).
    #[pyo3(signature = (stars, science, duration_s, burn_in_s, seed, terms, sub_steps=4, pupil_px=32, n_batches=20))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        stars: StarArrays<'py>,
        science: (f64, f64),
        duration_s: f64,
        burn_in_s: f64,
        seed: Bound<'_, PyAny>,
        terms: (bool, bool, bool, bool),
        sub_steps: i64,
        pupil_px: i64,
        n_batches: i64,
    ) -> Result<Option<Bound<'py, PyDict>>> {
        let st = stars_from(&stars)?;
        let cfg = SimConfig {
            duration_s,
            burn_in_s,
            seed: seed_u64(&seed)?,
            terms: Terms {
                turbulence: terms.0,
                noise: terms.1,
                windshake: terms.2,
                vibration: terms.3,
            },
            sub_steps: size("sub_steps", sub_steps)?,
            pupil_px: size("pupil_px", pupil_px)?,
            n_batches: size("n_batches", n_batches)?,
        };
        let out = interruptible(py, |cancel| {
            simulate_asterism(&self.spec, &self.sys, &st, science, &cfg, cancel)
        })?;
        let Some(r) = out else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("mean_square", r.mean_square)?;
        d.set_item("std_error", r.std_error)?;
        d.set_item("open_loop", r.open_loop)?;
        d.set_item("reconstruction", r.reconstruction)?;
        d.set_item("estimate_noise", r.estimate_noise)?;
        d.set_item("common_gain", r.common_gain)?;
        d.set_item("rate_hz", r.rate_hz)?;
        d.set_item("n_frames", r.n_frames)?;
        d.set_item("used", r.used)?;
        let b = r.budget;
        d.set_item("nodes", b.nodes)?;
        d.set_item("budget_tomography", b.tomography)?;
        d.set_item("budget_noise", b.noise)?;
        d.set_item("budget_temporal", b.temporal)?;
        d.set_item("budget_windshake", b.windshake)?;
        d.set_item("budget_vibration", b.vibration)?;
        Ok(Some(d))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEndToEnd>()?;
    Ok(())
}
