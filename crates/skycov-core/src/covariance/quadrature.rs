//! Radial quadrature of the covariance and the assembly of a block from its radial values.
//!
//! R_{n n' p}(s) = Σ_l w_l ∫_0^∞ f W(f) B_n(πfD_a,l) B_n'(πfD_b,l) J_p(2π f h_l s) df,
//! B_n(x) = J_{n+1}(x)/(x/2). With x = πfD: x = t³ on [0, 2] (removes the x^{-2/3} Kolmogorov
//! singularity of tilt), then 16-point Gauss–Legendre panels of width ≤ 4π/k (k the fastest
//! oscillation rate) up to a cut-off where the x^{-17/3} envelope of the integrand has fallen
//! below 1e-12 of the total. Accuracy (tests): ≤ 1e-9 relative against Noll's closed form.

use super::model::CovarianceModel;
use crate::atmosphere::LAMBDA_REF_M;
use crate::special::{bessel_j_all, gauss_legendre, BESSEL_MAX_ORDER};
use std::f64::consts::PI;

/// Gauss–Legendre points per panel on [0, 2] (in t = x^{1/3}) and beyond.
const GL_FIRST: usize = 8;
const GL_PANEL: usize = 16;
/// Panel width × fastest oscillation rate (radians of phase per panel; 16 points resolve 4π
/// to ~1e-10 of the local amplitude).
const PANEL_PHASE: f64 = 4.0 * PI;
const FIRST_PANEL_END: f64 = 2.0;
const FIRST_PANEL_SPLITS: usize = 8;

/// Quadrature grid and the layer-independent parts of the integrand.
pub(super) struct Prepared {
    pub(super) x: Vec<f64>,
    /// P[(nn * n_side_layers + l) * nq + q] = weight_q · f W(f) df/dx · B_na · B_nb (OPD m²).
    pub(super) p: Vec<f64>,
    pub(super) per_layer: bool,
}

impl CovarianceModel {
    /// OPD phase-PSD factor: W(f) (λ_ref/2π)², metres² of OPD per (cycles/m)².
    pub(super) fn psd_opd(&self, f: f64) -> f64 {
        let k = LAMBDA_REF_M / (2.0 * PI);
        crate::atmosphere::vk_constant()
            * self.r0_los.powf(-5.0 / 3.0)
            * (f * f + self.inv_l0_sq).powf(-11.0 / 6.0)
            * k
            * k
    }

    /// Build the quadrature grid for separations up to `s_max` radians.
    pub(super) fn prepare(&self, s_max: f64) -> Prepared {
        let d = self.diameter;
        let rho_over_d = self.max_range() * s_max / d;
        let foot = self.min_footprint();
        // Fastest oscillation in x: J_{n+1}(x)J_{n'+1}(x) ~ cos 2x, J_p(2xρ/D) ~ cos(2ρ/D x).
        let k_max = 2.0 + 2.0 * rho_over_d;
        // Envelope of the integrand ~ x^{-17/3} past x ≈ n; footprint shrink stretches B.
        let x_max = (90.0 + 15.0 * (self.nmax as f64 + 1.0)) / foot;
        let (gx, gw) = gauss_legendre(GL_FIRST);
        let mut x = Vec::new();
        let mut w = Vec::new();
        // [0, 2]: x = t³, uniform panels in t, refined geometrically around the outer-scale
        // knee x0 = πD/L0 when it falls inside (very large L0).
        let t_end = FIRST_PANEL_END.cbrt();
        let mut cuts: Vec<f64> = (0..=FIRST_PANEL_SPLITS)
            .map(|k| k as f64 * t_end / FIRST_PANEL_SPLITS as f64)
            .collect();
        if self.inv_l0_sq > 0.0 {
            let t0 = (PI * d * self.inv_l0_sq.sqrt()).cbrt();
            for k in -4..=4 {
                let t = t0 * 2f64.powi(k);
                if t > 0.0 && t < t_end {
                    cuts.push(t);
                }
            }
        }
        cuts.sort_by(|a, b| a.partial_cmp(b).expect("finite cuts"));
        cuts.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        for pair in cuts.windows(2) {
            let (t0, dt) = (pair[0], pair[1] - pair[0]);
            for (u, wu) in gx.iter().zip(&gw) {
                let t = t0 + 0.5 * dt * (u + 1.0);
                x.push(t * t * t);
                w.push(0.5 * dt * wu * 3.0 * t * t);
            }
        }
        let (gx, gw) = gauss_legendre(GL_PANEL);
        let width = (PANEL_PHASE / k_max).min(2.0 * PI);
        let n_panels = ((x_max - FIRST_PANEL_END) / width).ceil() as usize;
        for k in 0..n_panels {
            let a = FIRST_PANEL_END + k as f64 * width;
            for (u, wu) in gx.iter().zip(&gw) {
                x.push(a + 0.5 * width * (u + 1.0));
                w.push(0.5 * width * wu);
            }
        }
        let nq = x.len();
        let per_layer = !self.is_ngs();
        let n_side_layers = if per_layer { self.layers.len() } else { 1 };
        let mut p = vec![0.0; self.radial_pairs.len() * n_side_layers * nq];
        let mut jb = [0.0; BESSEL_MAX_ORDER + 1];
        let nb = self.nmax as usize + 1;
        // B_n for both sides at this layer: ba[n], bb[n].
        let mut ba = vec![0.0; nb];
        let mut bb = vec![0.0; nb];
        for l in 0..n_side_layers {
            let scale = |hs: f64| {
                if per_layer && hs.is_finite() {
                    1.0 - self.layers[l].0 / hs
                } else {
                    1.0
                }
            };
            let (sa, sb) = (scale(self.source_range.0), scale(self.source_range.1));
            for q in 0..nq {
                let f = x[q] / (PI * d);
                let base = w[q] * f * self.psd_opd(f) / (PI * d);
                for (xs, out) in [(x[q] * sa, &mut ba), (x[q] * sb, &mut bb)] {
                    bessel_j_all(xs, nb, &mut jb);
                    for n in 0..nb {
                        out[n] = if xs == 0.0 {
                            if n == 0 {
                                1.0
                            } else {
                                0.0
                            }
                        } else {
                            jb[n + 1] / (0.5 * xs)
                        };
                    }
                }
                for (nn, &(na, nbb)) in self.radial_pairs.iter().enumerate() {
                    p[(nn * n_side_layers + l) * nq + q] = base * ba[na as usize] * bb[nbb as usize];
                }
            }
        }
        Prepared { x, p, per_layer }
    }

    /// Radial functions R_k(s) (and dR_k/ds if `dout` is given) at separation s (radians).
    pub(super) fn radial(&self, prep: &Prepared, s: f64, out: &mut [f64], mut dout: Option<&mut [f64]>) {
        out.iter_mut().for_each(|v| *v = 0.0);
        if let Some(d) = dout.as_deref_mut() {
            d.iter_mut().for_each(|v| *v = 0.0);
        }
        let nq = prep.x.len();
        let nsl = if prep.per_layer { self.layers.len() } else { 1 };
        let order = self.pmax + 1;
        let mut jb = [0.0; BESSEL_MAX_ORDER + 1];
        let two_over_d = 2.0 / self.diameter;
        for (l, &(h, wl)) in self.layers.iter().enumerate() {
            let lp = if prep.per_layer { l } else { 0 };
            let rho = h * s;
            for q in 0..nq {
                let xq = prep.x[q];
                bessel_j_all(two_over_d * xq * rho, order, &mut jb);
                for (k, key) in self.keys.iter().enumerate() {
                    let pq = wl * prep.p[(key.nn * nsl + lp) * nq + q];
                    out[k] += pq * jb[key.p];
                    if let Some(d) = dout.as_deref_mut() {
                        // d/ds J_p(2xhs/D) = (2xh/D) J_p'(·), J_p' = (J_{p−1} − J_{p+1})/2.
                        let jp = if key.p == 0 {
                            -jb[1]
                        } else {
                            0.5 * (jb[key.p - 1] - jb[key.p + 1])
                        };
                        d[k] += pq * two_over_d * xq * h * jp;
                    }
                }
            }
        }
    }

    /// Covariance block (n_modes × n_modes, row-major: row = mode of side a) for the separation
    /// vector θ_b − θ_a = (dx, dy) radians, from radial values at s = |(dx, dy)|.
    /// `trig` holds 2·(pmax+1) values: cos(pψ) at 2p, sin(pψ) at 2p+1.
    pub(super) fn assemble(&self, radial: &[f64], dx: f64, dy: f64, trig: &mut [f64], out: &mut [f64]) {
        let s = (dx * dx + dy * dy).sqrt();
        let (c1, s1) = if s > 0.0 { (dx / s, dy / s) } else { (1.0, 0.0) };
        // cos(pψ), sin(pψ) by repeated rotation: no transcendental calls.
        trig[0] = 1.0;
        trig[1] = 0.0;
        for p in 1..=self.pmax {
            let (c, sn) = (trig[2 * p - 2], trig[2 * p - 1]);
            trig[2 * p] = c * c1 - sn * s1;
            trig[2 * p + 1] = sn * c1 + c * s1;
        }
        for (idx, o) in out.iter_mut().enumerate() {
            let mut v = 0.0;
            for t in &self.terms[self.offsets[idx]..self.offsets[idx + 1]] {
                v += t.coef * radial[t.key] * trig[2 * t.p + t.sine as usize];
            }
            *o = v;
        }
    }

    /// Radial values of layer l alone at footprint distance ρ (metres).
    pub(super) fn radial_one(&self, prep: &Prepared, l: usize, wl: f64, rho: f64, out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        let nq = prep.x.len();
        let nsl = if prep.per_layer { self.layers.len() } else { 1 };
        let lp = if prep.per_layer { l } else { 0 };
        let mut jb = [0.0; BESSEL_MAX_ORDER + 1];
        let two_over_d = 2.0 / self.diameter;
        for q in 0..nq {
            let xq = prep.x[q];
            bessel_j_all(two_over_d * xq * rho, self.pmax + 1, &mut jb);
            for (k, key) in self.keys.iter().enumerate() {
                out[k] += wl * prep.p[(key.nn * nsl + lp) * nq + q] * jb[key.p];
            }
        }
    }
}
