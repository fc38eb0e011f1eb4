//! Zernike modes (Noll indexing, radial polynomials, grids, pupil Fourier transforms) and the
//! Bessel functions behind them.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use skycov_core as core;

use crate::convert::{count, elements, integer, reshape3, Array1Py, Array3Py, ComplexArray};
use crate::error::{invalid, Result};

#[pyfunction]
fn noll_to_nm(j: u32) -> Result<(u32, u32)> {
    let m = core::Mode::from_noll(j)?;
    Ok((m.n, m.m))
}

/// Noll index of (n, m); `sine` selects the sin(mθ) member of an m > 0 pair.
#[pyfunction]
#[pyo3(signature = (n, m, sine=false))]
fn nm_to_noll(n: u32, m: u32, sine: bool) -> Result<u32> {
    let az = if sine {
        core::zernike::Azimuth::Sin
    } else {
        core::zernike::Azimuth::Cos
    };
    Ok(core::zernike::nm_to_noll(n, m, az)?)
}

#[pyfunction]
fn zernike_radial<'py>(
    py: Python<'py>,
    n: u32,
    m: u32,
    rho: PyReadonlyArray1<'py, f64>,
) -> Result<Array1Py<'py>> {
    if m > n || (n - m) % 2 == 1 {
        return Err(invalid(
            "m",
            m,
            format!("need 0 ≤ m ≤ n and n − m even (n = {n})"),
        ));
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
    n_pix: Bound<'py, PyAny>,
    obstruction: f64,
) -> Result<Array3Py<'py>> {
    let n = integer("n_pix", &n_pix)?;
    if n <= 0 {
        return Err(invalid("n_pix", n, "need at least one pixel"));
    }
    let n_pix = usize::try_from(n).map_err(|_| invalid("n_pix", n, "too large"))?;
    // the binding's wording of the size bound (pinned by tests/test_core_stubs.py); the core's
    // `grid` checks the same 2^28 bound, the side (≤ 8192) and the obstruction
    elements(
        "n_pix",
        n_pix,
        &[modes.len(), n_pix, n_pix],
        "the grid (n_modes × n_pix²)",
    )?;
    let ms: Vec<core::Mode> = modes
        .iter()
        .map(|&j| core::Mode::from_noll(j))
        .collect::<core::Result<_>>()?;
    let v = py.detach(|| core::zernike::grid(&ms, n_pix, obstruction))?;
    Ok(reshape3(v, (ms.len(), n_pix, n_pix)).into_pyarray(py))
}

/// Pupil Fourier transform M_j(f, φ) for diameter D (complex array).
#[pyfunction]
fn zernike_ft<'py>(
    py: Python<'py>,
    j: u32,
    f: PyReadonlyArray1<'py, f64>,
    phi: PyReadonlyArray1<'py, f64>,
    diameter_m: f64,
) -> Result<ComplexArray<'py>> {
    let mode = core::Mode::from_noll(j)?;
    let (f, phi) = (f.as_slice()?, phi.as_slice()?);
    if f.len() != phi.len() {
        return Err(invalid(
            "phi",
            format!("{} values", phi.len()),
            format!("must have the length of f ({})", f.len()),
        ));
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
    n: Bound<'py, PyAny>,
    x: PyReadonlyArray1<'py, f64>,
) -> Result<Array1Py<'py>> {
    let n = count("n", &n, core::special::BESSEL_MAX_ORDER)?;
    let x = x.as_slice()?;
    Ok(x.iter()
        .map(|&v| core::special::bessel_j(n, v))
        .collect::<Vec<_>>()
        .into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(noll_to_nm, m)?)?;
    m.add_function(wrap_pyfunction!(nm_to_noll, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_radial, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_grid, m)?)?;
    m.add_function(wrap_pyfunction!(zernike_ft, m)?)?;
    m.add_function(wrap_pyfunction!(bessel_j, m)?)?;
    Ok(())
}
