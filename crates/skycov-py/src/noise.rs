//! Sub-aperture slope noise of the natural-star sensor: detector, centroider and spot.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use skycov_core as core;

use crate::error::{invalid, Result};
use pyo3::types::PyTuple;

/// The centroider by its Python name ("quad_cell", "cog" with a window in pixels).
pub fn centroider(name: &str, window_px: u32) -> Result<core::noise::Centroider> {
    match name {
        "quad_cell" => Ok(core::noise::Centroider::QuadCell),
        "cog" => Ok(core::noise::Centroider::Cog { window_px }),
        other => Err(invalid(
            "centroider",
            format!("{other:?}"),
            "'quad_cell' or 'cog'",
        )),
    }
}

/// Slope noise variance (rad² per axis) and SNR of one sub-aperture for arrays of photon
/// counts and spots (see skycov-core noise). `window_response`: the window's noise fields
/// measured on the physical-optics images (in_window, gain_r, gain_t, moment_r, moment_t,
/// pixel_moment_r, pixel_moment_t, floor_r, floor_t: radial and tangential axes;
/// `_core.window_response`) in place of the Gaussian spot's; the SNR stays the spot's. The
/// variance is the mean of the two axes, (σ_r² + σ_t²)/2, or with `per_axis` the pair
/// (σ_r², σ_t²): the result is then (var_r, var_t, snr).
#[pyfunction]
#[pyo3(signature = (centroider, window_px, pixel_scale_rad, read_noise_e, excess_noise, aliasing_var, n_ph, background_e, strehl, core_fwhm_rad, halo_fwhm_rad, window_response=None, per_axis=false))]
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
    window_response: Option<[f64; 9]>,
    per_axis: bool,
) -> Result<Bound<'py, PyTuple>> {
    use core::noise::{Detector, Spot, WindowResponse};
    let det = Detector {
        centroider: self::centroider(centroider, window_px)?,
        pixel_scale: pixel_scale_rad,
        read_noise_e,
        excess_noise,
        aliasing_var,
    };
    det.check()?;
    let spot = Spot {
        strehl,
        core_fwhm: core_fwhm_rad,
        halo_fwhm: halo_fwhm_rad,
    };
    let measured = match window_response {
        Some([in_window, g_r, g_t, m_r, m_t, p_r, p_t, f_r, f_t]) => {
            let w = WindowResponse {
                in_window,
                gain: [g_r, g_t],
                moment: [m_r, m_t],
                pixel_moment: [p_r, p_t],
                floor: [f_r, f_t],
            };
            w.check("window_response")?;
            Some(w)
        }
        None => None,
    };
    let [rr, rt] = det.responses_of(&spot, measured.as_ref());
    let n_ph = n_ph.as_slice()?;
    let (mut vr, mut vt, mut s) = (Vec::new(), Vec::new(), Vec::new());
    for &n in n_ph {
        let r = det.slope_noise_with(&rr, n, background_e);
        vr.push(r.var);
        vt.push(det.slope_noise_with(&rt, n, background_e).var);
        s.push(r.snr);
    }
    if per_axis {
        return Ok(PyTuple::new(
            py,
            [
                vr.into_pyarray(py).into_any(),
                vt.into_pyarray(py).into_any(),
                s.into_pyarray(py).into_any(),
            ],
        )?);
    }
    // the mean of the axes ((v + v)/2 = v exactly for the isotropic analytic spot)
    let v: Vec<f64> = vr.iter().zip(&vt).map(|(a, b)| 0.5 * (a + b)).collect();
    Ok(PyTuple::new(
        py,
        [v.into_pyarray(py).into_any(), s.into_pyarray(py).into_any()],
    )?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(slope_noise, m)?)?;
    Ok(())
}
