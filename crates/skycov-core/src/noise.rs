//! Centroid noise of a low-order Shack-Hartmann sub-aperture [seed §2.3, eq. σ_η = θ_b/SNR;
//! Rousset 1999 (in Roddier, *Adaptive Optics in Astronomy*, ch. 5); Thomas et al. 2006, MNRAS
//! 371, 323]. All angles in radians; photon counts are photo-electrons per sub-aperture per frame.
//!
//! Spot after LGS correction: a Gaussian core of FWHM `core_fwhm` (λ/d) holding the fraction S
//! (Strehl) of the light on a Gaussian seeing halo of FWHM `halo_fwhm` holding 1 − S, both
//! integrated over square pixels of size p; the centroid gain is calibrated on the noise-free
//! mean image (as an RTC does), so the halo and the window truncation enter through it.
//! Per component c (flux N_c, σ_c = FWHM/(2√(2 ln 2))) and a window of half-width a, with
//! u = a/(√2 σ_c): e_c = erf(u) (1-D fraction in the window) and G_c = e_c − 2a φ_c(a)
//! (φ_c the 1-D Gaussian density; G_c σ_c² = ∫_{−a}^{a} x² φ_c dx, and G_c is the derivative of
//! the windowed first moment under a shift: summation by parts over the pixel edges, exact up
//! to the trapezoid error of a Gaussian, which is exponentially small for σ_c ≳ p/2).
//! - windowed centre of gravity over N_w × N_w pixels (a = N_w p/2): x̂ = Σ x_i I_i / K with
//!   K = Σ_c N_c G_c e_c the calibrated signal and
//!   σ² = [F² Σ_c N_c e_c (σ_c² G_c + e_c p²/12) + (σ_ron² + F² b) p² N_w²(N_w² − 1)/12] / K²
//!   (photon term Σ x_i² ⟨I_i⟩ with Sheppard's p²/12 for the pixel width; background term
//!   Σ x_i² over the window), times 1 + 3c² + 15c⁴, c² = Var(ΣI)/⟨ΣI⟩², the second-order
//!   expansion of E[1/ΣI²] for the frame's own normalising flux (numerator and denominator
//!   uncorrelated by symmetry);
//! - quad cell (2×2 pixels of size p, a = p): x̂ = (I_R − I_L)/K, K = Σ_c 2 N_c (φ_c(0) −
//!   φ_c(p)) e_c, σ² = [F² M + 4 (σ_ron² + F² b)] / K², M = Σ_c N_c e_c² the photons in the
//!   quad (at the old budget's order: no denominator term, see docs/validation.md; the
//!   measured response below carries it);
//!
//! with b the sky + dark background per pixel and F² the excess-noise variance multiplier
//! (`excess_noise` is F: 1 for a CCD/CMOS, √2 for a high-gain EMCCD; TIPTOP's
//! `ExcessNoiseFactor` and MAOS's `skyc.excess` are F², docs/system.md). Checked against a
//! pixel-level Monte Carlo of the same spot in tests/test_noise_model_mc.py. The two
//! non-linear regimes of the seed's Fig. 2:
//! - saturation at low flux: the estimate cannot leave its range ±L (CoG: the window's half
//!   width over the calibrated gain K/M; quad cell: M/K, where the ratio reaches ±1), so
//!   σ² → σ² σ²_max/(σ² + σ²_max), σ²_max = L²/3 (uniform over the range);
//! - aliasing at high flux: a floor σ²_alias (uncorrected high orders seen as slope) added.
//!
//! SNR = N_s / √(F² N_w + n_pix (σ_ron² + F² b_h)), N_s = S·N, b_h = b + the halo's peak
//! photons per pixel, N_w = N_s + n_pix (halo per pixel); a star is usable when SNR ≥ the
//! threshold.
//!
//! Both centroiders share one evaluator ([`Detector::slope_noise_with`]):
//! σ² = (F² V N + (σ_ron² + F² b) P) / K² (× the normalising-flux factor for the CoG), with V
//! the photon moment Σ w_i² ⟨I_i⟩/N and P = Σ w_i² the pixel moment over the window (CoG:
//! w_i = x_i, V as above, P = p² N_w²(N_w² − 1)/12; quad cell: w_i = ±1, V = M/N, P = 4), plus
//! the floor of the response (the aliasing floor for the Gaussian spot). The same fields can
//! instead come from the physical-optics images ([`WindowResponse`], physical_wfs::response),
//! per axis of the star's frame (radial, tangential): the budget then evaluates the
//! simulation-calibrated noise with the same formula, once per axis.

use crate::error::{positive, Error, Result};

/// Centroiding algorithm of the low-order sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Centroider {
    /// 2×2 pixels per sub-aperture.
    QuadCell,
    /// Centre of gravity over a square window of `window_px` pixels per side.
    Cog { window_px: u32 },
}

/// Detector and centroider of one low-order sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detector {
    pub centroider: Centroider,
    /// Pixel scale (rad per pixel).
    pub pixel_scale: f64,
    /// Read noise (e⁻ rms per pixel per frame).
    pub read_noise_e: f64,
    /// Excess-noise factor F (the variance of photon terms is multiplied by F²).
    pub excess_noise: f64,
    /// High-flux floor of the slope noise (rad² per axis).
    pub aliasing_var: f64,
}

/// Spot at one field position and wavelength.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spot {
    pub strehl: f64,
    pub core_fwhm: f64,
    pub halo_fwhm: f64,
}

/// Slope noise of one sub-aperture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlopeNoise {
    /// Noise variance per axis (rad²), with saturation and the aliasing floor.
    pub var: f64,
    pub snr: f64,
}

const FWHM_TO_SIGMA: f64 = 0.424_660_900_144_009_5; // 1/(2√(2 ln 2))

impl Detector {
    pub fn check(&self) -> Result<()> {
        positive("pixel_scale", self.pixel_scale)?;
        if !(self.read_noise_e.is_finite() && self.read_noise_e >= 0.0) {
            return Err(Error::invalid(
                "read_noise_e",
                self.read_noise_e,
                "must be finite and ≥ 0",
            ));
        }
        if !(self.excess_noise.is_finite() && self.excess_noise >= 1.0) {
            return Err(Error::invalid(
                "excess_noise",
                self.excess_noise,
                "the excess-noise factor F is ≥ 1 (1: CCD/CMOS; √2: EMCCD at high gain)",
            ));
        }
        if !(self.aliasing_var.is_finite() && self.aliasing_var >= 0.0) {
            return Err(Error::invalid(
                "aliasing_var",
                self.aliasing_var,
                "must be finite and ≥ 0",
            ));
        }
        if let Centroider::Cog { window_px } = self.centroider {
            if window_px < 2 {
                return Err(Error::invalid(
                    "window_px",
                    window_px,
                    "a centre-of-gravity window needs ≥ 2 pixels",
                ));
            }
        }
        Ok(())
    }

    /// Pixels per sub-aperture read out.
    pub fn n_pixels(&self) -> f64 {
        match self.centroider {
            Centroider::QuadCell => 4.0,
            Centroider::Cog { window_px } => (window_px * window_px) as f64,
        }
    }

    /// Slope noise for `n_ph` photo-electrons per frame in the sub-aperture and a background
    /// of `background_e` photo-electrons per pixel per frame (sky + dark). No validation (hot
    /// path): inputs come from validated systems; `n_ph` ≤ 0 gives SNR 0 and the saturated σ².
    #[inline]
    pub fn slope_noise(&self, n_ph: f64, background_e: f64, spot: &Spot) -> SlopeNoise {
        self.slope_noise_with(&self.response(spot), n_ph, background_e)
    }

    /// The flux-independent part of the noise model for `spot` (one evaluation per star and
    /// sensor; [`Detector::slope_noise_with`] then costs a few multiplications per rate).
    #[inline]
    pub fn response(&self, spot: &Spot) -> SpotResponse {
        let s = spot.strehl.clamp(0.0, 1.0);
        let p = self.pixel_scale;
        let npix = self.n_pixels();
        let comps = [
            (s, spot.core_fwhm * FWHM_TO_SIGMA),
            (1.0 - s, spot.halo_fwhm * FWHM_TO_SIGMA),
        ];
        let (mut m, mut k, mut v) = (0.0, 0.0, 0.0);
        let half = match self.centroider {
            Centroider::QuadCell => p,
            Centroider::Cog { window_px } => 0.5 * window_px as f64 * p,
        };
        for (f, sigma) in comps {
            if f <= 0.0 {
                continue;
            }
            let u = half / (std::f64::consts::SQRT_2 * sigma);
            let (e, g, gauss) = window_moments(u);
            m += f * e * e;
            match self.centroider {
                Centroider::QuadCell => {
                    // 2 (φ(0) − φ(p)): the light crossing the centre line minus that leaving
                    k += f * 2.0 * (1.0 - gauss) / (SQRT_2PI * sigma) * e;
                }
                Centroider::Cog { .. } => {
                    k += f * g * e;
                    v += f * e * (sigma * sigma * g + e * p * p / 12.0);
                }
            }
        }
        let pixel_moment = match self.centroider {
            Centroider::QuadCell => {
                v = m; // Σ w_i² ⟨I_i⟩/N with w_i = ±1: the photons in the quad
                4.0
            }
            Centroider::Cog { window_px } => {
                let w = window_px as f64;
                p * p * w * w * (w * w - 1.0) / 12.0
            }
        };
        // halo photons per pixel for the SNR: peak surface density of a 2-D Gaussian,
        // 4 ln2/(π FWHM²), at most the halo spread evenly over the read pixels
        let halo_pix = ((1.0 - s) * 0.882_542_400_610_606 * p * p / (spot.halo_fwhm * spot.halo_fwhm))
            .min((1.0 - s) / npix);
        SpotResponse {
            strehl: s,
            in_window: m,
            gain: k,
            moment: v,
            pixel_moment,
            floor: self.aliasing_var,
            // the Gaussian quad cell stays at the old budget's linear order (budget/tests.rs)
            normalised: matches!(self.centroider, Centroider::Cog { .. }),
            halo_pix,
            half_width: half,
        }
    }

    /// The response of [`Detector::response`] with the window's noise fields replaced by those
    /// measured on the physical-optics images (`measured`) for axis `axis` of the star's frame
    /// (0: radial, 1: tangential); the SNR's fields (Strehl, halo per pixel) stay the Gaussian
    /// spot's, so the usability threshold keeps the model's definition.
    #[inline]
    pub fn response_measured(&self, spot: &Spot, measured: &WindowResponse, axis: usize) -> SpotResponse {
        measured_on(self.response(spot), measured, axis)
    }

    /// The (radial, tangential) responses of a star: measured when it carries one, else the
    /// Gaussian spot's on both axes (isotropic).
    #[inline]
    pub fn responses_of(&self, spot: &Spot, measured: Option<&WindowResponse>) -> [SpotResponse; 2] {
        match measured {
            Some(m) => {
                // the Gaussian part (Strehl, halo: the SNR) once for both axes
                let g = self.response(spot);
                [measured_on(g, m, 0), measured_on(g, m, 1)]
            }
            None => {
                let r = self.response(spot);
                [r, r]
            }
        }
    }

    /// [`Detector::slope_noise`] from a precomputed [`SpotResponse`].
    #[inline]
    pub fn slope_noise_with(&self, r: &SpotResponse, n_ph: f64, background_e: f64) -> SlopeNoise {
        let f2 = self.excess_noise * self.excess_noise;
        let ron2 = self.read_noise_e * self.read_noise_e;
        let n = n_ph.max(0.0);
        let bg = background_e.max(0.0);
        let npix = self.n_pixels();
        // SNR of the core photons (the usability criterion)
        let ns = r.strehl * n;
        let halo_pix = r.halo_pix * n;
        let noise_e2 = f2 * (ns + halo_pix * npix) + npix * (ron2 + f2 * (bg + halo_pix));
        let snr = if noise_e2 > 0.0 { ns / noise_e2.sqrt() } else { 0.0 };
        // centroid variance with the calibrated gain: (F² V N + (σ_ron² + F² b) P)/K²
        let m = r.in_window * n;
        let k = r.gain * n;
        let pixel_var = ron2 + f2 * bg;
        let lin = (f2 * r.moment * n + pixel_var * r.pixel_moment) / (k * k);
        let range = match self.centroider {
            Centroider::QuadCell => r.in_window / r.gain,
            Centroider::Cog { .. } => r.half_width * r.in_window / r.gain,
        };
        let raw = if r.normalised {
            let c2 = (f2 * m + npix * pixel_var) / (m * m);
            lin * (1.0 + c2 * (3.0 + 15.0 * c2))
        } else {
            lin
        };
        let max = range * range / 3.0;
        let sat = if raw.is_finite() {
            raw * max / (raw + max)
        } else {
            max
        };
        SlopeNoise {
            var: sat + r.floor,
            snr,
        }
    }
}

/// The Gaussian spot's response `g` with the window's measured fields of `axis` (0: radial,
/// 1: tangential) in place of its own.
#[inline]
fn measured_on(g: SpotResponse, measured: &WindowResponse, axis: usize) -> SpotResponse {
    SpotResponse {
        in_window: measured.in_window,
        gain: measured.gain[axis],
        moment: measured.moment[axis],
        pixel_moment: measured.pixel_moment[axis],
        floor: measured.floor[axis],
        normalised: true,
        ..g
    }
}

/// The flux-independent response of a sensor's window to one spot, per photon of the star.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpotResponse {
    /// Strehl ratio (fraction of the light in the core).
    pub strehl: f64,
    /// Fraction of the star's photons in the window (the centroid's normalising flux).
    pub in_window: f64,
    /// Calibrated signal K/N: d(Σ x_i I_i)/d(shift) per photon (CoG), d(I_R − I_L)/d(shift)
    /// per photon (quad cell), rad⁻¹·rad.
    pub gain: f64,
    /// Photon moment V = Σ w_i² ⟨I_i⟩ / N over the window (CoG: w_i = x_i, rad²; quad cell:
    /// w_i = ±1, the fraction in the quad).
    pub moment: f64,
    /// Pixel moment P = Σ w_i² over the window (the read-noise and background weight).
    pub pixel_moment: f64,
    /// Photon-independent floor of the slope noise (rad² per axis): the detector's aliasing
    /// floor for the Gaussian spot, the noise-free images' centroid error when measured.
    pub floor: f64,
    /// Whether σ² carries the normalising-flux factor 1 + 3c² + 15c⁴ of the estimate's own
    /// denominator (the CoG; the quad cell when measured — the Gaussian quad cell is kept at
    /// the old budget's linear order, docs/validation.md).
    pub normalised: bool,
    /// Halo photons per pixel per photon of the star (for the SNR).
    pub halo_pix: f64,
    /// Half-width of the window (rad).
    pub half_width: f64,
}

/// The noise fields of a [`SpotResponse`] measured on the physical-optics images of the star's
/// sensor at its field position and band (physical_wfs::response documents the mapping), per
/// photon of the star; linear in the photons, so a wide band is their photon-weighted mean.
/// Per axis in the star's own frame, measured for a star at (d, 0): index 0 the radial axis
/// (towards the star from the axis), 1 the tangential one. Off axis the LTAO halo is elongated
/// radially, so the two differ (docs/validation.md "physical response"); the window's flux
/// `in_window` is shared. The budget rotates the pair to x/y by the star's position angle
/// (budget/star.rs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowResponse {
    pub in_window: f64,
    pub gain: [f64; 2],
    pub moment: [f64; 2],
    pub pixel_moment: [f64; 2],
    pub floor: [f64; 2],
}

impl WindowResponse {
    /// Finite, window fraction in (0, 1], gains > 0, moments ≥ 0 and the floors ≥ 0; `name` is
    /// the field the error names.
    pub fn check(&self, name: &str) -> Result<()> {
        let ok = self.in_window.is_finite()
            && self.in_window > 0.0
            && self.in_window <= 1.0 + 1e-9
            && self.gain.iter().all(|g| g.is_finite() && *g > 0.0)
            && self
                .moment
                .iter()
                .chain(&self.pixel_moment)
                .chain(&self.floor)
                .all(|v| v.is_finite() && *v >= 0.0);
        if ok {
            Ok(())
        } else {
            Err(Error::invalid(
                name,
                format!("{self:?}"),
                "a measured window response: in_window in (0, 1], gains > 0, moments and floors finite and ≥ 0 (per axis: radial, tangential)",
            ))
        }
    }
}

const SQRT_2PI: f64 = 2.506_628_274_631_000_5;
const TWO_OVER_SQRT_PI: f64 = std::f64::consts::FRAC_2_SQRT_PI;

/// For u = a/(√2 σ): (erf u, erf u − (2/√π) u e^(−u²), e^(−u²)), i.e. the 1-D fraction of a
/// Gaussian within ±a and its windowed second moment over σ² (= the shift derivative of the
/// windowed first moment). Power series for u < 1/2 (where the difference cancels), else
/// Abramowitz & Stegun 7.1.26 for erf (|ε| ≤ 1.5·10⁻⁷), which reuses e^(−u²).
#[inline]
fn window_moments(u: f64) -> (f64, f64, f64) {
    let u2 = u * u;
    let gauss = (-u2).exp();
    if u < 0.5 {
        // erf u = (2/√π) Σ (−1)ⁿ u^(2n+1)/(n!(2n+1)); u e^(−u²) = Σ (−1)ⁿ u^(2n+1)/n!
        let (mut term, mut e, mut g) = (u, u, 0.0);
        for n in 1..10 {
            let nf = n as f64;
            term *= -u2 / nf; // (−1)ⁿ u^(2n+1)/n!
            e += term / (2.0 * nf + 1.0);
            g -= term * 2.0 * nf / (2.0 * nf + 1.0);
        }
        return (TWO_OVER_SQRT_PI * e, TWO_OVER_SQRT_PI * g, gauss);
    }
    let t = 1.0 / (1.0 + 0.327_591_1 * u);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let e = 1.0 - poly * gauss;
    (e, e - TWO_OVER_SQRT_PI * u * gauss, gauss)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(c: Centroider) -> Detector {
        Detector {
            centroider: c,
            pixel_scale: 5e-3 / 206_264.806,
            read_noise_e: 0.0,
            excess_noise: 1.0,
            aliasing_var: 0.0,
        }
    }

    #[test]
    fn photon_regime_is_one_over_n() {
        // perfect spot, no background, no read noise, a window of ±37 σ_c (no truncation):
        // CoG σ² = (σ_c² + p²/12)/N (Sheppard's correction for the pixel width: the old
        // σ_c²/N was 10 % below the pixel-level Monte Carlo of tests/test_noise_model_mc.py)
        // times the normalising-flux factor 1 + 3/N + 15/N² (c² = 1/N for Poisson photons).
        // 1e-6: the A&S erf (1.5e-7) is not reached for u ≫ 1 (erf = 1 − O(e^(−u²))).
        let spot = Spot {
            strehl: 1.0,
            core_fwhm: 10e-3 / 206_264.806,
            halo_fwhm: 0.5 / 206_264.806,
        };
        let d = det(Centroider::Cog { window_px: 64 });
        let sc = spot.core_fwhm * FWHM_TO_SIGMA;
        let p = d.pixel_scale;
        for n in [1e4, 4e4] {
            let want = (sc * sc + p * p / 12.0) / n * (1.0 + 3.0 / n + 15.0 / (n * n));
            let got = d.slope_noise(n, 0.0, &spot).var;
            assert!((got / want - 1.0).abs() < 1e-6, "{got} {want}");
        }
        // quad cell, pixels ≫ the spot: (π/2) σ_c² / N (linearised gain of a Gaussian)
        let mut q = det(Centroider::QuadCell);
        q.pixel_scale = 20e-3 / 206_264.806;
        let v = q.slope_noise(1e4, 0.0, &spot).var;
        // 1e-3: the saturation's σ²/σ²_max = 3/N = 3e-4
        assert!(
            (v / (std::f64::consts::FRAC_PI_2 * sc * sc / 1e4) - 1.0).abs() < 1e-3,
            "{v}"
        );
    }

    #[test]
    fn window_moments_match_quadrature() {
        // e = ∫_{−a}^{a} φ, g = ∫_{−a}^{a} x² φ / σ² by a 20 000-point midpoint rule written
        // here (error ~1e-9), across the series/A&S switch at u = 1/2: 3e-7 absolute (A&S
        // 7.1.26 is good to 1.5e-7 on erf; the series to ~1e-12)
        for u in [0.01, 0.1, 0.3, 0.49, 0.51, 0.8, 1.5, 3.0, 6.0] {
            let a = u * std::f64::consts::SQRT_2; // σ = 1
            let nq = 20_000;
            let h = 2.0 * a / nq as f64;
            let (mut e, mut g) = (0.0, 0.0);
            for i in 0..nq {
                let x = -a + (i as f64 + 0.5) * h;
                let phi = (-0.5 * x * x).exp() / SQRT_2PI;
                e += phi * h;
                g += x * x * phi * h;
            }
            let (we, wg, gauss) = window_moments(u);
            assert!((we - e).abs() < 3e-7, "u {u}: erf {we} vs {e}");
            assert!((wg - g).abs() < 3e-7, "u {u}: g {wg} vs {g}");
            assert!((gauss - (-u * u).exp()).abs() < 1e-15);
        }
    }

    #[test]
    fn saturation_and_floor() {
        // No light: the calibrated estimate is uniform over its range ±a M/K (the raw CoG is
        // clipped to the window ±a, then divided by the gain K/M), σ² = L²/3. M/K by a
        // 20 000-point midpoint quadrature of the definitions written here (continuous
        // Gaussians: the pixel sums equal them to the trapezoid error), 1e-6.
        let spot = Spot {
            strehl: 0.5,
            core_fwhm: 10e-3 / 206_264.806,
            halo_fwhm: 0.5 / 206_264.806,
        };
        let mut d = det(Centroider::Cog { window_px: 8 });
        d.read_noise_e = 3.0;
        let a = 0.5 * 8.0 * d.pixel_scale;
        let (mut m, mut k) = (0.0, 0.0);
        for (f, fwhm) in [(0.5, spot.core_fwhm), (0.5, spot.halo_fwhm)] {
            let s = fwhm * FWHM_TO_SIGMA;
            let nq = 20_000;
            let h = 2.0 * a / nq as f64;
            let (mut e, mut g) = (0.0, 0.0);
            for i in 0..nq {
                let x = -a + (i as f64 + 0.5) * h;
                let phi = (-0.5 * x * x / (s * s)).exp() / (SQRT_2PI * s);
                e += phi * h;
                g += x * x * phi * h / (s * s);
            }
            m += f * e * e;
            k += f * g * e;
        }
        let max = (a * m / k).powi(2) / 3.0;
        assert!(d.slope_noise(1e-3, 0.0, &spot).var <= max * (1.0 + 1e-6));
        assert!((d.slope_noise(0.0, 0.0, &spot).var / max - 1.0).abs() < 1e-6);
        d.aliasing_var = 1e-18;
        assert!((d.slope_noise(1e12, 0.0, &spot).var / 1e-18 - 1.0).abs() < 1e-3);
    }
}
