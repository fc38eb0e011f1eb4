//! Input checks of the covariance paths: source heights, directions, per-layer vectors.

use super::model::CovarianceModel;
use crate::atmosphere::Atmosphere;
use crate::error::{Error, Result};

pub(super) fn check_source(name: &str, h: f64, atm: &Atmosphere) -> Result<f64> {
    let hmax = atm
        .layers()
        .iter()
        .filter(|l| l.weight > 0.0)
        .map(|l| l.height_m)
        .fold(0.0, f64::max);
    if h.is_nan() || h <= hmax {
        return Err(Error::invalid(
            name,
            h,
            format!(
                "source height must exceed the highest turbulent layer ({hmax} m); use inf for natural stars"
            ),
        ));
    }
    Ok(h * atm.airmass())
}

pub(super) fn check_direction(name: &str, x: f64, y: f64) -> Result<()> {
    if !(x.is_finite() && y.is_finite()) {
        return Err(Error::invalid(
            name,
            format!("({x}, {y})"),
            "directions must be finite",
        ));
    }
    Ok(())
}

pub(super) fn check_directions(name: &str, dirs: &[(f64, f64)]) -> Result<()> {
    if dirs.is_empty() {
        return Err(Error::invalid(name, "[]", "at least one direction is needed"));
    }
    for (i, &(x, y)) in dirs.iter().enumerate() {
        check_direction(&format!("{name}[{i}]"), x, y)?;
    }
    Ok(())
}

impl CovarianceModel {
    /// Per-layer vectors (displacements, winds) of a frozen-flow evaluation: natural stars
    /// only, one finite pair per profile layer.
    pub(super) fn check_per_layer(&self, name: &str, what: &str, v: &[(f64, f64)]) -> Result<()> {
        if !self.is_ngs() {
            return Err(Error::invalid(
                "source_height_m",
                "finite",
                "per-layer frozen-flow displacements (temporal prediction) are for natural stars",
            ));
        }
        if v.len() != self.n_profile_layers {
            return Err(Error::invalid(
                name,
                format!("{} values", v.len()),
                format!("one {what} per profile layer ({})", self.n_profile_layers),
            ));
        }
        for (i, d) in v.iter().enumerate() {
            check_direction(&format!("{name}[{i}]"), d.0, d.1)?;
        }
        Ok(())
    }
}
