//! The exact long-exposure (infinite-screen mean) image of the simulated sub-aperture: what the
//! RTC's gain calibration on the mean image converges to, without drawing screens.
//!
//! The field of one frame is U(x) = A(x) e^{iφ(x)} on the sub-aperture's samples (image.rs),
//! φ(x) = κ[s(x) − r·x], κ = 2π/λ (nm → m), s a screen of screens.rs and r = L[s] the telescope
//! pupil's Z-tilt when the loop removes it (a linear functional, image.rs `PlaneFit::weights`;
//! r = 0 otherwise). The image is |Σ_x U(x) e^{−2πi x·α/λ}|² summed over the pixel's
//! sub-samples, so its mean over screens is
//!   ⟨I(α)⟩ = Σ_u M(u) e^{−2πi u·α/λ},   M(u) = Σ_x A(x + u) A(x) ⟨e^{i[φ(x+u) − φ(x)]}⟩,
//! u the lags of the sample grid. φ is Gaussian of zero mean, so ⟨e^{iΔ}⟩ = e^{−½ Var Δ}
//! (the long-exposure OTF; Roddier 1981, Prog. Opt. 19, §3.3; Goodman, *Statistical Optics*,
//! §8.5.1), and by the covariance algebra of Δ/κ = s(x+u) − s(x) − r·u:
//!   Var Δ = κ² [D(u) + uᵀ C_r u + 2 (g(x) − g(x+u))·u],
//! D(u) = 2(B(0) − B(u)) the screens' structure function, g(x) = Cov(s(x), r) and
//! C_r = Cov(r, r) = Σ_j c_j g(x_j)ᵀ, all from the generator's own discrete PSD
//! (`ScreenGenerator::covariance_with`: periodic, exact for the drawn screens, no stationary
//! approximation of the tilt removal). The x-dependent g term makes M a sum over sample pairs
//! (a product of tabulated per-sample exponentials per pair; M(−u) = M(u), so half the lags). A tilt δ added to the field multiplies
//! U(x+u)U*(x) by e^{2πi u·δ/λ}: the mean image at α − δ, as image.rs's phase ramp does
//! frame by frame. The normalisation is image.rs's (photon fractions of the sub-aperture).

use super::image::{ImagingGeometry, SubaperturePupil};
use super::screens::ScreenGenerator;
use faer::{c64, Mat};
use rayon::prelude::*;
use std::f64::consts::PI;

/// M(u) of the module comment on the lag grid of the sub-aperture's sample box.
#[derive(Clone, Debug)]
pub struct MeanOtf {
    /// Box rows and columns (mr, mc); lags −(mr − 1) … mr − 1 by −(mc − 1) … mc − 1.
    shape: (usize, usize),
    /// M, (2mr − 1) × (2mc − 1), row-major, lag 0 at (mr − 1, mc − 1).
    m: Vec<f64>,
    dx: f64,
}

impl MeanOtf {
    /// The mean OTF of `pupil`'s field at `wavelength_m` over the screens of `screens`, with the
    /// pupil's global Z-tilt removed from each screen when `remove_tilt` (as curves.rs does).
    pub fn new(
        pupil: &SubaperturePupil,
        screens: &ScreenGenerator,
        wavelength_m: f64,
        remove_tilt: bool,
    ) -> Self {
        let n = pupil.grid.n;
        let (n2, h) = (n * n, n / 2);
        let kappa = 2.0 * PI / wavelength_m * 1e-9;
        let k2 = kappa * kappa;
        let dx = pupil.dx();
        let mut unit = vec![0.0; n2];
        unit[h * n + h] = 1.0;
        let b = screens.covariance_with(&unit);
        // g per axis on the grid and C_r (nm²/m and (nm/m)²)
        let (g, c) = if remove_tilt {
            let w = pupil.pupil_tilt.weights(n2);
            let g = [screens.covariance_with(&w[0]), screens.covariance_with(&w[1])];
            let mut c = [[0.0; 2]; 2];
            for (p, wp) in w.iter().enumerate() {
                for (q, gq) in g.iter().enumerate() {
                    c[p][q] = wp.iter().zip(gq).map(|(a, b)| a * b).sum();
                }
            }
            (Some(g), c)
        } else {
            (None, [[0.0; 2]; 2])
        };
        let (i0, j0) = pupil.box0;
        let (mr, mc) = pupil.shape;
        let amp = &pupil.amplitude;
        // κ² g(x)·dx per box sample: h_u(x) = κ² g(x)·u = lx px(x) + ly py(x) (rad²)
        let (px, py): (Vec<f64>, Vec<f64>) = (0..mr * mc)
            .map(|k| match &g {
                Some(g) => {
                    let idx = (i0 + k / mc) * n + j0 + k % mc;
                    (k2 * g[0][idx] * dx, k2 * g[1][idx] * dx)
                }
                None => (0.0, 0.0),
            })
            .unzip();
        let b0 = b[h * n + h];
        let (lr, lc) = (2 * mr - 1, 2 * mc - 1);
        // e^{−½Var Δ} = e^{base(u)} · e^{h_u(x+u)} · e^{−h_u(x)} with base = −½κ²(D(u) + uᵀC_r u):
        // the x-dependent exponentials factor into per-sample powers, e^{l·px(x)} tabulated for
        // every column lag l (lc × samples) and e^{±ly·py(x)} per row lag, so a pair costs
        // products, not an exp
        let tx: Vec<f64> = (0..lc)
            .flat_map(|l| {
                let l = l as f64 - (mc - 1) as f64;
                px.iter().map(move |p| (l * p).exp())
            })
            .collect();
        let npx = mr * mc;
        // rows ly ≥ 0 (ly = 0: lx ≥ 0 only); the rest by M(−u) = M(u)
        let rows: Vec<Vec<f64>> = (0..mr)
            .into_par_iter()
            .map(|ly| {
                let fy = ly as f64;
                let up: Vec<f64> = (0..npx).map(|k| amp[k] * (fy * py[k]).exp()).collect();
                let down: Vec<f64> = (0..npx).map(|k| amp[k] * (-fy * py[k]).exp()).collect();
                let mut row = vec![0.0; lc];
                let lx_min = if ly == 0 { 0 } else { -(mc as i64 - 1) };
                for lx in lx_min..mc as i64 {
                    let bi = ((h + ly) % n) * n + ((h as i64 + lx).rem_euclid(n as i64) as usize);
                    let (ux, uy) = (lx as f64 * dx, ly as f64 * dx);
                    let quad = ux * ux * c[0][0] + (c[0][1] + c[1][0]) * ux * uy + uy * uy * c[1][1];
                    let base = (-0.5 * k2 * (2.0 * (b0 - b[bi]) + quad)).exp();
                    let tp = &tx[((lx + mc as i64 - 1) as usize) * npx..][..npx];
                    let tm = &tx[((mc as i64 - 1 - lx) as usize) * npx..][..npx];
                    let (b_lo, b_hi) = ((-lx).max(0) as usize, (mc as i64 - lx.max(0)) as usize);
                    let mut sum = 0.0;
                    for a in 0..mr - ly {
                        let r1 = a * mc + b_lo;
                        let r2 = ((a + ly) * mc) as i64 + b_lo as i64 + lx;
                        let r2 = r2 as usize;
                        let len = b_hi - b_lo;
                        let (d1, m1) = (&down[r1..r1 + len], &tm[r1..r1 + len]);
                        let (u2, p2) = (&up[r2..r2 + len], &tp[r2..r2 + len]);
                        for i in 0..len {
                            sum += d1[i] * m1[i] * u2[i] * p2[i];
                        }
                    }
                    row[(lx + mc as i64 - 1) as usize] = base * sum;
                }
                row
            })
            .collect();
        let mut m = vec![0.0; lr * lc];
        for (ly, row) in rows.iter().enumerate() {
            for (col, &v) in row.iter().enumerate() {
                if ly == 0 && col < mc - 1 {
                    continue;
                }
                m[(mr - 1 + ly) * lc + col] = v;
                m[(mr - 1 - ly) * lc + (lc - 1 - col)] = v;
            }
        }
        MeanOtf {
            shape: (mr, mc),
            m,
            dx,
        }
    }

    /// The mean image (photon fractions per pixel of `imaging`'s window, row-major (iy, ix)) with
    /// a tilt `tilt_rad` added to every screen: Σ_u M(u) e^{−2πi u·(α − δ)/λ} over each pixel's
    /// q×q sub-samples, normalised as image.rs's frames.
    pub fn image(&self, imaging: &ImagingGeometry, pupil: &SubaperturePupil, tilt_rad: [f64; 2]) -> Vec<f64> {
        let (mr, mc) = self.shape;
        let (lr, lc) = (2 * mr - 1, 2 * mc - 1);
        let (q, nw, lam) = (imaging.oversample, imaging.window_px, imaging.wavelength_m);
        let k = nw * q;
        let step = imaging.pixel_scale_rad / q as f64;
        let half = 0.5 * nw as f64 * imaging.pixel_scale_rad;
        let alpha = |s: usize| (s as f64 + 0.5) * step - half;
        let kernel = |lag: f64, a: f64| {
            let (s, c) = (-2.0 * PI * lag * a / lam).sin_cos();
            c64::new(c, s)
        };
        let lag = |i: usize, m: usize| (i as f64 - (m - 1) as f64) * self.dx;
        let ey = Mat::<c64>::from_fn(k, lr, |s, i| kernel(lag(i, mr), alpha(s) - tilt_rad[1]));
        let ex = Mat::<c64>::from_fn(lc, k, |j, t| kernel(lag(j, mc), alpha(t) - tilt_rad[0]));
        let mm = Mat::<c64>::from_fn(lr, lc, |i, j| c64::new(self.m[i * lc + j], 0.0));
        let e = &ey * &mm * &ex;
        let norm = (step * self.dx / lam).powi(2) / pupil.energy;
        let mut img = vec![0.0; nw * nw];
        for s in 0..k {
            for t in 0..k {
                img[(s / q) * nw + t / q] += e[(s, t)].re * norm;
            }
        }
        img
    }
}
