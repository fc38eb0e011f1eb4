//! The Z-tilt of any direction at any time, measured on frozen-flow layer screens: the
//! coefficient convention of the budget (its covariance table holds Noll Z₂/Z₃ coefficients of
//! the full disc of diameter D, [`crate::covariance`]), so the two compare term by term.
//!
//! Direction θ at time t sees, through layer l at line-of-sight range h_l moving with the
//! wind v_l ([`layer_wind_mps`], where the layer moves towards), the screen φ_l(r + h_l θ − v_l t)
//! (natural stars: no cone); its tip/tilt is Σ_l A_l(h_l θ − v_l t), A_l the layer's
//! [`ModeMaps`]. The same displacement h_l Δθ + v_l Δt as [`crate::covariance::displacement`].

use super::screens::{side_for, ModeMaps};
use crate::atmosphere::Atmosphere;
use crate::covariance::displacement::layer_wind_mps;
use crate::error::{Error, Result};
use crate::math::rng::mix64;

/// Largest total memory of the layer maps (bytes): 1 GiB.
pub const MAX_MAP_BYTES: usize = 1 << 30;

/// One layer: its range, wind and maps.
#[derive(Clone, Debug)]
struct Layer {
    range_m: f64,
    wind_mps: (f64, f64),
    maps: ModeMaps,
}

/// The turbulence of a profile as layer maps.
#[derive(Clone, Debug)]
pub struct Turbulence {
    layers: Vec<Layer>,
}

impl Turbulence {
    /// Layer maps of `atm` for a pupil of `diameter_m` sampled by `pupil_px` pixels across, each
    /// screen covering the wind's travel over `duration_s` plus the footprints of directions up
    /// to `max_offset_rad` off axis (periodic beyond [`super::screens::MAX_SIDE`] pixels would
    /// be an error: sides are chosen to cover the run); deterministic in `seed`.
    pub fn new(
        atm: &Atmosphere,
        diameter_m: f64,
        pupil_px: usize,
        duration_s: f64,
        max_offset_rad: f64,
        seed: u64,
    ) -> Result<Self> {
        if !(8..=64).contains(&pupil_px) {
            return Err(Error::invalid(
                "pupil_px",
                pupil_px,
                "pixels across the pupil, in [8, 64]",
            ));
        }
        let dx = diameter_m / pupil_px as f64;
        let mut plan = Vec::new();
        let mut bytes = 0usize;
        for (l, layer) in atm.layers().iter().enumerate() {
            if layer.weight <= 0.0 {
                continue;
            }
            let range = atm.range_m(l);
            let wind = layer_wind_mps(layer);
            let travel = wind.0.hypot(wind.1) * duration_s;
            let extent = travel + 2.0 * range * max_offset_rad + 2.0 * diameter_m;
            let n = side_for(extent, atm.l0_m(), dx, pupil_px, "duration_s")?;
            bytes = bytes.saturating_add(ModeMaps::bytes(n));
            plan.push((l, range, wind, n));
        }
        if bytes > MAX_MAP_BYTES {
            return Err(Error::invalid(
                "duration_s",
                format!("{duration_s} s ({} MiB of layer screens)", bytes >> 20),
                format!(
                    "the screens are bounded by {} MiB: shorten the run",
                    MAX_MAP_BYTES >> 20
                ),
            ));
        }
        let mut layers = Vec::with_capacity(plan.len());
        for (l, range, wind, n) in plan {
            let w = atm.layers()[l].weight;
            let maps = ModeMaps::new(n, dx, pupil_px, atm, w, mix64(seed ^ mix64(l as u64 + 1)))?;
            layers.push(Layer {
                range_m: range,
                wind_mps: wind,
                maps,
            });
        }
        Ok(Turbulence { layers })
    }

    /// Noll tip and tilt (m) seen in direction `theta` (rad) at time `t_s`.
    #[inline]
    pub fn tilt(&self, theta: (f64, f64), t_s: f64) -> [f64; 2] {
        let mut out = [0.0; 2];
        for l in &self.layers {
            let x = l.range_m * theta.0 - l.wind_mps.0 * t_s;
            let y = l.range_m * theta.1 - l.wind_mps.1 * t_s;
            let a = l.maps.at(x, y);
            out[0] += a[0];
            out[1] += a[1];
        }
        out
    }

    /// Number of layer screens.
    pub fn n_layers(&self) -> usize {
        self.layers.len()
    }
}
