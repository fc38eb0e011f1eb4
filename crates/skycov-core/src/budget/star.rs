//! Guide stars as the kernel sees them, and the first step of the budget at a frame rate:
//! each star's photo-electrons per sub-aperture per frame, slope noise and SNR
//! ([`crate::noise`]); a star below the rate's SNR threshold is not used at that rate.

use super::PreparedSystem;
use crate::error::{Error, Result};
use crate::noise::{Detector, Spot, SpotResponse, WindowResponse};
use std::cell::RefCell;

/// One cached star: the detector and the star's spot and measured response it was built for.
type CachedResponse = (Detector, Spot, Option<WindowResponse>, SpotResponse);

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
    /// Slope noise rms per axis per sub-aperture (rad).
    pub sigma_rad: f64,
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
            w.check(&format!("stars[{i}] window response"))?;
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

    /// Slope noise (variance rad², SNR) of every star at frame rate `rate_hz`.
    #[inline]
    pub(super) fn star_noise(&self, stars: &[Star], rate_hz: f64, out: &mut Vec<(f64, f64)>) {
        out.clear();
        let s = &self.sensor;
        let det = &s.detector;
        let bg = s.background_e_per_s / rate_hz;
        RESPONSES.with(|cell| {
            let mut cache = cell.borrow_mut();
            cache.truncate(stars.len());
            for (i, st) in stars.iter().enumerate() {
                let r = match cache.get(i) {
                    Some((d, sp, w, r)) if d == det && *sp == st.spot && *w == st.window => *r,
                    _ => {
                        let r = det.response_of(&st.spot, st.window.as_ref());
                        let entry = (*det, st.spot, st.window, r);
                        if i < cache.len() {
                            cache[i] = entry;
                        } else {
                            cache.push(entry);
                        }
                        r
                    }
                };
                let n = det.slope_noise_with(&r, self.photons_per_subap_frame(st, rate_hz), bg);
                out.push((n.var, n.snr));
            }
        });
    }

    /// Indices of the stars usable at frame-rate index `ri`, from their
    /// [`PreparedSystem::star_noise`] at that rate.
    #[inline]
    pub(super) fn used_stars(&self, slope: &[(f64, f64)], ri: usize, used: &mut Vec<usize>) {
        used.clear();
        for (i, &(_, snr)) in slope.iter().enumerate() {
            if self.sensor.usable(snr, ri) {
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

    /// Per-star figures at frame-rate index `ri` into `out` (`slope`: scratch for the star
    /// noise).
    pub(super) fn star_reports(
        &self,
        stars: &[Star],
        ri: usize,
        slope: &mut Vec<(f64, f64)>,
        out: &mut Vec<StarReport>,
    ) {
        let rate_hz = self.frame_rates_hz()[ri];
        self.star_noise(stars, rate_hz, slope);
        out.clear();
        for (st, &(var, snr)) in stars.iter().zip(slope.iter()) {
            out.push(StarReport {
                photons_per_subap_frame: self.photons_per_subap_frame(st, rate_hz),
                snr,
                sigma_rad: var.sqrt(),
                usable: self.sensor.usable(snr, ri),
            });
        }
    }
}
