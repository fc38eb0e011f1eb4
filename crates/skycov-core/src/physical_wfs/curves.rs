//! Noise curves by simulation (seed §2.3, Fig. 2) and the single-frame [`PixelSensor`].
//!
//! Per frame: a residual screen from the HO loop's PSD (the telescope pupil's global Z-tilt
//! removed when `remove_tilt`: the NGS loop corrects it); the sub-aperture's own tilt stays in —
//! it is the signal. The true slope is the sub-aperture's Z-tilt (least-squares plane over its
//! illuminated samples). The noise-free image is computed once per frame and detected at every
//! flux of the grid with fresh noise. The error is (measured − true) with the measured slope
//! gain-corrected (centroid.rs): its variance per axis at flux N_ph is the noise curve; what is
//! left at infinite flux (the noise-free image's error: the higher orders seen by the centroid
//! but not by the Z-tilt, the window's truncation) is the aliasing floor of the seed's roll-off.
//!
//! Seeds: frame f uses screen pair f/2 (real part for even f, imaginary for odd) of
//! `frame_rng(seed, 0, f/2)` and detector noise from `frame_rng(seed, 1, f)`; the gain
//! calibration uses stream 2. Frames run in parallel (rayon) in fixed chunks and are summed in
//! frame order, so the result is independent of the thread count.

use super::centroid::Centroid;
use super::detector::DetectorNoise;
use super::image::{ImagingGeometry, SubaperturePupil};
use super::long_exposure::MeanOtf;
use super::screens::{ScreenGenerator, Support};
use super::{frame_rng, MAX_FRAMES};
use crate::atmosphere::Telescope;
use crate::cancel::Cancel;
use crate::error::{Error, Result};
use crate::fourier::FrequencyGrid;
use crate::math::rng::SplitMix64;
use rayon::prelude::*;

/// Largest flux grid.
pub const MAX_FLUXES: usize = 1000;
/// Screens averaged into the calibration's mean image (noise curves, the pixel sensor).
pub const CALIBRATION_SCREENS: usize = 32;
/// Largest calibration (the budget's response uses `RESPONSE_CALIBRATION_SCREENS` of
/// skycov.system.fourier_spot).
pub const MAX_CALIBRATION_SCREENS: usize = 100_000;
/// `calibration_screens` = 0: calibrate on the exact long-exposure image (long_exposure.rs),
/// the limit of infinitely many screens.
pub const EXACT_CALIBRATION: usize = 0;
/// Frames per chunk (parallel inside, summed in order).
const CHUNK_PAIRS: usize = 256;

/// The sensor simulated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorSpec {
    pub telescope: Telescope,
    /// N of N×N (1: the full annular pupil).
    pub n_sub: usize,
    pub wavelength_m: f64,
    pub pixel_scale_rad: f64,
    /// CoG window side (pixels); the quad cell always reads 2×2.
    pub window_px: usize,
    pub centroid: Centroid,
    pub detector: DetectorNoise,
    /// Remove the telescope pupil's global Z-tilt from each screen.
    pub remove_tilt: bool,
    /// Pixel sub-sampling q (0: automatic, image.rs).
    pub oversample: usize,
}

/// A sensor ready to simulate: pupil, imaging, screens, gain.
#[derive(Clone, Debug)]
pub struct Simulator {
    pub spec: SensorSpec,
    pub pupil: SubaperturePupil,
    pub imaging: ImagingGeometry,
    pub screens: ScreenGenerator,
    /// Calibrated gain per axis (raw estimate per rad).
    pub gain: [f64; 2],
    /// The screen samples read (the pupil's box; `SubaperturePupil::support`): the screens are
    /// synthesised there only.
    pub support: Support,
}

impl Simulator {
    pub fn new(spec: SensorSpec, psd_nm2m2: &[f64], grid: FrequencyGrid, seed: u64) -> Result<Self> {
        Self::with_calibration(spec, psd_nm2m2, grid, seed, CALIBRATION_SCREENS)
    }

    /// [`Simulator::new`] with the gain calibrated on the mean image of `calibration_screens`
    /// screens (even, 2 … [`MAX_CALIBRATION_SCREENS`]), or with 0 on its infinite-screen limit,
    /// the exact long exposure ([`EXACT_CALIBRATION`], long_exposure.rs).
    pub fn with_calibration(
        spec: SensorSpec,
        psd_nm2m2: &[f64],
        grid: FrequencyGrid,
        seed: u64,
        calibration_screens: usize,
    ) -> Result<Self> {
        let finite =
            (2..=MAX_CALIBRATION_SCREENS).contains(&calibration_screens) && calibration_screens % 2 == 0;
        if !(finite || calibration_screens == EXACT_CALIBRATION) {
            return Err(Error::invalid(
                "calibration_screens",
                calibration_screens,
                format!("an even number of screens, 2 … {MAX_CALIBRATION_SCREENS}, or 0 (the exact long exposure)"),
            ));
        }
        spec.detector.check()?;
        let screens = ScreenGenerator::new(psd_nm2m2, grid)?;
        let pupil = SubaperturePupil::new(&spec.telescope, spec.n_sub, grid)?;
        let nw = match spec.centroid {
            Centroid::Cog => spec.window_px,
            Centroid::QuadCell => 2,
        };
        let imaging = ImagingGeometry::new(
            &pupil,
            spec.wavelength_m,
            spec.pixel_scale_rad,
            nw,
            spec.oversample,
        )?;
        let support = pupil.support(spec.remove_tilt);
        let mut sim = Simulator {
            spec,
            pupil,
            imaging,
            screens,
            gain: [1.0; 2],
            support,
        };
        sim.gain = sim.calibrate(seed, calibration_screens)?;
        Ok(sim)
    }

    /// The plane removed from a screen (nm/m): the pupil's global tilt, or none.
    fn removed(&self, screen: &[f64]) -> [f64; 2] {
        if self.spec.remove_tilt {
            self.pupil.pupil_tilt.slopes(screen)
        } else {
            [0.0; 2]
        }
    }

    /// Two independent screens of one synthesis on the simulation's support (0 elsewhere; the
    /// same numbers as `screens.draw_pair` there, screens.rs).
    pub fn draw_pair(&self, rng: &mut SplitMix64) -> (Vec<f64>, Vec<f64>) {
        self.screens.draw_pair_on(rng, &self.support)
    }

    /// The true sub-aperture Z-tilt (rad) of a screen after the removal.
    pub fn true_tilt(&self, screen: &[f64]) -> [f64; 2] {
        self.tilt_after(screen, self.removed(screen))
    }

    fn tilt_after(&self, screen: &[f64], r: [f64; 2]) -> [f64; 2] {
        let s = self.pupil.subaperture_tilt.slopes(screen);
        [1e-9 * (s[0] - r[0]), 1e-9 * (s[1] - r[1])]
    }

    /// The true tilt and the noise-free image of a screen (the removed plane fitted once).
    pub fn frame(&self, screen: &[f64]) -> ([f64; 2], Vec<f64>) {
        let r = self.removed(screen);
        let img = self.imaging.image(&self.pupil, screen, r, [0.0; 2]);
        (self.tilt_after(screen, r), img)
    }

    /// The noise-free image (photon fractions) of a screen plus a tilt (rad).
    pub fn image(&self, screen: &[f64], tilt_rad: [f64; 2]) -> Vec<f64> {
        self.imaging
            .image(&self.pupil, screen, self.removed(screen), tilt_rad)
    }

    fn raw(&self, pixels: &[f64]) -> [f64; 2] {
        self.spec
            .centroid
            .estimate(pixels, self.imaging.window_px, self.imaging.pixel_scale_rad)
    }

    /// The gain-corrected slope (rad) of detected pixels.
    pub fn slope(&self, pixels: &[f64]) -> [f64; 2] {
        let r = self.raw(pixels);
        [r[0] / self.gain[0], r[1] / self.gain[1]]
    }

    /// RTC calibration: tilts ±δ (δ = 0.1 λ/d) on the mean noise-free image of
    /// `screens` screens (stream 2), or on the exact long exposure for [`EXACT_CALIBRATION`],
    /// per axis.
    fn calibrate(&self, seed: u64, screens: usize) -> Result<[f64; 2]> {
        let delta = 0.1 * self.spec.wavelength_m / self.pupil.side_m;
        let tilts = [[delta, 0.0], [-delta, 0.0], [0.0, delta], [0.0, -delta]];
        if screens == EXACT_CALIBRATION {
            let otf = MeanOtf::new(
                &self.pupil,
                &self.screens,
                self.spec.wavelength_m,
                self.spec.remove_tilt,
            );
            let img = |t: usize| otf.image(&self.imaging, &self.pupil, tilts[t]);
            let gx = (self.raw(&img(0))[0] - self.raw(&img(1))[0]) / (2.0 * delta);
            let gy = (self.raw(&img(2))[1] - self.raw(&img(3))[1]) / (2.0 * delta);
            return checked_gains(gx, gy);
        }
        let sums: Vec<Vec<Vec<f64>>> = (0..screens / 2)
            .into_par_iter()
            .map(|p| {
                let (a, b) = self.draw_pair(&mut frame_rng(seed, 2, p as u64));
                // one pupil field per screen for the four tilts (image.rs: to rounding)
                let tilted = |s: &[f64]| {
                    self.imaging
                        .images_tilted(&self.pupil, s, self.removed(s), &tilts)
                };
                let (ia, ib) = (tilted(&a), tilted(&b));
                ia.iter()
                    .zip(&ib)
                    .map(|(x, y)| x.iter().zip(y).map(|(u, v)| u + v).collect())
                    .collect()
            })
            .collect();
        let npx = self.imaging.window_px * self.imaging.window_px;
        let mean = |t: usize| -> Vec<f64> { (0..npx).map(|k| sums.iter().map(|s| s[t][k]).sum()).collect() };
        let gx = (self.raw(&mean(0))[0] - self.raw(&mean(1))[0]) / (2.0 * delta);
        let gy = (self.raw(&mean(2))[1] - self.raw(&mean(3))[1]) / (2.0 * delta);
        checked_gains(gx, gy)
    }
}

/// The calibrated gains, or the error naming the axis that found no response to a tilt.
fn checked_gains(gx: f64, gy: f64) -> Result<[f64; 2]> {
    for (name, g) in [("x", gx), ("y", gy)] {
        if !(g.is_finite() && g > 0.0) {
            return Err(Error::invalid(
                format!("centroid gain ({name})"),
                g,
                "the calibration found no response to a tilt: the spot does not fit the window (check pixel_scale and window_px)",
            ));
        }
    }
    Ok([gx, gy])
}

/// One point of a noise curve: the error (measured − true slope, rad) per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    pub photons: f64,
    pub mean: [f64; 2],
    /// Variance (rad², unbiased) and its standard error √((m₄ − m₂²)/M).
    pub var: [f64; 2],
    pub var_se: [f64; 2],
}

/// A simulated noise curve and what it rests on.
#[derive(Clone, Debug)]
pub struct NoiseCurve {
    pub points: Vec<CurvePoint>,
    /// The infinite-flux error (the noise-free image): the aliasing floor.
    pub floor: CurvePoint,
    /// Variance of the true sub-aperture tilt (rad² per axis): the signal's own jitter.
    pub true_tilt_var: [f64; 2],
    pub gain: [f64; 2],
    pub fill: f64,
    pub centre_m: [f64; 2],
    pub oversample: usize,
    pub frames: usize,
}

/// One frame: (true tilt, noise-free error, error per flux), rad.
type FrameErrors = ([f64; 2], [f64; 2], Vec<[f64; 2]>);

/// Power sums Σ e^p, p = 1…4, per axis.
#[derive(Clone, Copy, Default)]
struct Moments {
    s: [[f64; 4]; 2],
    m: usize,
}

impl Moments {
    fn add(&mut self, e: [f64; 2]) {
        for a in 0..2 {
            let mut p = 1.0;
            for k in 0..4 {
                p *= e[a];
                self.s[a][k] += p;
            }
        }
        self.m += 1;
    }

    fn point(&self, photons: f64) -> CurvePoint {
        let m = self.m as f64;
        let mut out = CurvePoint {
            photons,
            mean: [0.0; 2],
            var: [0.0; 2],
            var_se: [0.0; 2],
        };
        for a in 0..2 {
            let [s1, s2, s3, s4] = self.s[a].map(|v| v / m);
            let mu = s1;
            let m2 = (s2 - mu * mu).max(0.0);
            let m4 = s4 - 4.0 * mu * s3 + 6.0 * mu * mu * s2 - 3.0 * mu.powi(4);
            out.mean[a] = mu;
            out.var[a] = m2 * m / (m - 1.0);
            out.var_se[a] = ((m4 - m2 * m2).max(0.0) / m).sqrt();
        }
        out
    }
}

fn check_inputs(photons: &[f64], frames: usize) -> Result<()> {
    if !(2..=MAX_FRAMES).contains(&frames) {
        return Err(Error::invalid(
            "frames",
            frames,
            format!("the number of frames must be 2 … {MAX_FRAMES}"),
        ));
    }
    if photons.is_empty() || photons.len() > MAX_FLUXES {
        return Err(Error::invalid(
            "photons",
            format!("{} values", photons.len()),
            format!("give 1 … {MAX_FLUXES} fluxes"),
        ));
    }
    for (i, &p) in photons.iter().enumerate() {
        if !(p.is_finite() && (0.0..=1e12).contains(&p)) {
            return Err(Error::invalid(
                format!("photons[{i}]"),
                p,
                "photo-electrons per sub-aperture per frame in [0, 1e12]",
            ));
        }
    }
    Ok(())
}

/// The simulated noise curve of `spec` on the residual PSD (nm²·m², `grid`) at each flux of
/// `photons` (photo-electrons per sub-aperture per frame), over `frames` frames; `cancel` is
/// polled between chunks of frames.
#[allow(clippy::too_many_arguments)]
pub fn noise_curve(
    spec: SensorSpec,
    psd_nm2m2: &[f64],
    grid: FrequencyGrid,
    photons: &[f64],
    frames: usize,
    seed: u64,
    cancel: Cancel<'_>,
) -> Result<NoiseCurve> {
    noise_curve_calibrated(
        spec,
        psd_nm2m2,
        grid,
        photons,
        frames,
        seed,
        CALIBRATION_SCREENS,
        cancel,
    )
}

/// [`noise_curve`] with the gain calibrated on `calibration_screens` screens (0: the exact long
/// exposure, [`Simulator::with_calibration`]).
#[allow(clippy::too_many_arguments)]
pub fn noise_curve_calibrated(
    spec: SensorSpec,
    psd_nm2m2: &[f64],
    grid: FrequencyGrid,
    photons: &[f64],
    frames: usize,
    seed: u64,
    calibration_screens: usize,
    cancel: Cancel<'_>,
) -> Result<NoiseCurve> {
    check_inputs(photons, frames)?;
    let sim = Simulator::with_calibration(spec, psd_nm2m2, grid, seed, calibration_screens)?;
    let nf = photons.len();
    let mut acc = vec![Moments::default(); nf];
    let mut floor = Moments::default();
    let mut truth = Moments::default();
    let pairs = frames.div_ceil(2);
    let mut start = 0;
    while start < pairs {
        crate::cancel::poll(cancel)?;
        let end = (start + CHUNK_PAIRS).min(pairs);
        // per frame: (true tilt, noise-free error, errors per flux)
        let chunk: Vec<Vec<FrameErrors>> = (start..end)
            .into_par_iter()
            .map(|p| {
                let (a, b) = sim.draw_pair(&mut frame_rng(seed, 0, p as u64));
                let mut out = Vec::with_capacity(2);
                let mut px = Vec::new();
                for (h, screen) in [a, b].iter().enumerate() {
                    let f = 2 * p + h;
                    if f >= frames {
                        break;
                    }
                    let (t, img) = sim.frame(screen);
                    let nf_slope = sim.slope(&img);
                    let mut rng = frame_rng(seed, 1, f as u64);
                    let errs = photons
                        .iter()
                        .map(|&n| {
                            spec.detector.detect(&img, n, &mut rng, &mut px);
                            let s = sim.slope(&px);
                            [s[0] - t[0], s[1] - t[1]]
                        })
                        .collect();
                    out.push((t, [nf_slope[0] - t[0], nf_slope[1] - t[1]], errs));
                }
                out
            })
            .collect();
        for frame in chunk.into_iter().flatten() {
            truth.add(frame.0);
            floor.add(frame.1);
            for (m, e) in acc.iter_mut().zip(frame.2) {
                m.add(e);
            }
        }
        start = end;
    }
    let t = truth.point(f64::INFINITY);
    Ok(NoiseCurve {
        points: acc.iter().zip(photons).map(|(m, &n)| m.point(n)).collect(),
        floor: floor.point(f64::INFINITY),
        true_tilt_var: t.var,
        gain: sim.gain,
        fill: sim.pupil.fill,
        centre_m: sim.pupil.centre_m,
        oversample: sim.imaging.oversample,
        frames,
    })
}

/// A single-frame pixel sensor for the end-to-end loop Monte Carlo: every call draws a fresh
/// HO residual screen (the two halves of one synthesis serve two calls), adds the tilt, images,
/// detects and centroids; the slope is gain-corrected (rad).
#[derive(Clone, Debug)]
pub struct PixelSensor {
    pub sim: Simulator,
    spare: Option<Vec<f64>>,
}

impl PixelSensor {
    pub fn new(spec: SensorSpec, psd_nm2m2: &[f64], grid: FrequencyGrid, seed: u64) -> Result<Self> {
        Ok(PixelSensor {
            sim: Simulator::new(spec, psd_nm2m2, grid, seed)?,
            spare: None,
        })
    }

    /// The measured slope (rad) for a tip/tilt `tilt_rad` (rad) at `photons` per sub-aperture.
    pub fn measure(&mut self, tilt_rad: [f64; 2], photons: f64, rng: &mut SplitMix64) -> [f64; 2] {
        let screen = match self.spare.take() {
            Some(s) => s,
            None => {
                let (a, b) = self.sim.draw_pair(rng);
                self.spare = Some(b);
                a
            }
        };
        let img = self.sim.image(&screen, tilt_rad);
        let mut px = Vec::with_capacity(img.len());
        self.sim
            .spec
            .detector
            .detect(&img, photons.max(0.0), rng, &mut px);
        self.sim.slope(&px)
    }
}
