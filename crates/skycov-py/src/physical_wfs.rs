//! Physical-optics LO Shack-Hartmann (skycov-core `physical_wfs`): the simulated noise curve
//! `noise_curve` and the single-frame `PixelSensor`. Angles in rad, PSDs in nm²·m².

use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::psf::psd_grid;
use pyo3::types::PyDict;
use skycov_core as core;
use skycov_core::math::rng::SplitMix64;
use skycov_core::physical_wfs::{self as pw, Centroid, DetectorNoise, SensorSpec};

use crate::atmosphere::PyTelescope;
use crate::convert::{count, interruptible, seed_u64};
use crate::error::{invalid, Result};

/// The inputs a simulated run shares (`noise_curve`, `window_response`, `PixelSensor`): the
/// phase PSD on its grid, the sub-aperture's spec (`oversample` None: automatic, ≥ 4
/// sub-samples per λ/d), the frame count (0 when None: the single-frame sensor) and the seed.
struct Run {
    grid: core::psf::FrequencyGrid,
    psd: Vec<f64>,
    spec: SensorSpec,
    frames: usize,
    seed: u64,
}

#[allow(clippy::too_many_arguments)]
fn run(
    psd_nm2m2: &PyReadonlyArray2<'_, f64>,
    dk: f64,
    telescope: &PyTelescope,
    n_sub: &Bound<'_, PyAny>,
    wavelength_m: f64,
    pixel_scale_rad: f64,
    window_px: &Bound<'_, PyAny>,
    centroider: &str,
    [background_e, read_noise_e, excess_variance, threshold]: [f64; 4],
    remove_tilt: bool,
    oversample: Option<Bound<'_, PyAny>>,
    frames: Option<&Bound<'_, PyAny>>,
    seed: &Bound<'_, PyAny>,
) -> Result<Run> {
    let (grid, psd) = psd_grid(psd_nm2m2, dk)?;
    let q = match oversample {
        None => 0,
        Some(o) => count("oversample", &o, pw::image::MAX_OVERSAMPLE)?,
    };
    let spec = SensorSpec {
        telescope: telescope.inner,
        n_sub: count("n_sub", n_sub, core::psf::subaperture::MAX_SUBAPERTURES)?,
        wavelength_m,
        pixel_scale_rad,
        window_px: count("window_px", window_px, pw::image::MAX_WINDOW_PX)?,
        centroid: Centroid::parse(centroider)?,
        detector: DetectorNoise {
            background_e,
            read_noise_e,
            excess_var: excess_variance,
            threshold,
        },
        remove_tilt,
        oversample: q,
    };
    spec.detector.check()?;
    Ok(Run {
        grid,
        psd,
        spec,
        frames: match frames {
            Some(f) => count("frames", f, pw::MAX_FRAMES)?,
            None => 0,
        },
        seed: seed_u64(seed)?,
    })
}

/// The simulated slope-error curve of one LO sub-aperture (skycov.noise_curves documents it):
/// a dict of per-flux arrays (photons, mean_x/y, var_x/y, var_se_x/y in rad, rad²) and the
/// floor, true-tilt variance, gain, fill, centre, oversampling and frame count.
/// `calibration_screens`: the gain calibration's screens (default 32; 0: the exact long exposure).
#[pyfunction]
#[pyo3(signature = (psd_nm2m2, dk, telescope, n_sub, wavelength_m, pixel_scale_rad, window_px, centroider, background_e, read_noise_e, excess_variance, photons, frames, seed, threshold=0.0, remove_tilt=true, oversample=None, calibration_screens=None))]
#[allow(clippy::too_many_arguments)]
fn noise_curve<'py>(
    py: Python<'py>,
    psd_nm2m2: PyReadonlyArray2<'py, f64>,
    dk: f64,
    telescope: &PyTelescope,
    n_sub: Bound<'py, PyAny>,
    wavelength_m: f64,
    pixel_scale_rad: f64,
    window_px: Bound<'py, PyAny>,
    centroider: &str,
    background_e: f64,
    read_noise_e: f64,
    excess_variance: f64,
    photons: PyReadonlyArray1<'py, f64>,
    frames: Bound<'py, PyAny>,
    seed: Bound<'py, PyAny>,
    threshold: f64,
    remove_tilt: bool,
    oversample: Option<Bound<'py, PyAny>>,
    calibration_screens: Option<Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyDict>> {
    let screens = match calibration_screens {
        Some(c) => count("calibration_screens", &c, pw::curves::MAX_CALIBRATION_SCREENS)?,
        None => pw::curves::CALIBRATION_SCREENS,
    };
    let r = run(
        &psd_nm2m2,
        dk,
        telescope,
        &n_sub,
        wavelength_m,
        pixel_scale_rad,
        &window_px,
        centroider,
        [background_e, read_noise_e, excess_variance, threshold],
        remove_tilt,
        oversample,
        Some(&frames),
        &seed,
    )?;
    let ph = photons.as_slice()?.to_vec();
    let c = interruptible(py, |cancel| {
        pw::noise_curve_calibrated(r.spec, &r.psd, r.grid, &ph, r.frames, r.seed, screens, cancel)
    })?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&pw::CurvePoint) -> f64| c.points.iter().map(f).collect::<Vec<f64>>();
    d.set_item("photons", ph.clone().into_pyarray(py))?;
    d.set_item("mean_x", col(&|p| p.mean[0]).into_pyarray(py))?;
    d.set_item("mean_y", col(&|p| p.mean[1]).into_pyarray(py))?;
    d.set_item("var_x", col(&|p| p.var[0]).into_pyarray(py))?;
    d.set_item("var_y", col(&|p| p.var[1]).into_pyarray(py))?;
    d.set_item("var_se_x", col(&|p| p.var_se[0]).into_pyarray(py))?;
    d.set_item("var_se_y", col(&|p| p.var_se[1]).into_pyarray(py))?;
    d.set_item("floor_var", (c.floor.var[0], c.floor.var[1]))?;
    d.set_item("floor_var_se", (c.floor.var_se[0], c.floor.var_se[1]))?;
    d.set_item("true_tilt_var", (c.true_tilt_var[0], c.true_tilt_var[1]))?;
    d.set_item("gain", (c.gain[0], c.gain[1]))?;
    d.set_item("fill", c.fill)?;
    d.set_item("centre_m", (c.centre_m[0], c.centre_m[1]))?;
    d.set_item("oversample", c.oversample)?;
    d.set_item("frames", c.frames)?;
    Ok(d)
}

/// The budget's noise response of one LO sub-aperture measured on `frames` noise-free
/// short-exposure images (core physical_wfs::response): a dict of the noise.rs fields per
/// photon of the star (in_window, gain, moment, pixel_moment, floor) and the delta-method
/// coefficients behind them (window, calibrated_gain, photon, pixel, their standard errors
/// photon_se, pixel_se, floor_se, frames), each per axis (_r: x, _t: y, the radial and
/// tangential axes of a star at (d, 0)) but the window. The detector does not enter (the
/// coefficients are per photon and per unit pixel variance). `calibration_screens`: the gain
/// calibration's screens (default: the noise curves' 32; 0: the exact long exposure).
/// `floor_rel_se` (with `floor_abs_se` rad², `max_frames`): after the first `frames`, more
/// frames until each axis's floor has SE ≤ max(rel × floor, abs) (core response::FloorTarget).
#[pyfunction]
#[pyo3(signature = (psd_nm2m2, dk, telescope, n_sub, wavelength_m, pixel_scale_rad, window_px, centroider, frames, seed, remove_tilt=true, oversample=None, calibration_screens=None, floor_rel_se=None, floor_abs_se=0.0, max_frames=None))]
#[allow(clippy::too_many_arguments)]
fn window_response<'py>(
    py: Python<'py>,
    psd_nm2m2: PyReadonlyArray2<'py, f64>,
    dk: f64,
    telescope: &PyTelescope,
    n_sub: Bound<'py, PyAny>,
    wavelength_m: f64,
    pixel_scale_rad: f64,
    window_px: Bound<'py, PyAny>,
    centroider: &str,
    frames: Bound<'py, PyAny>,
    seed: Bound<'py, PyAny>,
    remove_tilt: bool,
    oversample: Option<Bound<'py, PyAny>>,
    calibration_screens: Option<Bound<'py, PyAny>>,
    floor_rel_se: Option<f64>,
    floor_abs_se: f64,
    max_frames: Option<Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyDict>> {
    let screens = match calibration_screens {
        Some(c) => count("calibration_screens", &c, pw::curves::MAX_CALIBRATION_SCREENS)?,
        None => pw::curves::CALIBRATION_SCREENS,
    };
    // the detector does not enter: a noiseless one
    let run = run(
        &psd_nm2m2,
        dk,
        telescope,
        &n_sub,
        wavelength_m,
        pixel_scale_rad,
        &window_px,
        centroider,
        [0.0, 0.0, 1.0, 0.0],
        remove_tilt,
        oversample,
        Some(&frames),
        &seed,
    )?;
    let target = match floor_rel_se {
        None => None,
        Some(relative) => Some(pw::FloorTarget {
            relative,
            absolute: floor_abs_se,
            max_frames: match max_frames {
                Some(m) => count("max_frames", &m, pw::MAX_FRAMES)?,
                None => run.frames,
            },
        }),
    };
    let r = interruptible(py, |cancel| {
        let sim = pw::Simulator::with_calibration(run.spec, &run.psd, run.grid, run.seed, screens)?;
        pw::response_to_target(&sim, run.frames, target, run.seed, cancel)
    })?;
    let w = r.window_response();
    let d = PyDict::new(py);
    d.set_item("in_window", w.in_window)?;
    // per axis of the image: a star at (d, 0) has x radial (_r), y tangential (_t)
    for (name, v) in [
        ("gain", w.gain),
        ("moment", w.moment),
        ("pixel_moment", w.pixel_moment),
        ("floor", w.floor),
        ("calibrated_gain", r.gain),
        ("photon", r.photon),
        ("pixel", r.pixel),
        ("photon_se", r.photon_se),
        ("pixel_se", r.pixel_se),
        ("floor_se", r.floor_se),
    ] {
        d.set_item(format!("{name}_r"), v[0])?;
        d.set_item(format!("{name}_t"), v[1])?;
    }
    d.set_item("window", r.window)?;
    d.set_item("frames", r.frames)?;
    Ok(d)
}

/// The single-frame pixel sensor: `measure(tilt_x_rad, tilt_y_rad, photons)` draws a fresh
/// residual screen, adds the tilt, images, detects and returns the gain-corrected slope (rad).
#[pyclass(name = "PixelSensor", module = "skycov._core")]
pub struct PyPixelSensor {
    inner: pw::PixelSensor,
    rng: SplitMix64,
}

#[pymethods]
impl PyPixelSensor {
    #[new]
    #[pyo3(signature = (psd_nm2m2, dk, telescope, n_sub, wavelength_m, pixel_scale_rad, window_px, centroider, background_e, read_noise_e, excess_variance, seed, threshold=0.0, remove_tilt=true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        psd_nm2m2: PyReadonlyArray2<'_, f64>,
        dk: f64,
        telescope: &PyTelescope,
        n_sub: Bound<'_, PyAny>,
        wavelength_m: f64,
        pixel_scale_rad: f64,
        window_px: Bound<'_, PyAny>,
        centroider: &str,
        background_e: f64,
        read_noise_e: f64,
        excess_variance: f64,
        seed: Bound<'_, PyAny>,
        threshold: f64,
        remove_tilt: bool,
    ) -> Result<Self> {
        // the automatic oversampling and no frame count (a single-frame sensor)
        let Run {
            grid,
            psd,
            spec,
            seed,
            ..
        } = run(
            &psd_nm2m2,
            dk,
            telescope,
            &n_sub,
            wavelength_m,
            pixel_scale_rad,
            &window_px,
            centroider,
            [background_e, read_noise_e, excess_variance, threshold],
            remove_tilt,
            None,
            None,
            &seed,
        )?;
        let inner = py.detach(|| pw::PixelSensor::new(spec, &psd, grid, seed))?;
        Ok(PyPixelSensor {
            inner,
            rng: pw::frame_rng(seed, 3, 0),
        })
    }

    /// Gain-corrected slope (rad, x and y) of one frame.
    fn measure(&mut self, tilt_x_rad: f64, tilt_y_rad: f64, photons: f64) -> Result<(f64, f64)> {
        if !(tilt_x_rad.is_finite() && tilt_y_rad.is_finite() && photons.is_finite() && photons >= 0.0) {
            return Err(invalid(
                "measure",
                format!("({tilt_x_rad}, {tilt_y_rad}, {photons})"),
                "finite tilts (rad) and photons ≥ 0",
            ));
        }
        let [x, y] = self
            .inner
            .measure([tilt_x_rad, tilt_y_rad], photons, &mut self.rng);
        Ok((x, y))
    }

    /// The calibrated centroid gain per axis.
    #[getter]
    fn gain(&self) -> (f64, f64) {
        (self.inner.sim.gain[0], self.inner.sim.gain[1])
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(noise_curve, m)?)?;
    m.add_function(wrap_pyfunction!(window_response, m)?)?;
    m.add_class::<PyPixelSensor>()?;
    Ok(())
}
