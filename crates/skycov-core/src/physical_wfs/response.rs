//! The budget's centroid noise from the physical-optics images (issue #12 item 2): the
//! first-order (delta-method) noise coefficients of the simulated sensor's ratio estimator,
//! measured on noise-free short-exposure frames and mapped onto the analytic model's
//! [`SpotResponse`] fields, so that [`Detector::slope_noise_with`] stays the only evaluator.
//!
//! Estimator (centroid.rs): c = Σ w_i n_i / Σ n_i over the window, w_i = x_i (CoG, rad) or ±1
//! per axis (quad cell), n_i = N I_i + noise the background-subtracted pixels at N photons per
//! sub-aperture, Var(n_i) = F² N I_i + σ_r² + F² b (detector.rs). To first order in the noise
//! (the delta method of a ratio; e.g. Thomas et al. 2006 MNRAS 371, 323 §2), for frame k with
//! noise-free image I_k (photon fractions), window flux W_k = Σ I_ki and estimate c_k:
//!   Var(c | k) = F² A_k / N + (σ_r² + F² b) B_k / N²,
//!   A_k = Σ (w_i − c_k)² I_ki / W_k²,   B_k = Σ (w_i − c_k)² / W_k².
//! The slope is c/g (g the simulator's calibrated gain) and the true slope t_k the Z-tilt, so
//! over frames σ²(N) = floor + [F² ⟨A⟩/N + (σ_r² + F² b) ⟨B⟩/N²]/g², floor = Var_k(c_k/g − t_k)
//! (the noise-free images' error: the aliasing of the seed's Fig. 2 roll-off, the speckle's
//! motion of the window flux and the centroid).
//!
//! Everything is per axis a of the image (x, y; a star at (d, 0) has x radial, y tangential):
//! A, B, g and the floor of axis a book that axis's σ², each axis with its own gain (averaging
//! the gains before squaring biased the booked photon term low by up to 1.2 off axis, where the
//! radially elongated halo gives g_r < g_t; docs/validation.md "physical response").
//!
//! Mapping onto noise.rs (σ² = (F² V N + (σ_r² + F² b) P)/K², K = gain·N): with
//!   in_window = ⟨W⟩, gain = g ⟨W⟩, moment V = ⟨A⟩ ⟨W⟩², pixel_moment P = ⟨B⟩ ⟨W⟩²,
//! F² V N/K² = F² ⟨A⟩/(g² N) and (σ_r² + F² b) P/K² = (σ_r² + F² b) ⟨B⟩/(g² N²), exactly the
//! sum above; the saturation range (CoG: half_width·in_window/gain = half_width/g; quad cell:
//! in_window/gain = 1/g) is the simulator's clamp over its gain; the normalising-flux factor
//! 1 + 3c² + 15c⁴ (c² = Var ΣI/⟨ΣI⟩² with ⟨ΣI⟩ = ⟨W⟩ N: the second order of the estimate's own
//! denominator) and the clamp are the model's; the measured response applies the factor to the
//! quad cell too (its ratio has the same denominator; without it the 1×1 quad cell of the tests
//! is 27 % low at window SNR 3.9).
//! Every field is per photon of the star, so mixing bands by photons mixes them linearly
//! (exact when the bands' images share W and c; the floor's mix is an approximation).
//!
//! Temporal assumption of the floor: the per-frame error is booked as white noise at the frame
//! rate, reduced by the loop like the photon noise (as the seed's Fig. 2 curves carry it into the
//! noise); the HO residual's speckle decorrelates in ~D/v ≈ 4 ms for the ELT, a few frames.
//!
//! Frames: pair p of `frame_rng(seed, 0, p)` as in curves.rs.

use super::centroid::Centroid;
use super::curves::Simulator;
use super::{frame_rng, MAX_FRAMES};
use crate::cancel::Cancel;
use crate::error::{Error, Result};
use crate::noise::WindowResponse;
use rayon::prelude::*;

/// Frames per parallel chunk (summed in order: independent of the thread count).
const CHUNK_PAIRS: usize = 128;

/// The delta-method coefficients of one noise-free frame for one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameCoefficients {
    /// Window flux W (fraction of the sub-aperture's photons).
    pub window: f64,
    /// Noise-free raw estimate c (CoG: rad; quad cell: the normalised difference).
    pub estimate: f64,
    /// A = Σ (w_i − c)² I_i / W² and B = Σ (w_i − c)² / W².
    pub photon: f64,
    pub pixel: f64,
}

/// The coefficients of `image` (photon fractions, `nw`×`nw`, row-major (iy, ix)) for axis
/// `axis` (0: x, 1: y) of `centroid`, pixels of `pixel_rad`. W = 0 gives infinite A and B.
pub fn frame_coefficients(
    centroid: Centroid,
    image: &[f64],
    nw: usize,
    pixel_rad: f64,
    axis: usize,
) -> FrameCoefficients {
    let c = centroid.estimate(image, nw, pixel_rad)[axis];
    let weight = |i: usize| -> f64 {
        let j = if axis == 0 { i % nw } else { i / nw };
        match centroid {
            Centroid::Cog => (j as f64 + 0.5 - 0.5 * nw as f64) * pixel_rad,
            Centroid::QuadCell => {
                if j >= nw / 2 {
                    1.0
                } else {
                    -1.0
                }
            }
        }
    };
    let (mut w, mut a, mut b) = (0.0, 0.0, 0.0);
    for (i, &v) in image.iter().enumerate() {
        let d = weight(i) - c;
        w += v;
        a += d * d * v;
        b += d * d;
    }
    FrameCoefficients {
        window: w,
        estimate: c,
        photon: a / (w * w),
        pixel: b / (w * w),
    }
}

/// The frame averages of the coefficients and their standard errors, per axis of the image
/// (0: x, 1: y; for a star at (d, 0) the radial and tangential axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResponseCoefficients {
    pub frames: usize,
    /// ⟨W⟩ (shared by the axes), and per axis the calibrated gain g, ⟨A⟩, ⟨B⟩ and the floor
    /// (rad²).
    pub window: f64,
    pub gain: [f64; 2],
    pub photon: [f64; 2],
    pub pixel: [f64; 2],
    pub floor: [f64; 2],
    /// Standard errors of ⟨A⟩, ⟨B⟩ (sd/√M over the frames) and of the floor (√((m₄ − m₂²)/M)).
    pub photon_se: [f64; 2],
    pub pixel_se: [f64; 2],
    pub floor_se: [f64; 2],
}

impl ResponseCoefficients {
    /// The noise fields of noise.rs's response (the mapping of the module comment), per axis:
    /// each axis with its own gain (A_a/g_a², no mean of the gains before squaring).
    pub fn window_response(&self) -> WindowResponse {
        let w = self.window;
        WindowResponse {
            in_window: w,
            gain: self.gain.map(|g| g * w),
            moment: self.photon.map(|a| a * w * w),
            pixel_moment: self.pixel.map(|b| b * w * w),
            floor: self.floor,
        }
    }

    /// First-order σ² (rad², axis `axis`) at `photons` per sub-aperture per frame, background
    /// `background_e` per pixel, read noise σ_r, excess variance F²: floor + [F² ⟨A⟩/N +
    /// (σ_r² + F² b) ⟨B⟩/N²]/g², without the normalising-flux factor and the clamp (those are
    /// noise.rs's; this is the bare delta method, for the tests), and its standard error (the
    /// three terms' SEs combined as independent; the gain is the simulator's, not re-estimated).
    pub fn first_order(
        &self,
        axis: usize,
        photons: f64,
        background_e: f64,
        read_noise_e: f64,
        excess_var: f64,
    ) -> (f64, f64) {
        let pv = read_noise_e * read_noise_e + excess_var * background_e;
        let g2 = self.gain[axis] * self.gain[axis];
        let var = self.floor[axis]
            + (excess_var * self.photon[axis] / photons + pv * self.pixel[axis] / (photons * photons)) / g2;
        let a = excess_var * self.photon_se[axis] / photons / g2;
        let b = pv * self.pixel_se[axis] / (photons * photons) / g2;
        (
            var,
            (a * a + b * b + self.floor_se[axis] * self.floor_se[axis]).sqrt(),
        )
    }
}

/// Per frame: the window flux and per axis A, B and the floor's error.
struct Frame {
    window: f64,
    photon: [f64; 2],
    pixel: [f64; 2],
    error: [f64; 2],
}

/// How many frames the floor needs: more frames (up to `max_frames`) until each axis's floor has
/// a standard error ≤ max(`relative` × floor, `absolute` rad²). The frames' own scatter is most
/// of the floor's seed-to-seed spread off axis (docs/validation.md "Per-axis physical
/// response"); on axis the floor is negligible and the absolute bound stops at the first frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorTarget {
    pub relative: f64,
    pub absolute: f64,
    pub max_frames: usize,
}

impl FloorTarget {
    /// The frames (≥ `done`, ≤ `max_frames`, whole chunks of pairs) that bring each axis's
    /// standard error to its bound, from the first frames' SE (SE ∝ 1/√M).
    fn frames_needed(&self, r: &ResponseCoefficients) -> usize {
        let mut want = r.frames as f64;
        for a in 0..2 {
            let bound = (self.relative * r.floor[a]).max(self.absolute);
            if r.floor_se[a] > bound {
                want = want.max(r.frames as f64 * (r.floor_se[a] / bound).powi(2));
            }
        }
        if want <= r.frames as f64 {
            return r.frames;
        }
        let chunk = 2 * CHUNK_PAIRS;
        let want = (want.ceil() as usize).div_ceil(chunk) * chunk;
        want.min(self.max_frames).max(r.frames)
    }

    fn check(&self, frames: usize) -> Result<()> {
        if !(self.relative.is_finite() && self.relative > 0.0) {
            return Err(Error::invalid(
                "floor_rel_se",
                self.relative,
                "a relative standard error > 0",
            ));
        }
        if !(self.absolute.is_finite() && self.absolute >= 0.0) {
            return Err(Error::invalid(
                "floor_abs_se",
                self.absolute,
                "an absolute standard error ≥ 0 (rad²)",
            ));
        }
        if !(frames..=MAX_FRAMES).contains(&self.max_frames) {
            return Err(Error::invalid(
                "max_frames",
                self.max_frames,
                format!("at least the first frames ({frames}) and at most {MAX_FRAMES}"),
            ));
        }
        Ok(())
    }
}

/// The response of `sim`'s sensor over `frames` noise-free frames (screens of stream 0 of
/// `seed`); `cancel` is polled between chunks.
pub fn response(
    sim: &Simulator,
    frames: usize,
    seed: u64,
    cancel: Cancel<'_>,
) -> Result<ResponseCoefficients> {
    response_to_target(sim, frames, None, seed, cancel)
}

/// [`response`] over `frames` frames and then, with a `target`, over as many more of the same
/// sequence as [`FloorTarget`] asks, re-estimated after each extension (frames `frames`,
/// `frames + 1`, … : the result is that of [`response`] at the final count).
pub fn response_to_target(
    sim: &Simulator,
    frames: usize,
    target: Option<FloorTarget>,
    seed: u64,
    cancel: Cancel<'_>,
) -> Result<ResponseCoefficients> {
    if !(2..=MAX_FRAMES).contains(&frames) {
        return Err(Error::invalid(
            "frames",
            frames,
            format!("the number of frames must be 2 … {MAX_FRAMES}"),
        ));
    }
    if let Some(t) = target {
        t.check(frames)?;
    }
    let mut all = Vec::with_capacity(frames);
    frames_into(sim, 0, frames, seed, cancel, &mut all)?;
    let mut r = summarise(sim, &all)?;
    let Some(t) = target else {
        return Ok(r);
    };
    // the first frames' SE is itself uncertain (±1/√(2M) relative): re-estimate after each
    // extension until the bound holds or the cap is reached (the count grows every round)
    loop {
        let more = t.frames_needed(&r);
        if more == r.frames {
            return Ok(r);
        }
        frames_into(sim, r.frames, more, seed, cancel, &mut all)?;
        r = summarise(sim, &all)?;
    }
}

/// Frames `from` … `to − 1` (frame f: screen f % 2 of pair f/2) appended to `all` in order.
fn frames_into(
    sim: &Simulator,
    from: usize,
    to: usize,
    seed: u64,
    cancel: Cancel<'_>,
    all: &mut Vec<Frame>,
) -> Result<()> {
    let nw = sim.imaging.window_px;
    let p = sim.imaging.pixel_scale_rad;
    let centroid = sim.spec.centroid;
    let mut start = from / 2;
    let pairs = to.div_ceil(2);
    while start < pairs {
        crate::cancel::poll(cancel)?;
        let end = (start + CHUNK_PAIRS).min(pairs);
        let chunk: Vec<Vec<Frame>> = (start..end)
            .into_par_iter()
            .map(|pair| {
                let (a, b) = sim.draw_pair(&mut frame_rng(seed, 0, pair as u64));
                let mut out = Vec::with_capacity(2);
                for (h, screen) in [a, b].iter().enumerate() {
                    let f = 2 * pair + h;
                    if f < from || f >= to {
                        continue;
                    }
                    let (t, img) = sim.frame(screen);
                    let cx = frame_coefficients(centroid, &img, nw, p, 0);
                    let cy = frame_coefficients(centroid, &img, nw, p, 1);
                    out.push(Frame {
                        window: cx.window,
                        photon: [cx.photon, cy.photon],
                        pixel: [cx.pixel, cy.pixel],
                        error: [cx.estimate / sim.gain[0] - t[0], cy.estimate / sim.gain[1] - t[1]],
                    });
                }
                out
            })
            .collect();
        all.extend(chunk.into_iter().flatten());
        start = end;
    }
    Ok(())
}

/// The frame averages of [`ResponseCoefficients`].
fn summarise(sim: &Simulator, all: &[Frame]) -> Result<ResponseCoefficients> {
    let m = all.len() as f64;
    let mean_se = |f: &dyn Fn(&Frame) -> f64| -> (f64, f64) {
        let mu = all.iter().map(f).sum::<f64>() / m;
        let var = all.iter().map(|x| (f(x) - mu).powi(2)).sum::<f64>() / (m - 1.0);
        (mu, (var / m).sqrt())
    };
    let (window, _) = mean_se(&|f| f.window);
    let (mut photon, mut photon_se, mut pixel, mut pixel_se) = ([0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2]);
    let (mut floor, mut floor_se) = ([0.0; 2], [0.0; 2]);
    for a in 0..2 {
        (photon[a], photon_se[a]) = mean_se(&|f| f.photon[a]);
        (pixel[a], pixel_se[a]) = mean_se(&|f| f.pixel[a]);
        let mu = all.iter().map(|f| f.error[a]).sum::<f64>() / m;
        let m2 = all.iter().map(|f| (f.error[a] - mu).powi(2)).sum::<f64>() / m;
        let m4 = all.iter().map(|f| (f.error[a] - mu).powi(4)).sum::<f64>() / m;
        floor[a] = m2 * m / (m - 1.0);
        floor_se[a] = ((m4 - m2 * m2).max(0.0) / m).sqrt();
    }
    let out = ResponseCoefficients {
        frames: all.len(),
        window,
        gain: sim.gain,
        photon,
        pixel,
        floor,
        photon_se,
        pixel_se,
        floor_se,
    };
    if !(window > 0.0 && photon.iter().chain(&pixel).all(|v| v.is_finite())) {
        return Err(Error::invalid(
            "window response",
            format!("{out:?}"),
            "the noise-free images put no light in the window in some frame (check pixel_scale and window_px)",
        ));
    }
    Ok(out)
}
