//! Spatio-angular covariance of Zernike coefficients between two directions, summed over
//! layers, for von Kármán turbulence; natural stars (at infinity) and laser stars at a finite
//! height (cone effect).
//!
//! Definition [Chassat 1989; Whiteley, Welsh & Roggemann 1998; docs/conventions.md]: the phase
//! seen in direction θ through layer l is φ_l(r (1 − h_l/H) + h_l θ) (r in the pupil, H the
//! source height, ∞ for a star). With M_j the pupil transform of [`crate::zernike`], the
//! coefficients a_i(α), a_j(β) have covariance
//!
//!   C_ij(α, β) = Σ_l w_l ∫ d²f W(f) M_i*(f D_a,l) M_j(f D_b,l) exp(−2πi f·Δ_l),
//!   Δ_l = h_l (θ_β − θ_α),  D_x,l = D (1 − h_l/H_x).
//!
//! The azimuthal integral is done analytically: with T_i T_j expanded in cos/sin(pφ) and
//! ∫ cos(pφ) e^{−ix cos(φ−ψ)} dφ = 2π (−i)^p J_p(x) cos(pψ) (likewise for sin),
//!
//!   C_ij = Σ_terms c_t R_{n_i n_j p_t}(|θ_β − θ_α|) · {cos|sin}(p_t ψ),
//!   R_{n n' p}(s) = Σ_l w_l ∫_0^∞ f W(f) B_n(πfD_a,l) B_n'(πfD_b,l) J_p(2π f h_l s) df,
//!
//! B_n(x) = J_{n+1}(x)/(x/2), ψ the azimuth of θ_β − θ_α. The profile enters only the radial
//! functions R of the angular separation s, so both paths share this definition: the exact
//! path evaluates R by quadrature for each separation; the tabulated path samples R and dR/ds
//! on a grid of separations once per system and interpolates (cubic Hermite).
//!
//! Quadrature (x = πfD): x = t³ on [0, 2] (removes the x^{-2/3} Kolmogorov singularity of
//! tilt), then 16-point Gauss–Legendre panels of width ≤ 4π/k (k the fastest oscillation rate) up to a
//! cut-off where the x^{-17/3} envelope of the integrand has fallen below 1e-12 of the total.
//! Accuracy (tests): ≤ 1e-9 relative against Noll's closed form.

use crate::atmosphere::{Atmosphere, Telescope, LAMBDA_REF_M};
use crate::error::{Error, Result};
use crate::special::{bessel_j_all, gauss_legendre, BESSEL_MAX_ORDER};
use crate::zernike::{Azimuth, Mode};
use rayon::prelude::*;
use std::f64::consts::PI;

/// Gauss–Legendre points per panel on [0, 2] (in t = x^{1/3}) and beyond.
const GL_FIRST: usize = 8;
const GL_PANEL: usize = 16;
/// Panel width × fastest oscillation rate (radians of phase per panel; 16 points resolve 4π
/// to ~1e-10 of the local amplitude).
const PANEL_PHASE: f64 = 4.0 * PI;
const FIRST_PANEL_END: f64 = 2.0;
const FIRST_PANEL_SPLITS: usize = 8;

#[derive(Clone, Copy, Debug)]
struct Term {
    key: usize,
    p: usize,
    sine: bool,
    coef: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Key {
    /// Index into `radial_pairs`.
    nn: usize,
    p: usize,
}

/// A prepared covariance model: modes, profile and source heights fixed; evaluates covariance
/// blocks for any separation vector (exact), or builds a [`CovarianceTable`].
#[derive(Clone, Debug)]
pub struct CovarianceModel {
    modes: Vec<Mode>,
    diameter: f64,
    /// (range along the line of sight, weight) per layer with weight > 0.
    layers: Vec<(f64, f64)>,
    /// Profile index of each kept layer, and the profile's layer count.
    layer_of: Vec<usize>,
    n_profile_layers: usize,
    /// Source ranges along the line of sight (∞ for natural stars), sides a and b.
    source_range: (f64, f64),
    r0_los: f64,
    inv_l0_sq: f64,
    /// Distinct (n_a, n_b) radial pairs.
    radial_pairs: Vec<(u32, u32)>,
    keys: Vec<Key>,
    /// Terms of all mode pairs, flat; pair i*n_modes + j owns terms[offsets[k]..offsets[k+1]].
    terms: Vec<Term>,
    offsets: Vec<usize>,
    pmax: usize,
    nmax: u32,
}

/// Quadrature grid and the layer-independent parts of the integrand.
struct Prepared {
    x: Vec<f64>,
    /// P[(nn * n_side_layers + l) * nq + q] = weight_q · f W(f) df/dx · B_na · B_nb (OPD m²).
    p: Vec<f64>,
    per_layer: bool,
}

fn pair_terms(a: &Mode, b: &Mode) -> Vec<(usize, bool, f64)> {
    let (mi, mj) = (a.m as i64, b.m as i64);
    let amp = |m: &Mode| if m.m == 0 { 1.0 } else { std::f64::consts::SQRT_2 };
    let sgn = if ((a.n - a.m + b.n - b.m) / 2) % 2 == 0 {
        1.0
    } else {
        -1.0
    };
    let norm = (((a.n + 1) * (b.n + 1)) as f64).sqrt() * sgn * amp(a) * amp(b);
    // Product-to-sum of T_i T_j: (α, is_sine, signed order q).
    let raw: [(f64, bool, i64); 2] = match (a.azimuth, b.azimuth) {
        (Azimuth::Cos, Azimuth::Cos) => [(0.5, false, mi - mj), (0.5, false, mi + mj)],
        (Azimuth::Sin, Azimuth::Sin) => [(0.5, false, mi - mj), (-0.5, false, mi + mj)],
        (Azimuth::Cos, Azimuth::Sin) => [(0.5, true, mi + mj), (-0.5, true, mi - mj)],
        (Azimuth::Sin, Azimuth::Cos) => [(0.5, true, mi + mj), (0.5, true, mi - mj)],
    };
    let mut out: Vec<(usize, bool, f64)> = Vec::new();
    for (alpha, sine, q) in raw {
        let p = q.unsigned_abs() as usize;
        if sine && p == 0 {
            continue;
        }
        let alpha = if sine && q < 0 { -alpha } else { alpha };
        // i^{m_i} (−i)^{m_j} (−i)^p = i^{m_i − m_j − p}: always real.
        let e = (mi - mj - p as i64).rem_euclid(4);
        debug_assert!(e % 2 == 0);
        let phase = if e == 0 { 1.0 } else { -1.0 };
        let coef = 2.0 * PI * norm * alpha * phase;
        if let Some(t) = out.iter_mut().find(|t| t.0 == p && t.1 == sine) {
            t.2 += coef;
        } else {
            out.push((p, sine, coef));
        }
    }
    out.retain(|t| t.2 != 0.0);
    out
}

fn check_source(name: &str, h: f64, atm: &Atmosphere) -> Result<f64> {
    let hmax = atm
        .layers()
        .iter()
        .filter(|l| l.weight > 0.0)
        .map(|l| l.height_m)
        .fold(0.0, f64::max);
    if h.is_nan() || h <= hmax {
        return Err(Error::invalid(
            name,
            h,
            format!(
                "source height must exceed the highest turbulent layer ({hmax} m); use inf for natural stars"
            ),
        ));
    }
    Ok(h * atm.airmass())
}

impl CovarianceModel {
    /// Prepare the covariance of `modes` (Noll indices) between sources at heights
    /// `source_height_a_m` and `source_height_b_m` above the telescope (∞ for stars).
    pub fn new(
        atm: &Atmosphere,
        tel: &Telescope,
        modes: &[u32],
        source_height_a_m: f64,
        source_height_b_m: f64,
    ) -> Result<Self> {
        if modes.is_empty() {
            return Err(Error::invalid("modes", "[]", "at least one Noll index is needed"));
        }
        let modes: Vec<Mode> = modes.iter().map(|&j| Mode::from_noll(j)).collect::<Result<_>>()?;
        if !atm.l0_m().is_finite() && modes.iter().any(|m| m.j == 1) {
            return Err(Error::invalid(
                "modes",
                1,
                "piston (j = 1) has infinite variance for L0 = inf; give a finite L0_m or drop j = 1",
            ));
        }
        let ha = check_source("source_height_m", source_height_a_m, atm)?;
        let hb = check_source("source_height_b_m", source_height_b_m, atm)?;
        let layer_of: Vec<usize> = (0..atm.layers().len())
            .filter(|&l| atm.layers()[l].weight > 0.0)
            .collect();
        let layers: Vec<(f64, f64)> = layer_of
            .iter()
            .map(|&l| (atm.range_m(l), atm.layers()[l].weight))
            .collect();
        let mut radial_pairs: Vec<(u32, u32)> = Vec::new();
        let mut keys: Vec<Key> = Vec::new();
        let mut terms = Vec::new();
        let mut offsets = vec![0];
        let mut pmax = 0;
        for a in &modes {
            for b in &modes {
                let nn = match radial_pairs.iter().position(|&p| p == (a.n, b.n)) {
                    Some(i) => i,
                    None => {
                        radial_pairs.push((a.n, b.n));
                        radial_pairs.len() - 1
                    }
                };
                for (p, sine, coef) in pair_terms(a, b) {
                    let key = Key { nn, p };
                    let k = match keys.iter().position(|&x| x == key) {
                        Some(i) => i,
                        None => {
                            keys.push(key);
                            keys.len() - 1
                        }
                    };
                    pmax = pmax.max(p);
                    terms.push(Term {
                        key: k,
                        p,
                        sine,
                        coef,
                    });
                }
                offsets.push(terms.len());
            }
        }
        let nmax = modes.iter().map(|m| m.n).max().unwrap_or(0);
        debug_assert!(pmax < BESSEL_MAX_ORDER && (nmax as usize) < BESSEL_MAX_ORDER);
        Ok(CovarianceModel {
            modes,
            diameter: tel.diameter_m,
            layers,
            layer_of,
            n_profile_layers: atm.layers().len(),
            source_range: (ha, hb),
            r0_los: atm.r0_los_m(),
            inv_l0_sq: if atm.l0_m().is_finite() {
                1.0 / atm.l0_m().powi(2)
            } else {
                0.0
            },
            radial_pairs,
            keys,
            terms,
            offsets,
            pmax,
            nmax,
        })
    }

    pub fn modes(&self) -> &[Mode] {
        &self.modes
    }
    pub fn n_modes(&self) -> usize {
        self.modes.len()
    }
    /// Scratch length needed by [`CovarianceTable::block`]: radial values, then cos/sin(pψ).
    pub fn scratch_len(&self) -> usize {
        self.keys.len() + 2 * (self.pmax + 1)
    }
    fn is_ngs(&self) -> bool {
        self.source_range.0.is_infinite() && self.source_range.1.is_infinite()
    }
    fn max_range(&self) -> f64 {
        self.layers.iter().map(|l| l.0).fold(0.0, f64::max)
    }
    /// Smallest footprint scale (1 − h/H) over layers and both sides.
    fn min_footprint(&self) -> f64 {
        let mut s: f64 = 1.0;
        for &(h, _) in &self.layers {
            for hs in [self.source_range.0, self.source_range.1] {
                if hs.is_finite() {
                    s = s.min(1.0 - h / hs);
                }
            }
        }
        s
    }

    /// OPD phase-PSD factor: W(f) (λ_ref/2π)², metres² of OPD per (cycles/m)².
    fn psd_opd(&self, f: f64) -> f64 {
        let k = LAMBDA_REF_M / (2.0 * PI);
        crate::atmosphere::vk_constant()
            * self.r0_los.powf(-5.0 / 3.0)
            * (f * f + self.inv_l0_sq).powf(-11.0 / 6.0)
            * k
            * k
    }

    /// Build the quadrature grid for separations up to `s_max` radians.
    fn prepare(&self, s_max: f64) -> Prepared {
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
    fn radial(&self, prep: &Prepared, s: f64, out: &mut [f64], mut dout: Option<&mut [f64]>) {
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
    fn assemble(&self, radial: &[f64], dx: f64, dy: f64, trig: &mut [f64], out: &mut [f64]) {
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

    /// Exact covariance block for one separation vector (radians).
    pub fn block_exact(&self, dx: f64, dy: f64, out: &mut [f64]) -> Result<()> {
        check_direction("separation", dx, dy)?;
        let s = (dx * dx + dy * dy).sqrt();
        let prep = self.prepare(s);
        let mut r = vec![0.0; self.scratch_len()];
        let (radial, trig) = r.split_at_mut(self.keys.len());
        self.radial(&prep, s, radial, None);
        self.assemble(radial, dx, dy, trig, out);
        Ok(())
    }

    /// Exact covariance block when every layer has its own footprint displacement (metres,
    /// side b relative to side a): `displacements[l]` for the l-th layer of the profile (layers
    /// of zero weight included). With d_l = h_l (θ_b − θ_a) it is [`CovarianceModel::block_exact`];
    /// temporal prediction under frozen flow adds v_l Δt [seed §4.2; Correia et al. 2015]:
    /// E{a(θ_a, t + Δt) a(θ_b, t)} uses d_l = h_l (θ_b − θ_a) + v_l Δt. Natural stars only.
    pub fn block_exact_displaced(&self, displacements: &[(f64, f64)], out: &mut [f64]) -> Result<()> {
        self.check_per_layer("displacements", "(dx, dy) in metres", displacements)?;
        let rho_max = displacements.iter().map(|d| d.0.hypot(d.1)).fold(0.0, f64::max);
        let hmax = self.max_range().max(1e-9);
        let prep = self.prepare(rho_max / hmax);
        let nm = self.n_modes();
        let mut r = vec![0.0; self.scratch_len()];
        let mut blk = vec![0.0; nm * nm];
        out.iter_mut().for_each(|v| *v = 0.0);
        for (l, &(_, wl)) in self.layers.iter().enumerate() {
            let d = displacements[self.layer_of[l]];
            let (radial, trig) = r.split_at_mut(self.keys.len());
            self.radial_one(&prep, l, wl, d.0.hypot(d.1), radial);
            self.assemble(radial, d.0, d.1, trig, &mut blk);
            for (o, b) in out.iter_mut().zip(&blk) {
                *o += b;
            }
        }
        Ok(())
    }

    /// Per-layer vectors (displacements, winds) of a frozen-flow evaluation: natural stars
    /// only, one finite pair per profile layer.
    fn check_per_layer(&self, name: &str, what: &str, v: &[(f64, f64)]) -> Result<()> {
        if !self.is_ngs() {
            return Err(Error::invalid(
                "source_height_m",
                "finite",
                "per-layer frozen-flow displacements (temporal prediction) are for natural stars",
            ));
        }
        if v.len() != self.n_profile_layers {
            return Err(Error::invalid(
                name,
                format!("{} values", v.len()),
                format!("one {what} per profile layer ({})", self.n_profile_layers),
            ));
        }
        for (i, d) in v.iter().enumerate() {
            check_direction(&format!("{name}[{i}]"), d.0, d.1)?;
        }
        Ok(())
    }

    /// Radial values of layer l alone at footprint distance ρ (metres).
    fn radial_one(&self, prep: &Prepared, l: usize, wl: f64, rho: f64, out: &mut [f64]) {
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

    /// Exact covariance matrix between direction sets (radians), direction-major,
    /// mode-minor: shape (n_a·n_modes) × (n_b·n_modes), row-major.
    pub fn matrix_exact(&self, dirs_a: &[(f64, f64)], dirs_b: &[(f64, f64)]) -> Result<Vec<f64>> {
        check_directions("directions_a", dirs_a)?;
        check_directions("directions_b", dirs_b)?;
        let mut s_max: f64 = 0.0;
        for a in dirs_a {
            for b in dirs_b {
                s_max = s_max.max((b.0 - a.0).hypot(b.1 - a.1));
            }
        }
        let prep = self.prepare(s_max);
        let nm = self.n_modes();
        let pairs: Vec<(usize, usize)> = (0..dirs_a.len())
            .flat_map(|i| (0..dirs_b.len()).map(move |j| (i, j)))
            .collect();
        let blocks: Vec<Vec<f64>> = pairs
            .par_iter()
            .map(|&(i, j)| {
                let (dx, dy) = (dirs_b[j].0 - dirs_a[i].0, dirs_b[j].1 - dirs_a[i].1);
                let mut r = vec![0.0; self.scratch_len()];
                let (radial, trig) = r.split_at_mut(self.keys.len());
                self.radial(&prep, dx.hypot(dy), radial, None);
                let mut blk = vec![0.0; nm * nm];
                self.assemble(radial, dx, dy, trig, &mut blk);
                blk
            })
            .collect();
        Ok(scatter_blocks(&pairs, &blocks, nm, dirs_b.len(), dirs_a.len()))
    }

    /// Tabulate the radial functions for separations in [0, max_separation] radians.
    /// `n_nodes` defaults to a spacing of 1/40 of D/h_max (cubic Hermite error ≲ 1e-6 of the
    /// variance, see docs/validation.md).
    pub fn table(&self, max_separation: f64, n_nodes: Option<usize>) -> Result<CovarianceTable> {
        if !(max_separation.is_finite() && max_separation > 0.0) {
            return Err(Error::invalid(
                "max_separation_arcsec",
                max_separation * crate::atmosphere::RAD_TO_ARCSEC,
                "must be a finite angle > 0",
            ));
        }
        let n_nodes = match n_nodes {
            Some(n) if n >= 2 => n,
            Some(n) => return Err(Error::invalid("n_nodes", n, "at least 2 table nodes")),
            None => {
                let hmax = self.max_range().max(1.0);
                let spacing = self.diameter / hmax / 40.0;
                ((max_separation / spacing).ceil() as usize + 1).max(33)
            }
        };
        let ds = max_separation / (n_nodes - 1) as f64;
        let prep = self.prepare(max_separation);
        let nk = self.keys.len();
        let rows: Vec<(Vec<f64>, Vec<f64>)> = (0..n_nodes)
            .into_par_iter()
            .map(|i| {
                let mut v = vec![0.0; nk];
                let mut d = vec![0.0; nk];
                self.radial(&prep, i as f64 * ds, &mut v, Some(&mut d));
                (v, d)
            })
            .collect();
        let mut values = Vec::with_capacity(n_nodes * nk);
        let mut slopes = Vec::with_capacity(n_nodes * nk);
        for (v, d) in rows {
            values.extend(v);
            slopes.extend(d.into_iter().map(|x| x * ds));
        }
        Ok(CovarianceTable {
            model: self.clone(),
            ds,
            n_nodes,
            values,
            slopes,
        })
    }
}

impl CovarianceModel {
    /// [`PredictedCrossTable`] of this (natural-star) model for the per-profile-layer wind
    /// vectors `wind_mps` (vx, vy: where each layer moves to), horizons Δt in
    /// [`dt_min_s`, `dt_max_s`], offsets θ_star − θ_science up to `max_separation` radians per
    /// axis. `step` (radians) defaults to 1/240 of D/h_max; horizons are spaced so that the
    /// fastest layer moves ≤ D/60 between nodes (error ≲ 2e-5 of the tilt variance, tested).
    pub fn predicted_cross_table(
        &self,
        wind_mps: &[(f64, f64)],
        dt_min_s: f64,
        dt_max_s: f64,
        max_separation: f64,
        step: Option<f64>,
    ) -> Result<PredictedCrossTable> {
        self.check_per_layer("wind", "(vx, vy) in m/s", wind_mps)?;
        if !(dt_min_s.is_finite() && dt_max_s.is_finite() && dt_max_s >= dt_min_s) {
            return Err(Error::invalid(
                "horizon_s",
                format!("[{dt_min_s}, {dt_max_s}]"),
                "a finite range of horizons (s), min ≤ max",
            ));
        }
        if !(max_separation.is_finite() && max_separation > 0.0) {
            return Err(Error::invalid(
                "max_separation_arcsec",
                max_separation * crate::atmosphere::RAD_TO_ARCSEC,
                "must be a finite angle > 0",
            ));
        }
        let hmax = self.max_range().max(1.0);
        let step = match step {
            Some(st) if st.is_finite() && st > 0.0 => st,
            Some(st) => return Err(Error::invalid("step", st, "a grid step > 0 rad")),
            // ≤ 641 nodes per side keeps a tip/tilt grid under 14 MB
            None => (self.diameter / hmax / 240.0).max(2.0 * max_separation / 640.0),
        };
        let half = (max_separation / step).ceil() as usize;
        let n = 2 * half + 1;
        let half_width = half as f64 * step;
        let vmax = wind_mps.iter().map(|v| v.0.hypot(v.1)).fold(0.0, f64::max);
        let n_dt = ((vmax * (dt_max_s - dt_min_s) / (self.diameter / 60.0)).ceil() as usize + 1).max(4);
        let ddt = (dt_max_s - dt_min_s) / (n_dt - 1) as f64;
        // Natural stars see no cone effect: layer l's radial functions are w_l U(ρ) with one
        // universal U of the footprint distance ρ (metres). Tabulate U once (a one-layer model
        // at unit range, so its "angle" is ρ) and sum the layers' displaced blocks.
        let mut unit = self.clone();
        unit.layers = vec![(1.0, 1.0)];
        unit.layer_of = vec![0];
        unit.n_profile_layers = 1;
        let dt_abs = dt_min_s.abs().max(dt_max_s.abs());
        let rho_max = hmax * half_width * std::f64::consts::SQRT_2 + vmax * dt_abs;
        let utab = unit.table(rho_max.max(1e-3) * 1.001, None)?;
        let nm = self.n_modes();
        let layers: Vec<(f64, f64, (f64, f64))> = self
            .layers
            .iter()
            .zip(&self.layer_of)
            .map(|(&(h, w), &l)| (h, w, wind_mps[l]))
            .collect();
        // layout: per grid point, its horizons contiguous (a look-up reads 4 short runs)
        let rows: Vec<Vec<f64>> = (0..n)
            .into_par_iter()
            .map(|iy| {
                let ty = iy as f64 * step - half_width;
                let mut scratch = vec![0.0; unit.scratch_len()];
                let mut blk = vec![0.0; nm * nm];
                let mut row = vec![0.0; n * n_dt * 2 * nm];
                for ix in 0..n {
                    let tx = ix as f64 * step - half_width;
                    for it in 0..n_dt {
                        let dt = dt_min_s + it as f64 * ddt;
                        let o = (ix * n_dt + it) * 2 * nm;
                        let cell = &mut row[o..o + 2 * nm];
                        for &(h, w, (vx, vy)) in &layers {
                            utab.block(h * tx + vx * dt, h * ty + vy * dt, &mut blk, &mut scratch)
                                .expect("within the unit table by construction");
                            for (c, b) in cell.iter_mut().zip(&blk[..2 * nm]) {
                                *c += w * b;
                            }
                        }
                    }
                }
                row
            })
            .collect();
        Ok(PredictedCrossTable {
            n_modes: nm,
            half_width,
            step,
            n,
            dt_min_s,
            ddt,
            n_dt,
            values: rows.concat().into_iter().map(|v| v as f32).collect(),
        })
    }
}

/// Covariance between the science tip/tilt Δt ahead and a natural star's modes now,
/// E{a_{2,3}(θ_sci, t + Δt) a(θ_star, t)ᵀ}, as a function of the offset θ_star − θ_sci and of
/// Δt, under frozen flow: layer l's footprint displacement is h_l (θ_star − θ_sci) + v_l Δt
/// [seed §4.2, "adjusting the angles over which the correlations are computed"; Correia et
/// al. 2015]. The wind vectors break the isotropy, so the table is a 2-D grid in the offset
/// (bilinear) on a few horizons (cubic); the values are the exact per-layer sum
/// ([`CovarianceModel::block_exact_displaced`]) through the cubic-Hermite radial table.
#[derive(Clone, Debug)]
pub struct PredictedCrossTable {
    n_modes: usize,
    half_width: f64,
    step: f64,
    n: usize,
    dt_min_s: f64,
    ddt: f64,
    n_dt: usize,
    /// values[((iy · n + ix) · n_dt + it) · 2 n_modes + r · n_modes + c], r ∈ {tip, tilt} of
    /// the science; single precision (1e-7, far below the interpolation's 2e-5) halves the
    /// memory the kernel's random look-ups walk through
    values: Vec<f32>,
}

impl PredictedCrossTable {
    pub fn n_modes(&self) -> usize {
        self.n_modes
    }
    /// Range of horizons Δt covered (s).
    pub fn horizon_range_s(&self) -> (f64, f64) {
        (self.dt_min_s, self.dt_min_s + self.ddt * (self.n_dt - 1) as f64)
    }
    /// Values per offset: n_horizons × 2 n_modes (the length of a [`PredictedCrossTable::column`]).
    pub fn column_len(&self) -> usize {
        self.n_dt * 2 * self.n_modes
    }

    /// Block (2 × n_modes, row-major) for the offset θ_star − θ_sci = (dx, dy) radians and the
    /// horizon `dt_s`.
    pub fn block(&self, dx: f64, dy: f64, dt_s: f64, out: &mut [f64]) -> Result<()> {
        let nm = self.n_modes;
        let mut col = vec![0.0; self.column_len()];
        self.column(dx, dy, &mut col)?;
        let (a, b) = out[..2 * nm].split_at_mut(nm);
        self.row_from_column(&col, dt_s, 0, a)?;
        self.row_from_column(&col, dt_s, 1, b)
    }

    /// Every horizon's block at the offset (dx, dy) radians (bilinear in the offset), into
    /// `out` ([`PredictedCrossTable::column_len`] values). The kernel reads it once per star
    /// and asterism (4 contiguous runs of the table) and interpolates the horizons per frame
    /// rate from it ([`PredictedCrossTable::row_from_column`]).
    pub fn column(&self, dx: f64, dy: f64, out: &mut [f64]) -> Result<()> {
        if !(dx.is_finite() && dy.is_finite()) {
            return Err(Error::invalid(
                "separation",
                format!("({dx}, {dy})"),
                "directions must be finite",
            ));
        }
        let lim = self.half_width * (1.0 + 1e-12);
        if dx.abs() > lim || dy.abs() > lim {
            return Err(Error::invalid(
                "separation_arcsec",
                format!(
                    "({:.3}, {:.3})",
                    dx * crate::atmosphere::RAD_TO_ARCSEC,
                    dy * crate::atmosphere::RAD_TO_ARCSEC
                ),
                format!(
                    "the prediction table covers offsets up to {} arcsec per axis",
                    self.half_width * crate::atmosphere::RAD_TO_ARCSEC
                ),
            ));
        }
        let len = self.column_len();
        let n = self.n;
        let ux = ((dx + self.half_width) / self.step).clamp(0.0, (n - 1) as f64);
        let uy = ((dy + self.half_width) / self.step).clamp(0.0, (n - 1) as f64);
        let ix = (ux as usize).min(n - 2);
        let iy = (uy as usize).min(n - 2);
        let (tx, ty) = (ux - ix as f64, uy - iy as f64);
        out[..len].iter_mut().for_each(|v| *v = 0.0);
        for (j, wy) in [(iy, 1.0 - ty), (iy + 1, ty)] {
            for (i, wx) in [(ix, 1.0 - tx), (ix + 1, tx)] {
                let base = (j * n + i) * len;
                let c = wx * wy;
                for (o, &x) in out[..len].iter_mut().zip(&self.values[base..base + len]) {
                    *o += c * f64::from(x);
                }
            }
        }
        Ok(())
    }

    /// Row `r` (0: science tip, 1: tilt; n_modes values) at horizon `dt_s` from a
    /// [`PredictedCrossTable::column`]: cubic Lagrange through the four horizons around it
    /// (fourth-order error).
    #[inline]
    pub fn row_from_column(&self, col: &[f64], dt_s: f64, r: usize, out: &mut [f64]) -> Result<()> {
        let (lo, hi) = self.horizon_range_s();
        let tol = 1e-9 * (hi - lo).abs().max(1e-9);
        if !(dt_s >= lo - tol && dt_s <= hi + tol) {
            return Err(Error::invalid(
                "horizon_s",
                dt_s,
                format!("the prediction table covers horizons in [{lo}, {hi}] s"),
            ));
        }
        let nm = self.n_modes;
        let m = 2 * nm;
        let nt = self.n_dt;
        let ut = if self.ddt > 0.0 {
            ((dt_s - self.dt_min_s) / self.ddt).clamp(0.0, (nt - 1) as f64)
        } else {
            0.0
        };
        // cubic Lagrange through the four horizons around Δt (fourth-order error)
        let it = (ut.floor() as usize).saturating_sub(1).min(nt - 4);
        let u = ut - it as f64;
        let wt = [
            -(u - 1.0) * (u - 2.0) * (u - 3.0) / 6.0,
            u * (u - 2.0) * (u - 3.0) / 2.0,
            -u * (u - 1.0) * (u - 3.0) / 2.0,
            u * (u - 1.0) * (u - 2.0) / 6.0,
        ];
        for (k, o) in out[..nm].iter_mut().enumerate() {
            *o = (0..4).map(|q| wt[q] * col[(it + q) * m + r * nm + k]).sum();
        }
        Ok(())
    }
}

fn check_direction(name: &str, x: f64, y: f64) -> Result<()> {
    if !(x.is_finite() && y.is_finite()) {
        return Err(Error::invalid(
            name,
            format!("({x}, {y})"),
            "directions must be finite",
        ));
    }
    Ok(())
}

fn check_directions(name: &str, dirs: &[(f64, f64)]) -> Result<()> {
    if dirs.is_empty() {
        return Err(Error::invalid(name, "[]", "at least one direction is needed"));
    }
    for (i, &(x, y)) in dirs.iter().enumerate() {
        check_direction(&format!("{name}[{i}]"), x, y)?;
    }
    Ok(())
}

fn scatter_blocks(
    pairs: &[(usize, usize)],
    blocks: &[Vec<f64>],
    nm: usize,
    nb: usize,
    na: usize,
) -> Vec<f64> {
    let ncol = nb * nm;
    let mut out = vec![0.0; na * nm * ncol];
    for (&(i, j), blk) in pairs.iter().zip(blocks) {
        for r in 0..nm {
            for c in 0..nm {
                out[(i * nm + r) * ncol + j * nm + c] = blk[r * nm + c];
            }
        }
    }
    out
}

/// Radial functions sampled on a uniform grid of separations, with derivatives, for cubic
/// Hermite interpolation. A look-up costs a few multiply-adds per radial function.
#[derive(Clone, Debug)]
pub struct CovarianceTable {
    model: CovarianceModel,
    ds: f64,
    n_nodes: usize,
    /// values[node * n_keys + k]
    values: Vec<f64>,
    /// slopes scaled by ds: slopes[node * n_keys + k] = ds · dR_k/ds
    slopes: Vec<f64>,
}

impl CovarianceTable {
    pub fn model(&self) -> &CovarianceModel {
        &self.model
    }
    pub fn max_separation(&self) -> f64 {
        self.ds * (self.n_nodes - 1) as f64
    }
    pub fn n_nodes(&self) -> usize {
        self.n_nodes
    }

    fn interpolate(&self, s: f64, out: &mut [f64]) {
        let nk = self.model.keys.len();
        let u = s / self.ds;
        let i = (u.floor() as usize).min(self.n_nodes - 2);
        let t = u - i as f64;
        let t2 = t * t;
        let t3 = t2 * t;
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + t;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = t3 - t2;
        let (v0, v1) = (
            &self.values[i * nk..(i + 1) * nk],
            &self.values[(i + 1) * nk..(i + 2) * nk],
        );
        let (d0, d1) = (
            &self.slopes[i * nk..(i + 1) * nk],
            &self.slopes[(i + 1) * nk..(i + 2) * nk],
        );
        for k in 0..nk {
            out[k] = h00 * v0[k] + h10 * d0[k] + h01 * v1[k] + h11 * d1[k];
        }
    }

    /// Covariance block for the separation vector θ_b − θ_a = (dx, dy) radians.
    /// `scratch` must hold at least `model().scratch_len()` values.
    #[inline]
    pub fn block(&self, dx: f64, dy: f64, out: &mut [f64], scratch: &mut [f64]) -> Result<()> {
        let s = (dx * dx + dy * dy).sqrt();
        if !s.is_finite() {
            return Err(Error::invalid(
                "separation",
                format!("({dx}, {dy})"),
                "directions must be finite",
            ));
        }
        if s > self.max_separation() * (1.0 + 1e-12) {
            return Err(Error::invalid(
                "separation_arcsec",
                s * crate::atmosphere::RAD_TO_ARCSEC,
                format!(
                    "the table covers separations up to {} arcsec; build it with a larger max_separation_arcsec",
                    self.max_separation() * crate::atmosphere::RAD_TO_ARCSEC
                ),
            ));
        }
        let (radial, trig) = scratch.split_at_mut(self.model.keys.len());
        self.interpolate(s, radial);
        self.model.assemble(radial, dx, dy, trig, out);
        Ok(())
    }

    /// Matrix between direction sets (radians), same layout as [`CovarianceModel::matrix_exact`].
    pub fn matrix(&self, dirs_a: &[(f64, f64)], dirs_b: &[(f64, f64)]) -> Result<Vec<f64>> {
        check_directions("directions_a", dirs_a)?;
        check_directions("directions_b", dirs_b)?;
        let nm = self.model.n_modes();
        let mut scratch = vec![0.0; self.model.scratch_len()];
        let pairs: Vec<(usize, usize)> = (0..dirs_a.len())
            .flat_map(|i| (0..dirs_b.len()).map(move |j| (i, j)))
            .collect();
        let mut blocks = Vec::with_capacity(pairs.len());
        for &(i, j) in &pairs {
            let mut blk = vec![0.0; nm * nm];
            self.block(
                dirs_b[j].0 - dirs_a[i].0,
                dirs_b[j].1 - dirs_a[i].1,
                &mut blk,
                &mut scratch,
            )?;
            blocks.push(blk);
        }
        Ok(scatter_blocks(&pairs, &blocks, nm, dirs_b.len(), dirs_a.len()))
    }

    /// Blocks for many separation vectors at once (parallel): out[k·nm² ..] for pair k.
    pub fn blocks(&self, dx: &[f64], dy: &[f64], out: &mut [f64]) -> Result<()> {
        let nm = self.model.n_modes();
        let nk = self.model.scratch_len();
        if dx.len() != dy.len() {
            return Err(Error::invalid(
                "dy",
                format!("{} values", dy.len()),
                format!("must match dx ({})", dx.len()),
            ));
        }
        debug_assert_eq!(out.len(), dx.len() * nm * nm);
        out.par_chunks_mut(nm * nm * 256)
            .enumerate()
            .try_for_each(|(c, chunk)| {
                let mut scratch = vec![0.0; nk];
                for (k, blk) in chunk.chunks_mut(nm * nm).enumerate() {
                    let i = c * 256 + k;
                    self.block(dx[i], dy[i], blk, &mut scratch)?;
                }
                Ok(())
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displaced_block_with_angular_offsets_is_the_plain_block() {
        // d_l = h_l θ for every layer reproduces block_exact(θ) (same quadrature; 1e-12)
        let atm = Atmosphere::new(
            &[0.0, 5000.0, 12000.0],
            &[0.5, 0.3, 0.2],
            &[5.0, 10.0, 20.0],
            &[0.0, 30.0, 90.0],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        let tel = Telescope::elt();
        let m = CovarianceModel::new(&atm, &tel, &[2, 3, 7], f64::INFINITY, f64::INFINITY).unwrap();
        let th = (20e-5, -7e-5);
        let mut a = vec![0.0; 9];
        let mut b = vec![0.0; 9];
        m.block_exact(th.0, th.1, &mut a).unwrap();
        let d: Vec<(f64, f64)> = (0..3)
            .map(|l| (atm.range_m(l) * th.0, atm.range_m(l) * th.1))
            .collect();
        m.block_exact_displaced(&d, &mut b).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-12 * a[0].abs(), "{x} vs {y}");
        }
    }
    #[test]
    fn predicted_cross_table_matches_exact_displaced_blocks() {
        // Independent truth: block_exact_displaced (per-layer Bessel quadrature at the exact
        // displacements h_l θ + v_l Δt). The table adds a cubic-Hermite radial table and a
        // bilinear grid in θ; at the default step the error must stay below 2e-5 of the tip
        // variance (the bilinear bound (step/scale)²/8 with scale ≈ D/h_max).
        let atm = Atmosphere::new(
            &[0.0, 4000.0, 14000.0],
            &[0.6, 0.25, 0.15],
            &[8.0, 15.0, 30.0],
            &[10.0, 120.0, 250.0],
            0.15,
            25.0,
            30.0,
        )
        .unwrap();
        let tel = Telescope::elt();
        let m = CovarianceModel::new(&atm, &tel, &[2, 3, 4], f64::INFINITY, f64::INFINITY).unwrap();
        let wind: Vec<(f64, f64)> = atm
            .layers()
            .iter()
            .map(|l| {
                (
                    l.wind_speed_mps * l.wind_dir_rad.cos(),
                    l.wind_speed_mps * l.wind_dir_rad.sin(),
                )
            })
            .collect();
        let as_rad = 1.0 / crate::atmosphere::RAD_TO_ARCSEC;
        let t = m
            .predicted_cross_table(&wind, -0.01, 0.05, 120.0 * as_rad, None)
            .unwrap();
        let mut var = vec![0.0; 9];
        m.block_exact(0.0, 0.0, &mut var).unwrap();
        let mut exact = vec![0.0; 9];
        let mut got = vec![0.0; 6];
        let cases = [
            (0.0, 0.0, 0.0),
            (33.3, -71.7, 0.004),
            (-118.9, 5.1, 0.0317),
            (60.0, 60.0, -0.0093),
            (-0.37, 0.81, 0.05),
        ];
        for &(x, y, dt) in &cases {
            let (dx, dy) = (x * as_rad, y * as_rad);
            let d: Vec<(f64, f64)> = (0..3)
                .map(|l| {
                    (
                        atm.range_m(l) * dx + wind[l].0 * dt,
                        atm.range_m(l) * dy + wind[l].1 * dt,
                    )
                })
                .collect();
            m.block_exact_displaced(&d, &mut exact).unwrap();
            t.block(dx, dy, dt, &mut got).unwrap();
            for k in 0..6 {
                let err = (got[k] - exact[k]).abs() / var[0];
                assert!(
                    err < 2e-5,
                    "offset ({x}, {y})″ Δt {dt} s entry {k}: {} vs {} ({err:e})",
                    got[k],
                    exact[k]
                );
            }
        }
        // on a grid node (zero offset) only the horizon interpolation remains: the budget's
        // tomography is a small difference of such values (a bright star on axis must give
        // ~0), so it is held to 2e-6 of the variance over ±0.2 s (observed 7.5e-7; quadratic
        // interpolation at D/40 gave 1.7e-5, at D/20 1.1e-4)
        let wide = m
            .predicted_cross_table(&wind, -0.2, 0.2, 60.0 * as_rad, None)
            .unwrap();
        let mut worst: f64 = 0.0;
        for i in 0..40 {
            let dt = -0.2 + 0.4 * (i as f64 + 0.37) / 40.0;
            let d: Vec<(f64, f64)> = (0..3).map(|l| (wind[l].0 * dt, wind[l].1 * dt)).collect();
            m.block_exact_displaced(&d, &mut exact).unwrap();
            wide.block(0.0, 0.0, dt, &mut got).unwrap();
            for k in 0..6 {
                worst = worst.max((got[k] - exact[k]).abs() / var[0]);
            }
        }
        assert!(worst < 2e-6, "on axis over ±0.2 s: {worst:e}");
        // outside the grid or the horizons: an error, never an extrapolation
        assert!(t.block(121.0 * as_rad, 0.0, 0.0, &mut got).is_err());
        assert!(t.block(0.0, 0.0, 0.06, &mut got).is_err());
    }

    use crate::special::gamma;

    fn one_layer(h: f64, l0: f64) -> Atmosphere {
        Atmosphere::new(&[h], &[1.0], &[10.0], &[0.0], 0.15, l0, 0.0).unwrap()
    }

    /// Noll (1976) / Wang & Markey (1978) closed form, Kolmogorov, same direction, written with
    /// the Weber–Schafheitlin integral ∫ x^{-14/3} J_{n+1} J_{n'+1} dx (DLMF 10.22.57); rad² of
    /// phase at 500 nm for D/r0 = `d_over_r0`.
    fn noll_closed_form(a: &Mode, b: &Mode, d_over_r0: f64) -> f64 {
        if a.m != b.m || (a.m != 0 && a.azimuth != b.azimuth) {
            return 0.0;
        }
        let (mu, nu, lam) = (a.n as f64 + 1.0, b.n as f64 + 1.0, 14.0 / 3.0);
        let ws = gamma(lam) * gamma((mu + nu - lam + 1.0) / 2.0)
            / (2f64.powf(lam)
                * gamma((-mu + nu + lam + 1.0) / 2.0)
                * gamma((mu + nu + lam + 1.0) / 2.0)
                * gamma((mu - nu + lam + 1.0) / 2.0));
        let sign = if ((a.n + b.n - 2 * a.m) / 2) % 2 == 0 {
            1.0
        } else {
            -1.0
        };
        // C = 2π c (D/r0)^{5/3} · 4 π^{5/3} √((n+1)(n'+1)) (−1)^{…} WS
        2.0 * PI
            * crate::atmosphere::vk_constant()
            * d_over_r0.powf(5.0 / 3.0)
            * 4.0
            * PI.powf(5.0 / 3.0)
            * (((a.n + 1) * (b.n + 1)) as f64).sqrt()
            * sign
            * ws
    }

    #[test]
    fn kolmogorov_same_direction_matches_noll_closed_form() {
        let atm = one_layer(0.0, f64::INFINITY);
        let tel = Telescope::new(8.0, 0.0).unwrap();
        let modes: Vec<u32> = (2..=21).collect();
        let model = CovarianceModel::new(&atm, &tel, &modes, f64::INFINITY, f64::INFINITY).unwrap();
        let nm = modes.len();
        let mut blk = vec![0.0; nm * nm];
        model.block_exact(0.0, 0.0, &mut blk).unwrap();
        let to_rad2 = (2.0 * PI / LAMBDA_REF_M).powi(2);
        let dr = 8.0 / 0.15;
        let mut worst: f64 = 0.0;
        for (i, a) in model.modes().iter().enumerate() {
            for (j, b) in model.modes().iter().enumerate() {
                let truth = noll_closed_form(a, b, dr);
                let got = blk[i * nm + j] * to_rad2;
                let scale = (noll_closed_form(a, a, dr) * noll_closed_form(b, b, dr)).sqrt();
                worst = worst.max((got - truth).abs() / scale);
            }
        }
        eprintln!("worst {worst}");
        assert!(worst < 1e-7, "worst relative error {worst}");
        // And the DESIGN.md tilt coefficient 0.448879 (D/r0)^{5/3} rad².
        let tilt = blk[0] * to_rad2 / dr.powf(5.0 / 3.0);
        assert!((tilt - 0.448_879).abs() < 2e-6, "tilt coefficient {tilt}");
    }

    #[test]
    fn symmetry_between_directions() {
        let atm = Atmosphere::new(
            &[0.0, 5e3, 1.2e4],
            &[0.5, 0.3, 0.2],
            &[5.0; 3],
            &[0.0; 3],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        let tel = Telescope::elt();
        let modes = [2, 3, 4, 5, 6, 7, 8];
        let model = CovarianceModel::new(&atm, &tel, &modes, f64::INFINITY, f64::INFINITY).unwrap();
        let a = 1e-4;
        let (mut ab, mut ba) = (vec![0.0; 49], vec![0.0; 49]);
        model.block_exact(a, -0.6 * a, &mut ab).unwrap();
        model.block_exact(-a, 0.6 * a, &mut ba).unwrap();
        for i in 0..7 {
            for j in 0..7 {
                let scale = (ab[i * 7 + i] * ab[j * 7 + j]).sqrt();
                assert!((ab[i * 7 + j] - ba[j * 7 + i]).abs() < 1e-12 * scale);
            }
        }
    }
}
