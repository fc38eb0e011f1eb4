//! The short-exposure image of one sub-aperture of an N×N low-order Shack-Hartmann.
//!
//! Pupil: the lenslet's square d×d (d = D/N; the lenslets tile [−R, R]², docs/conventions.md)
//! intersected with the telescope's annulus (for N = 1 the annulus itself), sampled on the
//! screen grid (step dx) with each sample weighted by its illuminated area (8×8 sub-samples).
//! The sub-aperture simulated is, in the row just above y = 0 (N even; the middle row for N odd),
//! the one with x ≥ 0 of largest illuminated area (nearest the centre on ties).
//!
//! Image (Fraunhofer; Goodman, *Introduction to Fourier Optics*, eq. 4-17): the field at angle
//! α is E(α) = Σ_x A(x) e^{i 2π w(x)/λ} e^{−2πi x·α/λ} dx², w the wavefront (so a tilt w = t·x
//! moves the image to α = t), by the separable matrix Fourier transform E = C_y U C_xᵀ on faer
//! (any pixel scale, only the window's pixels). Intensity per unit solid angle |E|²/(λ² Σ A² dx²)
//! integrates to 1 over the sky (Parseval), so the image is the fraction of the sub-aperture's
//! photons per pixel; light outside the window is lost. The normalisation uses the area Σ A dx²
//! rather than Σ A² dx²: the grey edge samples scatter (1 − A)·A of their light to angles of
//! order λ/dx (0.7 % for the ELT on 125 samples), an artefact of the sampling; near the axis the
//! field is that of the true pupil, whose energy is λ² × its area. Pixel response: a box of one pixel,
//! integrated by the midpoint rule on q×q sub-samples per pixel (q from [`ImagingGeometry`]).
//!
//! Z-tilt: the least-squares plane of the wavefront over the weighted (illuminated) samples of
//! an aperture — the tilt of the sub-aperture a noise-free measurement is compared with, and the
//! global tilt of the telescope pupil the NGS loop removes.

use crate::atmosphere::Telescope;
use crate::error::{positive, Error, Result};
use crate::fourier::FrequencyGrid;
use crate::psf::subaperture::check_n_sub;
use faer::{c64, Mat};
use std::f64::consts::PI;

/// Sub-samples per axis of a pupil sample for its illuminated area.
const AREA_SUBSAMPLES: usize = 8;
/// Fewest screen samples across a sub-aperture.
pub const MIN_SAMPLES_ACROSS: f64 = 6.0;
/// Largest detector window side (pixels) and pixel sub-sampling.
pub const MAX_WINDOW_PX: usize = 256;
pub const MAX_OVERSAMPLE: usize = 16;

/// The weighted least-squares plane w ≈ a + b x + c y over a set of samples: the 3×3 normal
/// matrix is inverted once; [`PlaneFit::slopes`] gives (b, c).
#[derive(Clone, Debug)]
pub struct PlaneFit {
    /// (grid index, weight, x, y) of every sample with weight > 0.
    samples: Vec<(usize, f64, f64, f64)>,
    inverse: [[f64; 3]; 3],
}

fn invert3(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (a, b) = ((j + 1) % 3, (j + 2) % 3);
            let (c, d) = ((i + 1) % 3, (i + 2) % 3);
            r[i][j] = (m[a][c] * m[b][d] - m[a][d] * m[b][c]) / det;
        }
    }
    Some(r)
}

impl PlaneFit {
    fn new(samples: Vec<(usize, f64, f64, f64)>) -> Result<Self> {
        let mut m = [[0.0; 3]; 3];
        for &(_, w, x, y) in &samples {
            let v = [1.0, x, y];
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += w * v[i] * v[j];
                }
            }
        }
        let inverse = invert3(m).ok_or_else(|| {
            Error::invalid(
                "n",
                samples.len(),
                "the aperture holds too few screen samples to fit a tilt",
            )
        })?;
        Ok(PlaneFit { samples, inverse })
    }

    /// (∂w/∂x, ∂w/∂y) of the least-squares plane of `screen` (its units per m).
    pub fn slopes(&self, screen: &[f64]) -> [f64; 2] {
        let mut r = [0.0; 3];
        for &(k, w, x, y) in &self.samples {
            let v = w * screen[k];
            r[0] += v;
            r[1] += v * x;
            r[2] += v * y;
        }
        let s = |i: usize| (0..3).map(|j| self.inverse[i][j] * r[j]).sum::<f64>();
        [s(1), s(2)]
    }

    /// The slopes as linear functionals of the screen: per axis the weights c_j on the n²
    /// grid with [`PlaneFit::slopes`] = Σ_j c_j s_j (row j of the normal matrix's inverse
    /// applied to (1, x, y), times the sample's weight).
    pub fn weights(&self, n2: usize) -> [Vec<f64>; 2] {
        let mut c = [vec![0.0; n2], vec![0.0; n2]];
        for &(k, w, x, y) in &self.samples {
            let v = [1.0, x, y];
            for (a, ca) in c.iter_mut().enumerate() {
                ca[k] += w * (0..3).map(|j| self.inverse[a + 1][j] * v[j]).sum::<f64>();
            }
        }
        c
    }
}

/// Illuminated fraction of the sample square centred at (x, y), side dx, of the annulus
/// (r_in ≤ r ≤ r_out) ∩ the box [bx0, bx1]×[by0, by1].
fn area(x: f64, y: f64, dx: f64, ann: (f64, f64), bx: [f64; 4]) -> f64 {
    let m = AREA_SUBSAMPLES;
    // The sub-samples fill the square [x ± hs]×[y ± hs]: a square wholly inside (or outside)
    // the region by more than the rounding of their coordinates (eps) counts m² (or 0) of
    // them, so only the squares on an edge are counted one by one (the same result).
    let hs = (0.5 - 0.5 / m as f64) * dx;
    let eps = 1e-9 * dx;
    let (ax, ay) = (x.abs(), y.abs());
    let far = (ax + hs).hypot(ay + hs);
    let near = (ax - hs).max(0.0).hypot((ay - hs).max(0.0));
    let (lo_x, hi_x, lo_y, hi_y) = (x - hs, x + hs, y - hs, y + hs);
    if far < ann.0 - eps
        && near > ann.1 + eps
        && lo_x > bx[0] + eps
        && hi_x < bx[1] - eps
        && lo_y > bx[2] + eps
        && hi_y < bx[3] - eps
    {
        return 1.0;
    }
    if near > ann.0 + eps
        || far < ann.1 - eps
        || hi_x < bx[0] - eps
        || lo_x > bx[1] + eps
        || hi_y < bx[2] - eps
        || lo_y > bx[3] + eps
    {
        return 0.0;
    }
    area_counted(x, y, dx, ann, bx)
}

/// [`area`] by counting the m² sub-samples.
fn area_counted(x: f64, y: f64, dx: f64, ann: (f64, f64), bx: [f64; 4]) -> f64 {
    let m = AREA_SUBSAMPLES;
    let mut inside = 0usize;
    for a in 0..m {
        let sy = y + ((a as f64 + 0.5) / m as f64 - 0.5) * dx;
        for b in 0..m {
            let sx = x + ((b as f64 + 0.5) / m as f64 - 0.5) * dx;
            let r = sx.hypot(sy);
            if r <= ann.0 && r >= ann.1 && sx >= bx[0] && sx <= bx[1] && sy >= bx[2] && sy <= bx[3] {
                inside += 1;
            }
        }
    }
    inside as f64 / (m * m) as f64
}

/// One sub-aperture on the screen grid, and the telescope pupil's global tilt fit.
#[derive(Clone, Debug)]
pub struct SubaperturePupil {
    pub grid: FrequencyGrid,
    pub n_sub: usize,
    /// Side d = D/N (m) and centre (m) of the simulated sub-aperture.
    pub side_m: f64,
    pub centre_m: [f64; 2],
    /// Illuminated fraction of the d×d square.
    pub fill: f64,
    /// The sample box: first row and column, rows and columns.
    pub(crate) box0: (usize, usize),
    pub(crate) shape: (usize, usize),
    /// Amplitude A per box sample (row-major) and the illuminated area in samples, Σ A.
    pub(crate) amplitude: Vec<f64>,
    pub(crate) energy: f64,
    /// Coordinates (m) of the box's rows (y) and columns (x), relative to the centre.
    pub(crate) ys: Vec<f64>,
    pub(crate) xs: Vec<f64>,
    /// Z-tilt of the sub-aperture and of the telescope pupil.
    pub subaperture_tilt: PlaneFit,
    pub pupil_tilt: PlaneFit,
}

impl SubaperturePupil {
    pub fn new(tel: &Telescope, n_sub: usize, grid: FrequencyGrid) -> Result<Self> {
        let n_sub = check_n_sub(n_sub)?;
        let (n, dx) = (grid.n, 1.0 / (grid.n as f64 * grid.dk));
        let big = tel.diameter_m;
        let d = big / n_sub as f64;
        if grid.box_m() < big * (1.0 - 1e-12) {
            return Err(Error::invalid(
                "dk",
                grid.dk,
                format!(
                    "the screen's box 1/dk = {:.3} m must hold the pupil (D = {big} m): dk ≤ {:.6} 1/m",
                    grid.box_m(),
                    1.0 / big
                ),
            ));
        }
        if d / dx < MIN_SAMPLES_ACROSS {
            return Err(Error::invalid(
                "n",
                n,
                format!(
                    "a sub-aperture (d = {d:.4} m) spans {:.2} screen samples of dx = {dx:.4} m; at least {MIN_SAMPLES_ACROSS} are needed (raise n)",
                    d / dx
                ),
            ));
        }
        let r = 0.5 * big;
        let ann = (r, r * tel.obstruction);
        let coord = |i: usize| (i as f64 - (n / 2) as f64) * dx;
        let unbounded = [f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY];
        // the telescope pupil (its global Z-tilt)
        let mut pupil = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (coord(j), coord(i));
                if x.hypot(y) > r + dx || x.hypot(y) < ann.1 - dx {
                    continue;
                }
                let w = area(x, y, dx, ann, unbounded);
                if w > 0.0 {
                    pupil.push((i * n + j, w, x, y));
                }
            }
        }
        let pupil_tilt = PlaneFit::new(pupil)?;
        // the lenslet: row just above y = 0 (N even) / the middle row (N odd); x ≥ 0, largest area
        let iy = n_sub / 2;
        let y0 = -r + iy as f64 * d;
        let mut best: Option<(f64, usize)> = None;
        for ix in n_sub / 2..n_sub {
            let x0 = -r + ix as f64 * d;
            let bx = [x0, x0 + d, y0, y0 + d];
            let (lo, hi) = (((x0 / dx).floor() as i64 - 1), ((x0 + d) / dx).ceil() as i64 + 1);
            let (vlo, vhi) = (((y0 / dx).floor() as i64 - 1), ((y0 + d) / dx).ceil() as i64 + 1);
            let mut a = 0.0;
            for vi in vlo..=vhi {
                for vj in lo..=hi {
                    a += area(vj as f64 * dx, vi as f64 * dx, dx, ann, bx);
                }
            }
            let fill = a * dx * dx / (d * d);
            if best.is_none_or(|(f, _)| fill > f + 1e-9) {
                best = Some((fill, ix));
            }
        }
        let (fill, ix) = best.expect("n_sub ≥ 1 gives one candidate");
        let x0 = -r + ix as f64 * d;
        let bx = [x0, x0 + d, y0, y0 + d];
        let centre = [x0 + 0.5 * d, y0 + 0.5 * d];
        let idx = |v: f64| ((v / dx).round() as i64 + (n / 2) as i64).clamp(0, n as i64 - 1) as usize;
        let (i0, i1) = (idx(y0 - dx), idx(y0 + d + dx));
        let (j0, j1) = (idx(x0 - dx), idx(x0 + d + dx));
        let shape = (i1 - i0 + 1, j1 - j0 + 1);
        let mut amplitude = vec![0.0; shape.0 * shape.1];
        let mut sub = Vec::new();
        for a in 0..shape.0 {
            for b in 0..shape.1 {
                let (i, j) = (i0 + a, j0 + b);
                let w = area(coord(j), coord(i), dx, ann, bx);
                amplitude[a * shape.1 + b] = w;
                if w > 0.0 {
                    sub.push((i * n + j, w, coord(j), coord(i)));
                }
            }
        }
        // the area Σ A (not Σ A²): the grey edge's far-angle scatter is an artefact of the
        // sampling, the field near the axis is that of the true pupil, whose energy is λ²·area
        let energy: f64 = amplitude.iter().sum();
        Ok(SubaperturePupil {
            grid,
            n_sub,
            side_m: d,
            centre_m: centre,
            fill,
            box0: (i0, j0),
            shape,
            amplitude,
            energy,
            ys: (0..shape.0).map(|a| coord(i0 + a) - centre[1]).collect(),
            xs: (0..shape.1).map(|b| coord(j0 + b) - centre[0]).collect(),
            subaperture_tilt: PlaneFit::new(sub)?,
            pupil_tilt,
        })
    }

    /// The rows × columns of the screen grid the simulation reads: the field's box, the
    /// sub-aperture's tilt samples and, `with_pupil`, the telescope pupil's (its global tilt).
    pub fn support(&self, with_pupil: bool) -> super::screens::Support {
        let n = self.grid.n;
        let (i0, j0) = self.box0;
        let (mut r, mut c) = ((i0, i0 + self.shape.0), (j0, j0 + self.shape.1));
        let fits = [&self.subaperture_tilt, &self.pupil_tilt];
        for fit in &fits[..if with_pupil { 2 } else { 1 }] {
            for &(k, ..) in &fit.samples {
                let (i, j) = (k / n, k % n);
                r = (r.0.min(i), r.1.max(i + 1));
                c = (c.0.min(j), c.1.max(j + 1));
            }
        }
        (r.0..r.1, c.0..c.1)
    }

    /// Grid step dx (m).
    pub fn dx(&self) -> f64 {
        1.0 / (self.grid.n as f64 * self.grid.dk)
    }
}

/// The detector's sampling of the image: wavelength, pixel scale, window of `window_px`² pixels
/// centred on the sub-aperture's axis, q×q sub-samples per pixel.
#[derive(Clone, Debug)]
pub struct ImagingGeometry {
    pub wavelength_m: f64,
    pub pixel_scale_rad: f64,
    pub window_px: usize,
    pub oversample: usize,
    cy: Mat<c64>,
    cx: Mat<c64>,
}

impl ImagingGeometry {
    /// `oversample` = 0 picks q = max(2, ⌈4 p/(λ/d)⌉) (≥ 4 sub-samples per λ/d, ≤ 16).
    pub fn new(
        pupil: &SubaperturePupil,
        wavelength_m: f64,
        pixel_scale_rad: f64,
        window_px: usize,
        oversample: usize,
    ) -> Result<Self> {
        positive("wavelength_m", wavelength_m)?;
        positive("pixel_scale_rad", pixel_scale_rad)?;
        if !(2..=MAX_WINDOW_PX).contains(&window_px) {
            return Err(Error::invalid(
                "window_px",
                window_px,
                format!("the detector window must be 2 … {MAX_WINDOW_PX} pixels per side"),
            ));
        }
        let q = if oversample == 0 {
            ((4.0 * pixel_scale_rad * pupil.side_m / wavelength_m).ceil() as usize).clamp(2, MAX_OVERSAMPLE)
        } else if oversample <= MAX_OVERSAMPLE {
            oversample
        } else {
            return Err(Error::invalid(
                "oversample",
                oversample,
                format!("pixel sub-sampling must be 1 … {MAX_OVERSAMPLE} (0: automatic)"),
            ));
        };
        let k = window_px * q;
        let step = pixel_scale_rad / q as f64;
        let half = 0.5 * window_px as f64 * pixel_scale_rad;
        let alpha = |s: usize| (s as f64 + 0.5) * step - half;
        let kernel = |x: f64, a: f64| {
            let (s, c) = (-2.0 * PI * x * a / wavelength_m).sin_cos();
            c64::new(c, s)
        };
        let cy = Mat::<c64>::from_fn(k, pupil.shape.0, |s, a| kernel(pupil.ys[a], alpha(s)));
        let cx = Mat::<c64>::from_fn(pupil.shape.1, k, |b, s| kernel(pupil.xs[b], alpha(s)));
        Ok(ImagingGeometry {
            wavelength_m,
            pixel_scale_rad,
            window_px,
            oversample: q,
            cy,
            cx,
        })
    }

    /// Centre of pixel `i` along either axis (rad), from the window's centre.
    pub fn pixel_centre(&self, i: usize) -> f64 {
        (i as f64 + 0.5 - 0.5 * self.window_px as f64) * self.pixel_scale_rad
    }

    /// The window's image (fraction of the sub-aperture's photons per pixel, row-major (iy, ix))
    /// of the wavefront `screen_nm` (n×n, nm) minus the plane `remove` (nm/m), plus a tilt
    /// `tilt_rad` (rad: the image moves by it).
    pub fn image(
        &self,
        pupil: &SubaperturePupil,
        screen_nm: &[f64],
        remove: [f64; 2],
        tilt_rad: [f64; 2],
    ) -> Vec<f64> {
        self.image_of_field(pupil, &self.field(pupil, screen_nm, remove, tilt_rad))
    }

    /// The images of one screen at several tilts (the RTC calibration's): the field of the
    /// screen is formed once and each tilt multiplies it by its phase ramp e^{ik(t·x)} (a
    /// product of two unit phasors instead of one; equal to [`ImagingGeometry::image`] to
    /// rounding, ~1e-16 of each pixel).
    pub fn images_tilted(
        &self,
        pupil: &SubaperturePupil,
        screen_nm: &[f64],
        remove: [f64; 2],
        tilts_rad: &[[f64; 2]],
    ) -> Vec<Vec<f64>> {
        let u0 = self.field(pupil, screen_nm, remove, [0.0; 2]);
        let k2 = 2.0 * PI / self.wavelength_m;
        let ramp = |t: f64, v: &[f64]| -> Vec<c64> {
            v.iter()
                .map(|&p| {
                    let (s, c) = (k2 * t * p).sin_cos();
                    c64::new(c, s)
                })
                .collect()
        };
        tilts_rad
            .iter()
            .map(|t| {
                let (px, py) = (ramp(t[0], &pupil.xs), ramp(t[1], &pupil.ys));
                let u = Mat::<c64>::from_fn(u0.nrows(), u0.ncols(), |a, b| u0[(a, b)] * py[a] * px[b]);
                self.image_of_field(pupil, &u)
            })
            .collect()
    }

    /// The complex pupil field amp·e^{ikW} on the sub-aperture's box.
    pub(crate) fn field(
        &self,
        pupil: &SubaperturePupil,
        screen_nm: &[f64],
        remove: [f64; 2],
        tilt_rad: [f64; 2],
    ) -> Mat<c64> {
        let (n, (i0, j0), (mr, mc)) = (pupil.grid.n, pupil.box0, pupil.shape);
        let dx = pupil.dx();
        let k2 = 2.0 * PI / self.wavelength_m;
        // the phases of the illuminated samples, then their phasors at once (elementary.rs: the
        // standard library's sin_cos to rounding, vectorised)
        let mut phase = vec![0.0; mr * mc];
        for a in 0..mr {
            for b in 0..mc {
                if pupil.amplitude[a * mc + b] == 0.0 {
                    continue;
                }
                let (i, j) = (i0 + a, j0 + b);
                let (xa, ya) = ((j as f64 - (n / 2) as f64) * dx, (i as f64 - (n / 2) as f64) * dx);
                let w_m = 1e-9 * (screen_nm[i * n + j] - remove[0] * xa - remove[1] * ya)
                    + tilt_rad[0] * pupil.xs[b]
                    + tilt_rad[1] * pupil.ys[a];
                phase[a * mc + b] = k2 * w_m;
            }
        }
        let (mut sin, mut cos) = (vec![0.0; mr * mc], vec![0.0; mr * mc]);
        super::elementary::sin_cos_slice(&phase, &mut sin, &mut cos);
        Mat::<c64>::from_fn(mr, mc, |a, b| {
            let k = a * mc + b;
            let amp = pupil.amplitude[k];
            if amp == 0.0 {
                c64::new(0.0, 0.0)
            } else {
                c64::new(amp * cos[k], amp * sin[k])
            }
        })
    }

    /// The window's pixels of a pupil field (matrix Fourier transform, sub-pixels summed).
    pub(crate) fn image_of_field(&self, pupil: &SubaperturePupil, u: &Mat<c64>) -> Vec<f64> {
        let dx = pupil.dx();
        let e = &self.cy * u * &self.cx;
        let q = self.oversample;
        let nw = self.window_px;
        let step = self.pixel_scale_rad / q as f64;
        let norm = (step * dx / self.wavelength_m).powi(2) / pupil.energy;
        let mut img = vec![0.0; nw * nw];
        for s in 0..nw * q {
            for t in 0..nw * q {
                let v = e[(s, t)];
                img[(s / q) * nw + t / q] += (v.re * v.re + v.im * v.im) * norm;
            }
        }
        img
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shortcut of `area` (squares wholly inside or outside) against the m² count itself,
    /// on every square of a 0.3125 m grid over an ELT-like annulus (R = 19.5 m, obstruction
    /// 0.28) cut by a box, and on squares straddling each edge by a sliver: equal exactly (the
    /// count is an integer over m², the shortcut returns 0 or 1 only where the count is).
    #[test]
    fn area_shortcut_is_the_count() {
        let (r, dx) = (19.5, 0.3125);
        let ann = (r, 0.28 * r);
        let bx = [-3.1, 12.45, -19.6, 0.0];
        let unbounded = [f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY];
        let (mut partial, mut whole) = (0, 0);
        for b in [bx, unbounded] {
            for i in -70..=70 {
                for j in -70..=70 {
                    let (x, y) = (j as f64 * dx, i as f64 * dx);
                    let a = area(x, y, dx, ann, b);
                    assert_eq!(a, area_counted(x, y, dx, ann, b), "({x}, {y}) box {b:?}");
                    if a > 0.0 && a < 1.0 {
                        partial += 1;
                    } else if a == 1.0 {
                        whole += 1;
                    }
                }
            }
        }
        assert!(
            partial > 500 && whole > 10_000,
            "{partial} partial, {whole} whole squares"
        );
        // squares whose sub-samples sit at an edge to within 1e-12 m
        let hs = (0.5 - 0.5 / AREA_SUBSAMPLES as f64) * dx;
        for d in [-1e-12, 0.0, 1e-12] {
            for (x, y) in [
                (r - hs + d, 0.0),
                (0.28 * r + hs + d, 0.0),
                (bx[0] - hs + d, -5.0),
                (5.0, hs + d),
            ] {
                assert_eq!(
                    area(x, y, dx, ann, bx),
                    area_counted(x, y, dx, ann, bx),
                    "({x}, {y})"
                );
            }
        }
    }

    /// The calibration's tilted images (one field, phase ramps) against `image` with the tilt
    /// inside the phase, on a random-like screen: equal to 1e-13 of the peak pixel (rounding of
    /// a unit phasor product, ~1e-16 per pupil sample, summed over 1.2·10⁴ samples).
    #[test]
    fn tilted_images_are_the_images_of_the_tilts() {
        let g = FrequencyGrid::new(256, 1.0 / 80.0).unwrap();
        let tel = Telescope::new(39.0, 0.28).unwrap();
        let pupil = SubaperturePupil::new(&tel, 1, g).unwrap();
        let (lam, pix) = (1.65e-6, 4.0 * 4.848_136_811_095_36e-9);
        let geo = ImagingGeometry::new(&pupil, lam, pix, 6, 0).unwrap();
        let screen: Vec<f64> = (0..g.n * g.n).map(|k| 150.0 * (k as f64 * 0.731).sin()).collect();
        let remove = [0.3, -0.2];
        let delta = 0.1 * lam / pupil.side_m;
        let tilts = [
            [delta, 0.0],
            [-delta, 0.0],
            [0.0, delta],
            [0.0, -delta],
            [0.7 * delta, -2.0 * delta],
        ];
        let got = geo.images_tilted(&pupil, &screen, remove, &tilts);
        for (t, img) in tilts.iter().zip(&got) {
            let want = geo.image(&pupil, &screen, remove, *t);
            let peak = want.iter().cloned().fold(0.0, f64::max);
            for (a, b) in img.iter().zip(&want) {
                assert!((a - b).abs() < 1e-13 * peak, "tilt {t:?}: {a} vs {b}");
            }
        }
        // the tilts move the image (the check is not of four equal images)
        let diff = got[0]
            .iter()
            .zip(&got[1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff > 1e-3 * got[0].iter().cloned().fold(0.0, f64::max), "{diff}");
    }
}
