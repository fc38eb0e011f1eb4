//! The pixel-level sensor of the end-to-end loop (issue 12 items 1 and 3): the loop is closed on
//! simulated images. One [`PixelSensor`] per used star, built from the HO loop's residual PSD
//! at the star's position (the Fourier spot's PSDs) and the prepared system's own detector
//! (pixel scale, CoG window or quad cell, read noise, excess noise F → the variance multiplier
//! F², sky + dark background per pixel at the design's rate), so that it is the sensor the
//! budget's analytic noise describes. Photons per sub-aperture per frame: the star's flux /
//! rate / n_valid (the budget's convention).
//!
//! The residual screen under the star (global Z-tilt removed: the NGS loop's own tilt comes from
//! the loop, not from the HO PSD) is, by default, drawn afresh every frame: its speckle — the
//! centroid's error at infinite flux — is then white, which it is not: the HO residual evolves
//! with the wind. With `correlation_s` = τ > 0 the screen follows a first-order autoregression
//! s_k = ρ s_{k−1} + √(1 − ρ²) w_k, ρ = exp(−1/(rate·τ)), w_k a fresh screen: the screens keep
//! the PSD exactly and decorrelate with one time constant τ at every spatial scale (stated
//! assumption: frozen flow decorrelates a scale k in ~1/(2π k v), so one τ is a compromise).
//!
//! Acquisition: the loop starts from no correction, with the whole open-loop tilt (wind shake
//! ~170 mas rms) on a 30 mas window — far outside the CoG's range, so the clamped centroid would
//! never lock (an LQG diverges). The first `acquisition_frames` measurements of each star (the
//! run's burn-in) are the true tilt: the loop is closed before the run starts, as on the sky
//! (acquired on a larger window); the images and their noise begin with the accumulation.
//!
//! Random streams and threads: each used star has its own generator (keyed by the run's seed
//! and the star's index), drawn in frame order for its screens and its detector noise, so the
//! stars of a frame are imaged in parallel ([`TiltSensor::measure_frame`], rayon) and the run
//! does not depend on the thread count (tested: 1 and 2 threads bit for bit). The loop's own
//! generator is not drawn from.
//!
//! Only a 1×1 sensor: [`PixelSensor`] images one sub-aperture, the whole pupil for N = 1; an
//! N×N sensor's tip/tilt needs every lenslet's image.

use super::loop_sim::{simulate_with_sensor, SimConfig, SimResult};
use super::sensor::{GaussianSensor, TiltSensor};
use crate::budget::{LoopDesign, PrepareSpec, PreparedSystem, Star};
use crate::cancel::Cancel;
use crate::error::{Error, Result};
use crate::fourier::FrequencyGrid;
use crate::math::rng::{mix64, SplitMix64};
use crate::noise::Centroider;
use crate::physical_wfs::{Centroid, DetectorNoise, PixelSensor, SensorSpec};
use rayon::prelude::*;

/// The optics the pixel sensor needs beyond the prepared system: the residual wavefront PSD
/// (nm²·m² on `grid`) at every star of the asterism, the sensing wavelength and the speckle's
/// correlation time (0: white).
#[derive(Clone, Debug)]
pub struct PixelOptics<'a> {
    pub psds: Vec<&'a [f64]>,
    pub grid: FrequencyGrid,
    pub wavelength_m: f64,
    pub correlation_s: f64,
}

/// One used star's sensor and its state.
#[derive(Clone, Debug)]
struct StarSensor {
    sensor: PixelSensor,
    photons: f64,
    /// The star's own generator (module comment: "Random streams and threads").
    rng: SplitMix64,
    /// Measurements made (the first `acquisition_frames` return the true tilt).
    made: usize,
    /// The AR(1) screen of the previous frame (with `correlation_s` > 0).
    screen: Option<Vec<f64>>,
    /// The second screen of the last synthesis (two screens per FFT).
    spare: Option<Vec<f64>>,
    pixels: Vec<f64>,
}

impl StarSensor {
    /// The star's measured tilt (rad) for a true residual tilt `t`: the AR(1) coefficient `rho`
    /// of the screens (0: a fresh screen every frame), `acquisition` frames of true tilt first.
    fn measure(&mut self, t: [f64; 2], rho: f64, acquisition: usize) -> [f64; 2] {
        self.made += 1;
        if self.made <= acquisition {
            return t;
        }
        if rho == 0.0 {
            return self.sensor.measure(t, self.photons, &mut self.rng);
        }
        let fresh = match self.spare.take() {
            Some(w) => w,
            None => {
                let (a, b) = self.sensor.sim.draw_pair(&mut self.rng);
                self.spare = Some(b);
                a
            }
        };
        // AR(1) on the screen: stationary from the first (fresh) frame on
        let screen = match self.screen.take() {
            None => fresh,
            Some(mut prev) => {
                let c = (1.0 - rho * rho).sqrt();
                prev.iter_mut()
                    .zip(&fresh)
                    .for_each(|(p, w)| *p = rho * *p + c * w);
                prev
            }
        };
        let sim = &self.sensor.sim;
        let img = sim.image(&screen, t);
        sim.spec
            .detector
            .detect(&img, self.photons.max(0.0), &mut self.rng, &mut self.pixels);
        self.screen = Some(screen);
        sim.slope(&self.pixels)
    }
}

/// [`TiltSensor`] on simulated images, one [`PixelSensor`] per used star.
#[derive(Clone, Debug)]
pub struct PixelTiltSensor {
    /// Per asterism star (None: not used by the design).
    stars: Vec<Option<StarSensor>>,
    /// AR(1) coefficient of the screens (0: independent screens).
    rho: f64,
    /// Measurements per star that return the true tilt (the acquisition).
    acquisition_frames: usize,
}

impl PixelTiltSensor {
    /// The sensors of the design's used stars; `seed` keys their gain calibrations and their
    /// random streams; the first
    /// `acquisition_frames` measurements of each star are its true tilt (the module's
    /// "Acquisition").
    pub fn new(
        spec: &PrepareSpec,
        sys: &PreparedSystem,
        design: &LoopDesign,
        stars: &[Star],
        optics: &PixelOptics<'_>,
        seed: u64,
        acquisition_frames: usize,
    ) -> Result<Self> {
        if sys.sensor.n_valid != 1 {
            return Err(Error::invalid(
                "lowfs.n_subapertures",
                format!("{} valid sub-apertures", sys.sensor.n_valid),
                "the pixel sensor of the end-to-end loop images the whole pupil: a 1×1 sensor",
            ));
        }
        if optics.psds.len() != stars.len() {
            return Err(Error::invalid(
                "psds",
                format!("{} PSDs", optics.psds.len()),
                format!("one residual PSD per star ({})", stars.len()),
            ));
        }
        let lam = optics.wavelength_m;
        if !(lam.is_finite() && lam > 0.0) {
            return Err(Error::invalid("wavelength_m", lam, "finite and > 0 (m)"));
        }
        let tau = optics.correlation_s;
        if !(tau.is_finite() && tau >= 0.0) {
            return Err(Error::invalid(
                "correlation_s",
                tau,
                "finite and ≥ 0 (s; 0: a fresh residual screen every frame)",
            ));
        }
        let rate = design.rate_hz;
        let det = &sys.sensor.detector;
        let (centroid, window_px) = match det.centroider {
            Centroider::Cog { window_px } => (Centroid::Cog, window_px as usize),
            Centroider::QuadCell => (Centroid::QuadCell, 2),
        };
        let sensor_spec = SensorSpec {
            telescope: spec.telescope,
            n_sub: 1,
            wavelength_m: lam,
            pixel_scale_rad: det.pixel_scale,
            window_px,
            centroid,
            detector: DetectorNoise {
                background_e: sys.sensor.background_e_per_s / rate,
                read_noise_e: det.read_noise_e,
                // the budget's F is the rms multiplier; the detector takes F² (physical_wfs/detector.rs)
                excess_var: det.excess_noise * det.excess_noise,
                threshold: 0.0,
            },
            remove_tilt: true,
            oversample: 0,
        };
        let mut out = vec![None; stars.len()];
        for &i in &design.used {
            let sensor = PixelSensor::new(
                sensor_spec,
                optics.psds[i],
                optics.grid,
                mix64(seed ^ mix64(0x7069_7865_6c00 + i as u64)),
            )?;
            out[i] = Some(StarSensor {
                sensor,
                photons: stars[i].flux_e_per_s / rate / sys.sensor.n_valid as f64,
                rng: SplitMix64::new(mix64(seed ^ mix64(0x7069_7865_6c5f_726e ^ i as u64))),
                made: 0,
                screen: None,
                spare: None,
                pixels: Vec::new(),
            });
        }
        Ok(PixelTiltSensor {
            stars: out,
            rho: if tau > 0.0 {
                (-1.0 / (rate * tau)).exp()
            } else {
                0.0
            },
            acquisition_frames,
        })
    }
}

impl TiltSensor for PixelTiltSensor {
    /// One star alone (its own generator; the loop's `rng` is not drawn from).
    fn measure(&mut self, star: usize, t: [f64; 2], _rng: &mut SplitMix64) -> [f64; 2] {
        let (rho, acq) = (self.rho, self.acquisition_frames);
        self.stars[star]
            .as_mut()
            .expect("the loop measures only the design's used stars")
            .measure(t, rho, acq)
    }

    /// The frame's stars in parallel, each on its own generator: the same numbers as one
    /// [`TiltSensor::measure`] after another, whatever the thread count.
    fn measure_frame(
        &mut self,
        stars: &[usize],
        true_tilts_rad: &[[f64; 2]],
        _rng: &mut SplitMix64,
        out: &mut Vec<[f64; 2]>,
    ) {
        let (rho, acq) = (self.rho, self.acquisition_frames);
        let mut by_star: Vec<Option<&mut StarSensor>> = self.stars.iter_mut().map(|s| s.as_mut()).collect();
        let work: Vec<(&mut StarSensor, [f64; 2])> = stars
            .iter()
            .zip(true_tilts_rad)
            .map(|(&i, &t)| {
                let s = by_star[i]
                    .take()
                    .expect("the loop measures each of the design's used stars once a frame");
                (s, t)
            })
            .collect();
        out.clear();
        out.par_extend(work.into_par_iter().map(|(s, t)| s.measure(t, rho, acq)));
    }
}

/// [`super::simulate_asterism`] with the loop closed on simulated images
/// ([`PixelTiltSensor`]); with the noise term off the measurement is the true tilt, as there.
pub fn simulate_asterism_pixel(
    spec: &PrepareSpec,
    sys: &PreparedSystem,
    stars: &[Star],
    science: (f64, f64),
    cfg: &SimConfig,
    optics: &PixelOptics<'_>,
    cancel: Cancel<'_>,
) -> Result<Option<SimResult>> {
    let Some(design) = sys.loop_design(stars, science)? else {
        return Ok(None);
    };
    // built (and checked) either way: the noise-off run refuses what the noise-on one would;
    // acquired during the burn-in (the frames check_config counts)
    let burn = (cfg.burn_in_s * design.rate_hz).round();
    let burn = if burn.is_finite() && burn >= 0.0 {
        burn as usize
    } else {
        0
    };
    let mut pixel = PixelTiltSensor::new(spec, sys, &design, stars, optics, cfg.seed, burn)?;
    let mut silent;
    let sensor: &mut dyn TiltSensor = if cfg.terms.noise {
        &mut pixel
    } else {
        silent = GaussianSensor::new(&vec![[0.0; 4]; stars.len()])?;
        &mut silent
    };
    simulate_with_sensor(spec, sys, &design, stars, science, cfg, sensor, cancel).map(Some)
}
