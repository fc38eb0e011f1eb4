//! Tip/tilt tomography: the linear estimate's error terms (MMSE or a given reconstructor) and
//! the GLAO-average / virtual-DM reconstructors.

use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use skycov_core as core;

use crate::convert::{reshape2, Array2Py};
use crate::error::{invalid, Result};

fn flat(x: &PyReadonlyArray2<'_, f64>) -> Vec<f64> {
    x.as_array().iter().copied().collect()
}

/// Error terms (aniso[2], noise[2]) and reconstructor (2 × nm) of a linear tip/tilt estimate:
/// MMSE when `r` is None, else the given reconstructor (see skycov-core tomography).
#[pyfunction]
#[pyo3(signature = (cxx, cyx, cyy, noise, h=None, r=None))]
#[allow(clippy::type_complexity)]
fn tomography_terms<'py>(
    py: Python<'py>,
    cxx: PyReadonlyArray2<'py, f64>,
    cyx: PyReadonlyArray2<'py, f64>,
    cyy: PyReadonlyArray2<'py, f64>,
    noise: PyReadonlyArray2<'py, f64>,
    h: Option<PyReadonlyArray2<'py, f64>>,
    r: Option<PyReadonlyArray2<'py, f64>>,
) -> Result<(([f64; 2], [f64; 2]), Array2Py<'py>)> {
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
            let t = p.mmse_terms(&mut ws)?;
            (t, ws.r[..2 * nm].to_vec())
        }
        Some(r) => {
            let rv = flat(&r);
            (p.assess(&rv, &mut ws)?, rv)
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
) -> Result<Array2Py<'py>> {
    use core::tomography::Reconstructor;
    let kind = match kind {
        "glao" => Reconstructor::GlaoAverage,
        "virtual_dm" => Reconstructor::VirtualDm { altitude_m },
        other => return Err(invalid("kind", format!("{other:?}"), "'glao' or 'virtual_dm'")),
    };
    if directions.len() != tilt_noise.len() {
        return Err(invalid(
            "tilt_noise",
            format!("{} covariances", tilt_noise.len()),
            format!("one 2×2 covariance per direction ({})", directions.len()),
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
    core::tomography::tilt_reconstructor(kind, &stars, science, pupil_radius_m, &mut r)?;
    Ok(reshape2(r, 2, 2 * directions.len()).into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(tomography_terms, m)?)?;
    m.add_function(wrap_pyfunction!(tilt_reconstructor, m)?)?;
    Ok(())
}
