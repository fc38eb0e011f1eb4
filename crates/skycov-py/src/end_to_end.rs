//! The end-to-end Monte Carlo of the tip/tilt loop (core `end_to_end`): `_core.EndToEnd` takes
//! a `_core.PreparedSystem` (the budget's design and the spec it was prepared from) and runs
//! asterisms on the budget's Gaussian noise or on simulated images, the GIL released and
//! Ctrl-C honoured.

use std::sync::Arc;

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use skycov_core as core;

use core::budget::PrepareSpec;
use core::end_to_end::{simulate_asterism, simulate_asterism_pixel, PixelOptics, SimConfig, Terms};
use core::fourier::FrequencyGrid;

use crate::convert::{interruptible, seed_u64};
use crate::error::{invalid, Result};
use crate::psf::psd_grid;
use crate::system::PyPreparedSystem;
use crate::system::{stars_from, StarArrays};

/// Star columns: x, y (rad), flux (e⁻/s), strehl, core and halo FWHM (rad).
/// A size argument ≥ 0 (its range is the core's check).
fn size(name: &str, v: i64) -> Result<usize> {
    usize::try_from(v).map_err(|_| invalid(name, v, "must be ≥ 0"))
}

/// The loop's inputs from one `_core.PreparedSystem`: its prepared system (the budget's design)
/// and the spec it was prepared from (the loop's disturbances), so that several runs share one
/// preparation and the simulated loop is the budget's.
#[pyclass(name = "EndToEnd", module = "skycov._core", frozen)]
struct PyEndToEnd {
    spec: Arc<PrepareSpec>,
    sys: core::budget::PreparedSystem,
}

#[pymethods]
impl PyEndToEnd {
    #[new]
    fn new(prepared: &PyPreparedSystem) -> Self {
        PyEndToEnd {
            spec: Arc::clone(&prepared.spec),
            sys: prepared.inner.clone(),
        }
    }

    /// Run the loop of one asterism. `terms`: (turbulence, noise, windshake, vibration).
    /// With `psds` (one residual PSD n×n nm²·m² per star, spacing `dk`, sensed at
    /// `wavelength_m`) the loop is closed on simulated images (core `PixelTiltSensor`; its
    /// speckle an AR(1) of `correlation_s` seconds, 0: white), else on the budget's Gaussian
    /// noise. None when no star is usable, else a dict: mean_square, std_error, open_loop,
    /// reconstruction, estimate_noise (mas², [x, y]), common_gain, rate_hz, n_frames, sub_steps
    /// (the instants per frame sampled; `sub_steps` None: the core's default for the rate), used, nodes, and the
    /// budget's terms budget_<term> (mas², [x, y]).
    #[pyo3(signature = (stars, science, duration_s, burn_in_s, seed, terms, sub_steps=None, pupil_px=32, n_batches=20, psds=None, dk=0.0, wavelength_m=0.0, correlation_s=0.0))]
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
        sub_steps: Option<i64>,
        pupil_px: i64,
        n_batches: i64,
        psds: Option<Vec<PyReadonlyArray2<'py, f64>>>,
        dk: f64,
        wavelength_m: f64,
        correlation_s: f64,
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
            sub_steps: sub_steps.map(|n| size("sub_steps", n)).transpose()?,
            pupil_px: size("pupil_px", pupil_px)?,
            n_batches: size("n_batches", n_batches)?,
        };
        // the pixel sensor's PSDs, all on one grid
        let mut grids = Vec::new();
        for (i, p) in psds.iter().flatten().enumerate() {
            let (g, w) = psd_grid(p, dk)?;
            if grids
                .first()
                .is_some_and(|(g0, _): &(FrequencyGrid, Vec<f64>)| g0.n != g.n)
            {
                return Err(invalid(
                    format!("psds[{i}]"),
                    format!("{} × {}", g.n, g.n),
                    "every star's PSD on the same grid as psds[0]",
                ));
            }
            grids.push((g, w));
        }
        let out = interruptible(py, |cancel| match grids.first() {
            None => simulate_asterism(&self.spec, &self.sys, &st, science, &cfg, cancel),
            Some((grid, _)) => {
                let optics = PixelOptics {
                    psds: grids.iter().map(|(_, w)| w.as_slice()).collect(),
                    grid: *grid,
                    wavelength_m,
                    correlation_s,
                };
                simulate_asterism_pixel(&self.spec, &self.sys, &st, science, &cfg, &optics, cancel)
            }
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
        d.set_item("sub_steps", r.sub_steps)?;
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
