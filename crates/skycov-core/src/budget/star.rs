//! Guide stars as the kernel sees them, and the first step of the budget at a frame rate:
//! each star's photo-electrons per sub-aperture per frame, slope noise and SNR
//! ([`crate::noise`]); a star below the rate's SNR threshold is not used at that rate.
//!
//! The slope noise of a star is a 2×2 block in x/y: the response is per axis of the star's own
//! frame (radial, tangential; noise.rs [`WindowResponse`]), so a star at position angle
//! φ = atan2(y, x) has Σ = R(φ) diag(σ_r², σ_t²) R(φ)ᵀ, i.e. with m = (σ_r² + σ_t²)/2 and
//! h = (σ_r² − σ_t²)/2: σ_xx = m + h cos 2φ, σ_yy = m − h cos 2φ, σ_xy = h sin 2φ. The analytic
//! (Gaussian) spot is isotropic: h = 0, and the block is m I exactly.

use super::PreparedSystem;
use crate::error::{Error, Result};
use crate::noise::{Detector, Spot, SpotResponse, WindowResponse};
use std::cell::RefCell;

/// One cached star: the detector and the star's spot and measured response it was built for,
/// and its (radial, tangential) responses.
type CachedResponse = (Detector, Spot, Option<WindowResponse>, [SpotResponse; 2]);

/// A star's slope noise at one frame rate: its 2×2 block in x/y (rad², per sub-aperture) as
/// the mean of the axes, the half difference and the cross term (module comment), and its SNR.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StarNoise {
    /// m = (σ_xx + σ_yy)/2 = (σ_r² + σ_t²)/2.
    pub mean: f64,
    /// (σ_xx − σ_yy)/2 = h cos 2φ.
    pub diff: f64,
    /// σ_xy = h sin 2φ.
    pub cross: f64,
    /// (σ_r², σ_t²) in the star's frame.
    pub axes: [f64; 2],
    pub snr: f64,
}

impl StarNoise {
    /// The block of (σ_r², σ_t²) for a star at (x, y): cos 2φ = (x² − y²)/r², sin 2φ = 2xy/r²
    /// (no trigonometry; on axis φ = 0, where σ_r = σ_t by symmetry).
    #[inline]
    pub fn rotated(axes: [f64; 2], snr: f64, x: f64, y: f64) -> Self {
        let mean = 0.5 * (axes[0] + axes[1]);
        let h = 0.5 * (axes[0] - axes[1]);
        let (diff, cross) = if h == 0.0 {
            (0.0, 0.0)
        } else {
            let r2 = x * x + y * y;
            if r2 > 0.0 {
                (h * (x * x - y * y) / r2, h * 2.0 * x * y / r2)
            } else {
                (h, 0.0)
            }
        };
        StarNoise {
            mean,
            diff,
            cross,
            axes,
            snr,
        }
    }

    /// The x/y block [σ_xx, σ_xy, σ_xy, σ_yy] (row-major).
    #[inline]
    pub fn block(&self) -> [f64; 4] {
        [
            self.mean + self.diff,
            self.cross,
            self.cross,
            self.mean - self.diff,
        ]
    }

    /// The split of an x/y block [σ_xx, σ_xy, σ_xy, σ_yy] (the inverse of [`StarNoise::block`]),
    /// the form [`super::TiltExtraction::tilt_noise`] takes; `axes` and `snr` are left at zero.
    #[inline]
    pub fn from_block(b: &[f64; 4]) -> Self {
        StarNoise {
            mean: 0.5 * (b[0] + b[3]),
            diff: 0.5 * (b[0] - b[3]),
            cross: b[1],
            ..StarNoise::default()
        }
    }
}

thread_local! {
    /// The stars' flux-independent noise responses of the last asterism on this thread: the
    /// kernel asks for the same stars at every candidate rate, and the response (two erf/exp
    /// per star) costs more than the rest of the noise model (docs/performance.md).
    static RESPONSES: RefCell<Vec<CachedResponse>> = const { RefCell::new(Vec::new()) };
}

/// A guide star as the kernel sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Star {
    /// Direction (rad).
    pub x: f64,
    pub y: f64,
    /// Photo-electrons per second over the whole pupil in the sensing band(s).
    pub flux_e_per_s: f64,
    /// Spot at the star's position in the sensing band.
    pub spot: Spot,
    /// The window's noise response measured on the physical-optics images at the star's
    /// position (`[lowfs] noise_model = "physical"`); None: the Gaussian spot's (noise.rs).
    pub window: Option<WindowResponse>,
}

/// Per-star figures at the chosen frame rate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StarReport {
    pub photons_per_subap_frame: f64,
    pub snr: f64,
    /// Slope noise rms per axis per sub-aperture (rad): √((σ_r² + σ_t²)/2), the axes' mean.
    pub sigma_rad: f64,
    /// (σ_r, σ_t): the rms along the star's radial and tangential axes (rad).
    pub sigma_axes_rad: [f64; 2],
    pub usable: bool,
}

/// Validate the stars of one asterism (finite positions, flux ≥ 0, a physical spot).
pub(super) fn check_stars(stars: &[Star]) -> Result<()> {
    for (i, st) in stars.iter().enumerate() {
        if !(st.x.is_finite() && st.y.is_finite()) {
            return Err(Error::invalid(
                format!("stars[{i}] position"),
                format!("({}, {})", st.x, st.y),
                "must be finite",
            ));
        }
        if !(st.flux_e_per_s.is_finite() && st.flux_e_per_s >= 0.0) {
            return Err(Error::invalid(
                format!("stars[{i}] flux_e_per_s"),
                st.flux_e_per_s,
                "must be finite and ≥ 0 (a NaN magnitude gives no flux)",
            ));
        }
        let sp = &st.spot;
        if !(sp.strehl.is_finite()
            && (0.0..=1.0).contains(&sp.strehl)
            && sp.core_fwhm > 0.0
            && sp.halo_fwhm > 0.0
            && sp.core_fwhm.is_finite()
            && sp.halo_fwhm.is_finite())
        {
            return Err(Error::invalid(
                format!("stars[{i}] spot"),
                format!("{sp:?}"),
                "Strehl in [0, 1] and finite FWHMs > 0",
            ));
        }
        if let Some(w) = &st.window {
            // the field's name formatted only for the error (this runs once per asterism)
            if w.check("window").is_err() {
                w.check(&format!("stars[{i}] window response"))?;
            }
        }
    }
    Ok(())
}

impl PreparedSystem {
    /// Photo-electrons per sub-aperture per frame of `star` at `rate_hz`.
    #[inline]
    fn photons_per_subap_frame(&self, star: &Star, rate_hz: f64) -> f64 {
        star.flux_e_per_s / (rate_hz * self.sensor.n_valid as f64)
    }

    /// The flux-independent (radial, tangential) responses of every star into `out`, once per
    /// asterism (the rates share them), through this thread's cache of the last asterism's.
    pub(super) fn star_responses(&self, stars: &[Star], out: &mut Vec<[SpotResponse; 2]>) {
        out.clear();
        let det = &self.sensor.detector;
        RESPONSES.with(|cell| {
            let mut cache = cell.borrow_mut();
            cache.truncate(stars.len());
            for (i, st) in stars.iter().enumerate() {
                let r = match cache.get(i) {
                    Some((d, sp, w, r)) if d == det && *sp == st.spot && *w == st.window => *r,
                    _ => {
                        let r = det.responses_of(&st.spot, st.window.as_ref());
                        let entry = (*det, st.spot, st.window, r);
                        if i < cache.len() {
                            cache[i] = entry;
                        } else {
                            cache.push(entry);
                        }
                        r
                    }
                };
                out.push(r);
            }
        });
    }

    /// Slope noise (the x/y block, SNR) of every star at frame rate `rate_hz` from their
    /// [`PreparedSystem::star_responses`].
    #[inline]
    pub(super) fn star_noise(
        &self,
        stars: &[Star],
        responses: &[[SpotResponse; 2]],
        rate_hz: f64,
        out: &mut Vec<StarNoise>,
    ) {
        out.clear();
        let s = &self.sensor;
        let det = &s.detector;
        let bg = s.background_e_per_s / rate_hz;
        for (st, r) in stars.iter().zip(responses) {
            let n_ph = self.photons_per_subap_frame(st, rate_hz);
            let radial = det.slope_noise_with(&r[0], n_ph, bg);
            // the analytic spot is isotropic (and so is a measured one with equal axes): one
            // evaluation
            let tangential = if r[1] != r[0] {
                det.slope_noise_with(&r[1], n_ph, bg).var
            } else {
                radial.var
            };
            out.push(StarNoise::rotated(
                [radial.var, tangential],
                radial.snr,
                st.x,
                st.y,
            ));
        }
    }

    /// Indices of the stars usable at frame-rate index `ri`, from their
    /// [`PreparedSystem::star_noise`] at that rate.
    #[inline]
    pub(super) fn used_stars(&self, slope: &[StarNoise], ri: usize, used: &mut Vec<usize>) {
        used.clear();
        for (i, n) in slope.iter().enumerate() {
            if self.sensor.usable(n.snr, ri) {
                used.push(i);
            }
        }
    }

    /// Whether a star reaches the SNR threshold of frame-rate index `ri`.
    pub fn usable_at(&self, star: &Star, ri: usize) -> bool {
        let rate_hz = self.frame_rates_hz()[ri];
        let s = &self.sensor;
        let snr = s
            .detector
            .slope_noise(
                self.photons_per_subap_frame(star, rate_hz),
                s.background_e_per_s / rate_hz,
                &star.spot,
            )
            .snr;
        s.usable(snr, ri)
    }

    /// Each star's tip/tilt-estimate noise (2 × 2 row-major, m² of Zernike coefficient) at
    /// frame-rate index `ri`: its slope-noise block R(φ) diag(σ_r², σ_t²) R(φ)ᵀ through the
    /// sensor's tilt extraction ([`super::TiltExtraction::tilt_noise`]), as the GLAO and
    /// virtual-DM weights see it.
    pub fn tilt_noise_blocks(&self, stars: &[Star], ri: usize) -> Result<Vec<[f64; 4]>> {
        check_stars(stars)?;
        let n_rates = self.frame_rates_hz().len();
        if ri >= n_rates {
            return Err(Error::invalid(
                "rate_index",
                ri,
                format!("an index of the {n_rates} candidate frame rates"),
            ));
        }
        let mut responses = Vec::with_capacity(stars.len());
        self.star_responses(stars, &mut responses);
        let mut noise = Vec::with_capacity(stars.len());
        self.star_noise(stars, &responses, self.frame_rates_hz()[ri], &mut noise);
        Ok(noise.iter().map(|n| self.tilt.tilt_noise(n)).collect())
    }

    /// Per-star figures at frame-rate index `ri` into `out` (`slope`: scratch for the star
    /// noise).
    pub(super) fn star_reports(
        &self,
        stars: &[Star],
        ri: usize,
        slope: &mut Vec<StarNoise>,
        out: &mut Vec<StarReport>,
    ) {
        let rate_hz = self.frame_rates_hz()[ri];
        let mut responses = Vec::with_capacity(stars.len());
        self.star_responses(stars, &mut responses);
        self.star_noise(stars, &responses, rate_hz, slope);
        out.clear();
        for (st, n) in stars.iter().zip(slope.iter()) {
            out.push(StarReport {
                photons_per_subap_frame: self.photons_per_subap_frame(st, rate_hz),
                snr: n.snr,
                sigma_rad: n.mean.sqrt(),
                sigma_axes_rad: n.axes.map(f64::sqrt),
                usable: self.sensor.usable(n.snr, ri),
            });
        }
    }
}
