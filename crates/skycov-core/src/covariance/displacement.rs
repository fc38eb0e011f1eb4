//! Frozen-flow footprint displacement: the one home of d_l = h_l (θ_star − θ_sci) + v_l Δt
//! [seed §4.2, "adjusting the angles over which the correlations are computed"; Correia et al.
//! 2015; docs/conventions.md]. Layer l at line-of-sight range h_l, moving with wind v_l: the
//! star's footprint sits h_l (θ_star − θ_sci) from the science footprint, and Δt later the
//! science footprint has moved by v_l Δt. [`CovarianceModel::block_exact_displaced`] and the
//! frozen-flow table ([`super::predicted`]) take these displacements.
//!
//! [`CovarianceModel::block_exact_displaced`]: super::CovarianceModel::block_exact_displaced

use crate::atmosphere::{Atmosphere, Layer};
use crate::error::{Error, Result};

/// Wind vector (vx, vy) of a layer, m/s: where the layer moves towards (docs/conventions.md).
pub fn layer_wind_mps(layer: &Layer) -> (f64, f64) {
    (
        layer.wind_speed_mps * layer.wind_dir_rad.cos(),
        layer.wind_speed_mps * layer.wind_dir_rad.sin(),
    )
}

/// Footprint displacement (m) of one layer at line-of-sight range `range_m` with wind
/// `wind_mps`, for the angular offset `offset_rad` = θ_star − θ_sci and the delay `dt_s`.
#[inline]
pub fn footprint_displacement(
    range_m: f64,
    wind_mps: (f64, f64),
    offset_rad: (f64, f64),
    dt_s: f64,
) -> (f64, f64) {
    (
        range_m * offset_rad.0 + wind_mps.0 * dt_s,
        range_m * offset_rad.1 + wind_mps.1 * dt_s,
    )
}

/// Footprint displacement (m) of every profile layer of `atm` (layers of zero weight
/// included, in profile order) for a star at `star_rad` seen from `science_rad`, Δt = `dt_s`
/// ahead (0: no prediction).
pub fn frozen_flow_displacements(
    atm: &Atmosphere,
    star_rad: (f64, f64),
    science_rad: (f64, f64),
    dt_s: f64,
) -> Result<Vec<(f64, f64)>> {
    if !dt_s.is_finite() {
        return Err(Error::invalid("dt_s", dt_s, "a finite delay in seconds"));
    }
    for (name, d) in [("star_rad", star_rad), ("science_rad", science_rad)] {
        if !(d.0.is_finite() && d.1.is_finite()) {
            return Err(Error::invalid(name, format!("{d:?}"), "a finite direction (rad)"));
        }
    }
    let offset = (star_rad.0 - science_rad.0, star_rad.1 - science_rad.1);
    Ok(atm
        .layers()
        .iter()
        .enumerate()
        .map(|(l, layer)| footprint_displacement(atm.range_m(l), layer_wind_mps(layer), offset, dt_s))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_layer_by_hand() {
        // h = 10 km at zenith, wind 20 m/s towards +y; star 10″ along +x from the science:
        // d = (1e4 · 10″ in rad, 20 · 0.01) by hand
        let atm = Atmosphere::new(&[10e3], &[1.0], &[20.0], &[90.0], 0.15, 25.0, 0.0).unwrap();
        let as_rad = std::f64::consts::PI / 180.0 / 3600.0;
        let d = frozen_flow_displacements(&atm, (10.0 * as_rad, 0.0), (0.0, 0.0), 0.01).unwrap();
        assert_eq!(d.len(), 1);
        assert!((d[0].0 - 1e4 * 10.0 * as_rad).abs() < 1e-15, "{d:?}");
        assert!((d[0].1 - 0.2).abs() < 1e-15, "{d:?}");
        assert!(frozen_flow_displacements(&atm, (0.0, 0.0), (0.0, 0.0), f64::NAN).is_err());
    }
}
