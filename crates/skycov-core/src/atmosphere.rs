//! Layered turbulence: Cn2 profile, von Kármán spectrum, zenith-angle scaling, derived quantities.
//!
//! Conventions (docs/conventions.md): r0 is given at 500 nm and at zenith; at zenith angle z the
//! line of sight sees r0·cos(z)^{3/5} and layer ranges h/cos(z) [Roddier 1981, §3.5]. Layer
//! weights are fractions of ∫Cn2 and are renormalised to sum to 1.

use crate::error::{positive, Error, Result};
use std::f64::consts::PI;

/// Reference wavelength of r0, metres.
pub const LAMBDA_REF_M: f64 = 500e-9;

/// Constant of the von Kármán phase PSD W(f) = c r0^{-5/3} (f² + 1/L0²)^{-11/6}:
/// c = (24/5 Γ(6/5))^{5/6} Γ(11/6)² / (2 π^{11/3}) [Noll 1976, eq. 16; Conan 2000], evaluated
/// once (the test checks it against the Gamma-function expression).
pub const VK_CONSTANT: f64 = 0.022_895_587_108_555_19;

/// The von Kármán constant (see [`VK_CONSTANT`]).
pub fn vk_constant() -> f64 {
    VK_CONSTANT
}

/// One turbulent layer (height above the telescope at zenith).
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    pub height_m: f64,
    pub weight: f64,
    pub wind_speed_mps: f64,
    /// Direction the layer moves towards, radians from +x towards +y.
    pub wind_dir_rad: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Atmosphere {
    layers: Vec<Layer>,
    r0_m: f64,
    l0_m: f64,
    zenith_rad: f64,
    renormalised_from: Option<f64>,
}

impl Atmosphere {
    /// Build and validate a profile. `l0_m` may be `f64::INFINITY` (Kolmogorov).
    /// Weights need not sum to 1: they are renormalised and the original sum is kept
    /// (see [`Atmosphere::renormalised_from`]) so that callers can warn.
    pub fn new(
        heights_m: &[f64],
        weights: &[f64],
        wind_speed_mps: &[f64],
        wind_dir_deg: &[f64],
        r0_m: f64,
        l0_m: f64,
        zenith_deg: f64,
    ) -> Result<Self> {
        let n = heights_m.len();
        if n == 0 {
            return Err(Error::invalid("heights_m", "[]", "at least one layer is needed"));
        }
        for (name, len) in [
            ("weights", weights.len()),
            ("wind_speed_mps", wind_speed_mps.len()),
            ("wind_dir_deg", wind_dir_deg.len()),
        ] {
            if len != n {
                return Err(Error::invalid(
                    name,
                    format!("{len} values"),
                    format!("must have one value per layer, as heights_m ({n})"),
                ));
            }
        }
        for (i, &h) in heights_m.iter().enumerate() {
            if !(h.is_finite() && h >= 0.0) {
                return Err(Error::invalid(
                    format!("heights_m[{i}]"),
                    h,
                    "layer heights must be finite and ≥ 0 m",
                ));
            }
        }
        for (i, &w) in weights.iter().enumerate() {
            if !(w.is_finite() && w >= 0.0) {
                return Err(Error::invalid(
                    format!("weights[{i}]"),
                    w,
                    "Cn2 weights must be finite and ≥ 0",
                ));
            }
        }
        for (i, &v) in wind_speed_mps.iter().enumerate() {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    format!("wind_speed_mps[{i}]"),
                    v,
                    "wind speeds must be finite and ≥ 0 m/s",
                ));
            }
        }
        for (i, &d) in wind_dir_deg.iter().enumerate() {
            if !d.is_finite() {
                return Err(Error::invalid(
                    format!("wind_dir_deg[{i}]"),
                    d,
                    "wind directions must be finite (degrees)",
                ));
            }
        }
        let total: f64 = weights.iter().sum();
        if total <= 0.0 {
            return Err(Error::invalid(
                "weights",
                format!("sum {total}"),
                "at least one layer must have a weight > 0",
            ));
        }
        positive("r0_m", r0_m)?;
        if l0_m.is_nan() || l0_m <= 0.0 {
            return Err(Error::invalid(
                "L0_m",
                l0_m,
                "outer scale must be > 0 m (inf allowed)",
            ));
        }
        if !(zenith_deg.is_finite() && (0.0..80.0).contains(&zenith_deg)) {
            return Err(Error::invalid(
                "zenith_deg",
                zenith_deg,
                "must be in [0, 80) degrees",
            ));
        }
        // Weights within 1e-9 of summing to 1 are kept as given, so that a profile written
        // out and read back is bit for bit the same (renormalising again would move the last
        // bits).
        let (renormalised_from, scale) = if (total - 1.0).abs() > 1e-9 {
            (Some(total), 1.0 / total)
        } else {
            (None, 1.0)
        };
        let layers = (0..n)
            .map(|i| Layer {
                height_m: heights_m[i],
                weight: weights[i] * scale,
                wind_speed_mps: wind_speed_mps[i],
                wind_dir_rad: wind_dir_deg[i].to_radians(),
            })
            .collect();
        Ok(Atmosphere {
            layers,
            r0_m,
            l0_m,
            zenith_rad: zenith_deg.to_radians(),
            renormalised_from,
        })
    }

    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }
    /// r0 at 500 nm at zenith, as given.
    pub fn r0_zenith_m(&self) -> f64 {
        self.r0_m
    }
    pub fn l0_m(&self) -> f64 {
        self.l0_m
    }
    pub fn zenith_rad(&self) -> f64 {
        self.zenith_rad
    }
    /// Sum of the weights as given, when it differed from 1 (they were renormalised).
    pub fn renormalised_from(&self) -> Option<f64> {
        self.renormalised_from
    }
    /// Airmass sec(z).
    pub fn airmass(&self) -> f64 {
        1.0 / self.zenith_rad.cos()
    }
    /// r0 along the line of sight at 500 nm: r0 cos(z)^{3/5}.
    pub fn r0_los_m(&self) -> f64 {
        self.r0_m * self.zenith_rad.cos().powf(0.6)
    }
    /// r0 along the line of sight at wavelength λ: r0 (λ/500 nm)^{6/5}.
    pub fn r0_at(&self, wavelength_m: f64) -> f64 {
        self.r0_los_m() * (wavelength_m / LAMBDA_REF_M).powf(1.2)
    }
    /// Range of layer `l` along the line of sight, h/cos z.
    pub fn range_m(&self, l: usize) -> f64 {
        self.layers[l].height_m * self.airmass()
    }
    /// Highest layer range along the line of sight.
    pub fn max_range_m(&self) -> f64 {
        (0..self.layers.len())
            .map(|l| self.range_m(l))
            .fold(0.0, f64::max)
    }

    /// Von Kármán phase PSD at 500 nm along the line of sight, rad² m² at f cycles/m.
    pub fn phase_psd(&self, f: f64) -> f64 {
        self.phase_psd_sq(f * f)
    }

    /// [`Atmosphere::phase_psd`] as a function of f² (saves a square root in quadratures).
    pub fn phase_psd_sq(&self, f2: f64) -> f64 {
        let inv_l0_sq = if self.l0_m.is_finite() {
            1.0 / (self.l0_m * self.l0_m)
        } else {
            0.0
        };
        VK_CONSTANT * self.r0_los_m().powf(-5.0 / 3.0) * (f2 + inv_l0_sq).powf(-11.0 / 6.0)
    }

    /// Seeing FWHM (arcsec) at λ for Kolmogorov turbulence, 0.9759 λ/r0 [Dierickx 1992].
    pub fn seeing_kolmogorov_arcsec(&self, wavelength_m: f64) -> f64 {
        0.9759 * wavelength_m / self.r0_at(wavelength_m) * RAD_TO_ARCSEC
    }

    /// Seeing FWHM (arcsec) with the outer-scale correction
    /// FWHM_vK = FWHM_K √(1 − 2.183 (r0/L0)^0.356) [Tokovinin 2002, PASP 114, 1156; valid for
    /// L0/r0 ≳ 20].
    pub fn seeing_arcsec(&self, wavelength_m: f64) -> f64 {
        let k = self.seeing_kolmogorov_arcsec(wavelength_m);
        if self.l0_m.is_finite() {
            let r = self.r0_at(wavelength_m) / self.l0_m;
            k * (1.0 - 2.183 * r.powf(0.356)).max(0.0).sqrt()
        } else {
            k
        }
    }

    /// Turbulence-weighted mean range h̄ = (Σ w_l (h_l/cos z)^{5/3})^{3/5}.
    pub fn mean_range_m(&self) -> f64 {
        (0..self.layers.len())
            .map(|l| self.layers[l].weight * self.range_m(l).powf(5.0 / 3.0))
            .sum::<f64>()
            .powf(0.6)
    }

    /// Turbulence-weighted mean wind speed v̄ = (Σ w_l v_l^{5/3})^{3/5}.
    pub fn mean_wind_mps(&self) -> f64 {
        self.layers
            .iter()
            .map(|l| l.weight * l.wind_speed_mps.powf(5.0 / 3.0))
            .sum::<f64>()
            .powf(0.6)
    }

    /// Isoplanatic angle θ0 = 0.3142 r0/h̄ (arcsec) at λ along the line of sight [Fried 1982;
    /// Roddier 1981: θ0 = (2.914/0.423)^{-3/5} r0 / h̄].
    pub fn theta0_arcsec(&self, wavelength_m: f64) -> f64 {
        let c = (2.914_f64 / 0.423).powf(-0.6);
        c * self.r0_at(wavelength_m) / self.mean_range_m() * RAD_TO_ARCSEC
    }

    /// Coherence time τ0 = 0.3142 r0/v̄ (seconds) at λ [Roddier 1981, same constant as θ0].
    pub fn tau0_s(&self, wavelength_m: f64) -> f64 {
        let c = (2.914_f64 / 0.423).powf(-0.6);
        let v = self.mean_wind_mps();
        if v == 0.0 {
            f64::INFINITY
        } else {
            c * self.r0_at(wavelength_m) / v
        }
    }
}

/// Radians to arcseconds.
pub const RAD_TO_ARCSEC: f64 = 180.0 * 3600.0 / PI;
/// Radians to milliarcseconds.
pub const RAD_TO_MAS: f64 = RAD_TO_ARCSEC * 1e3;

/// Tilt angle (mas) per metre of a Noll tip or tilt coefficient on a pupil of diameter
/// `diameter_m`: Z2 = 2ρ cos θ over the radius D/2 has the gradient 4a/D rad
/// (docs/conventions.md).
#[inline]
pub fn tilt_mas_per_m(diameter_m: f64) -> f64 {
    4.0 / diameter_m * RAD_TO_MAS
}

/// mas² per m² of tip/tilt coefficient variance: [`tilt_mas_per_m`] squared.
#[inline]
pub fn tilt_mas2_per_m2(diameter_m: f64) -> f64 {
    let k = tilt_mas_per_m(diameter_m);
    k * k
}

/// Telescope pupil: outer diameter and linear central obstruction ratio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Telescope {
    pub diameter_m: f64,
    pub obstruction: f64,
}

impl Telescope {
    pub fn new(diameter_m: f64, obstruction: f64) -> Result<Self> {
        positive("diameter_m", diameter_m)?;
        if !(obstruction.is_finite() && (0.0..1.0).contains(&obstruction)) {
            return Err(Error::invalid("obstruction", obstruction, "must be in [0, 1)"));
        }
        Ok(Telescope {
            diameter_m,
            obstruction,
        })
    }
    /// ELT: 39 m, linear obstruction 0.28 (data/elt_harmoni_parameters.csv).
    pub fn elt() -> Self {
        Telescope {
            diameter_m: 39.0,
            obstruction: 0.28,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vk_constant_value() {
        use crate::special::gamma;
        let c = (24.0 / 5.0 * gamma(6.0 / 5.0)).powf(5.0 / 6.0) * gamma(11.0 / 6.0).powi(2)
            / (2.0 * PI.powf(11.0 / 3.0));
        assert!((VK_CONSTANT / c - 1.0).abs() < 1e-13, "{c}");
        // c = 0.0228956 (Noll 1976 rounds it to 0.023).
        assert!((vk_constant() - 0.022_895_6).abs() < 5e-8);
    }

    #[test]
    fn renormalises_and_reports() {
        let a = Atmosphere::new(
            &[0.0, 1e4],
            &[2.0, 2.0],
            &[5.0, 20.0],
            &[0.0, 90.0],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        assert_eq!(a.renormalised_from(), Some(4.0));
        assert!((a.layers()[0].weight - 0.5).abs() < 1e-15);
    }

    #[test]
    fn zenith_scaling() {
        let a = Atmosphere::new(&[1e4], &[1.0], &[10.0], &[0.0], 0.15, 25.0, 60.0).unwrap();
        assert!((a.r0_los_m() - 0.15 * 0.5f64.powf(0.6)).abs() < 1e-12);
        assert!((a.range_m(0) - 2e4).abs() < 1e-8);
        // θ0 for one layer: 0.3142 r0_los / (h sec z)
        let th = a.theta0_arcsec(500e-9);
        let expect = (2.914f64 / 0.423).powf(-0.6) * 0.15 * 0.5f64.powf(0.6) / 2e4 * RAD_TO_ARCSEC;
        assert!((th - expect).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_name_the_argument() {
        let e = Atmosphere::new(&[0.0], &[1.0], &[1.0], &[0.0], -0.1, 25.0, 0.0).unwrap_err();
        assert!(e.to_string().contains("r0_m"));
        let e = Atmosphere::new(&[0.0], &[0.0], &[1.0], &[0.0], 0.1, 25.0, 0.0).unwrap_err();
        assert!(e.to_string().contains("weights"));
        let e = Atmosphere::new(&[0.0, 1.0], &[1.0], &[1.0], &[0.0], 0.1, 25.0, 0.0).unwrap_err();
        assert!(e.to_string().contains("weights"));
        let e = Atmosphere::new(&[f64::NAN], &[1.0], &[1.0], &[0.0], 0.1, 25.0, 0.0).unwrap_err();
        assert!(e.to_string().contains("heights_m[0]"));
        let e = Atmosphere::new(&[0.0], &[1.0], &[1.0], &[0.0], 0.1, f64::NAN, 0.0).unwrap_err();
        assert!(e.to_string().contains("L0_m"));
        assert!(Atmosphere::new(&[0.0], &[1.0], &[1.0], &[0.0], 0.1, f64::INFINITY, 0.0).is_ok());
    }
}
