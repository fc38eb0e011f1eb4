//! The slope-space study problem of `skycov.tomography` (seed Fig. 8): its error terms and
//! reconstructor, each star's least-squares tip/tilt, and the frozen-flow footprint
//! displacements (see skycov-core `tomography::study`, `covariance::displacement`).

use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use skycov_core as core;

use crate::atmosphere::PyAtmosphere;
use crate::convert::{reshape2, Array2Py};
use crate::error::{invalid, Result};

fn flat(x: &PyReadonlyArray2<'_, f64>) -> Vec<f64> {
    x.as_array().iter().copied().collect()
}

/// Error terms (aniso[2], noise[2], m²) and reconstructor (2 × K·n_slopes) of the slope-space
/// problem: stars (rad), dimensionless D_u ((2 n_valid) × n_truth), slope noise per star
/// (rad²), the estimator's `n_est` modes, "mmse", "glao" or "virtual_dm" (at `altitude_m`).
#[pyfunction]
#[pyo3(signature = (cxx, cyx, cyy, d_u, diameter_m, stars, science, slope_noise, n_est, reconstructor, altitude_m=0.0))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn slope_space_error<'py>(
    py: Python<'py>,
    cxx: PyReadonlyArray2<'py, f64>,
    cyx: PyReadonlyArray2<'py, f64>,
    cyy: PyReadonlyArray2<'py, f64>,
    d_u: PyReadonlyArray2<'py, f64>,
    diameter_m: f64,
    stars: Vec<(f64, f64)>,
    science: (f64, f64),
    slope_noise: Vec<f64>,
    n_est: usize,
    reconstructor: &str,
    altitude_m: f64,
) -> Result<(([f64; 2], [f64; 2]), Array2Py<'py>)> {
    use core::tomography::Reconstructor;
    let kind = match reconstructor {
        "mmse" => Reconstructor::Mmse,
        "glao" => Reconstructor::GlaoAverage,
        "virtual_dm" => Reconstructor::VirtualDm { altitude_m },
        other => {
            return Err(invalid(
                "reconstructor",
                format!("{other:?}"),
                "'mmse', 'glao' or 'virtual_dm'",
            ))
        }
    };
    let n_truth = d_u.as_array().shape()[1];
    let (c, y, yy, du) = (flat(&cxx), flat(&cyx), flat(&cyy), flat(&d_u));
    let (t, r) = py.detach(|| {
        let s = core::tomography::SlopeStudy {
            d_u: &du,
            n_truth,
            n_est,
            diameter_m,
            stars_rad: &stars,
            science_rad: science,
            slope_noise: &slope_noise,
            cxx: &c,
            cyx: &y,
            cyy: &yy,
        };
        core::tomography::slope_space_error(&s, kind)
    })?;
    let nm = r.len() / 2;
    Ok(((t.aniso, t.noise), reshape2(r, 2, nm).into_pyarray(py)))
}

/// Least-squares tip/tilt of one star from its slopes: the 2 × n_slopes operator (m per rad)
/// and the noise per unit slope variance (D/2)²(D_ttᵀD_tt)⁻¹ (2 × 2, m² per rad²).
#[pyfunction]
fn least_squares_tilt<'py>(
    py: Python<'py>,
    d_u: PyReadonlyArray2<'py, f64>,
    diameter_m: f64,
) -> Result<(Array2Py<'py>, Array2Py<'py>)> {
    let n_modes = d_u.as_array().shape()[1];
    let (e, shape) = core::tomography::least_squares_tilt(&flat(&d_u), n_modes, diameter_m)?;
    let ns = e.len() / 2;
    Ok((
        reshape2(e, 2, ns).into_pyarray(py),
        reshape2(shape.to_vec(), 2, 2).into_pyarray(py),
    ))
}

/// Frozen-flow footprint displacement (m) of every profile layer, h_l (θ_star − θ_sci) +
/// v_l Δt, for a star and the science direction (rad), Δt = `dt_s` ahead.
#[pyfunction]
fn frozen_flow_displacements(
    atm: &PyAtmosphere,
    star: (f64, f64),
    science: (f64, f64),
    dt_s: f64,
) -> Result<Vec<(f64, f64)>> {
    Ok(core::covariance::displacement::frozen_flow_displacements(
        &atm.inner, star, science, dt_s,
    )?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(slope_space_error, m)?)?;
    m.add_function(wrap_pyfunction!(least_squares_tilt, m)?)?;
    m.add_function(wrap_pyfunction!(frozen_flow_displacements, m)?)?;
    Ok(())
}
