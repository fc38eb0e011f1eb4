//! Sub-aperture slope noise of the natural-star sensor: detector, centroider and spot.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use skycov_core as core;

use crate::convert::SeriesPair;
use crate::error::{invalid, Result};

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
/// measured on the physical-optics images (in_window, gain, moment, pixel_moment, floor;
/// `_core.window_response`) in place of the Gaussian spot's; the SNR stays the spot's.
#[pyfunction]
#[pyo3(signature = (centroider, window_px, pixel_scale_rad, read_noise_e, excess_noise, aliasing_var, n_ph, background_e, strehl, core_fwhm_rad, halo_fwhm_rad, window_response=None))]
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
    window_response: Option<[f64; 5]>,
) -> Result<SeriesPair<'py>> {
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
        Some([in_window, gain, moment, pixel_moment, floor]) => {
            let w = WindowResponse {
                in_window,
                gain,
                moment,
                pixel_moment,
                floor,
            };
            w.check("window_response")?;
            Some(w)
        }
        None => None,
    };
    let response = det.response_of(&spot, measured.as_ref());
    let (v, s): (Vec<f64>, Vec<f64>) = n_ph
        .as_slice()?
        .iter()
        .map(|&n| {
            let r = det.slope_noise_with(&response, n, background_e);
            (r.var, r.snr)
        })
        .unzip();
    Ok((v.into_pyarray(py), s.into_pyarray(py)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(slope_noise, m)?)?;
    Ok(())
}
