//! The linear estimation problem of the science tip/tilt and its error terms [seed eq. 14]:
//! E = Σ_yy − R H Σ_xy − Σ_yx Hᵀ Rᵀ + R H Σ_xx Hᵀ Rᵀ + R Σ_η Rᵀ = E_aniso + E_noise, with the
//! MMSE (spatio-angular) reconstructor R = Σ_yx Hᵀ (H Σ_xx Hᵀ + Σ_η)⁻¹ [seed eq. MMSE;
//! Anderson & Moore]. Projections H Σ_xx, Σ_yx Hᵀ, H Σ_xx Hᵀ are kept in a [`Workspace`] so
//! that several reconstructors (or targets) of one problem share them.

use super::cholesky::{cholesky, cholesky_solve};
use crate::error::{Error, Result};

/// One linear estimation problem (row-major matrices).
pub struct Problem<'a> {
    /// Number of unknowns (modes × stars) and of measurements.
    pub nx: usize,
    pub nm: usize,
    pub cxx: &'a [f64],
    /// 2 × nx
    pub cyx: &'a [f64],
    /// 2 × 2
    pub cyy: &'a [f64],
    /// nm × nx; None means H = I (nm = nx: the measurements are modal estimates).
    pub h: Option<&'a [f64]>,
    /// nm × nm measurement-noise covariance.
    pub noise: &'a [f64],
}

/// Variance per axis (x = tip, y = tilt) of the two error terms, m² of Zernike coefficient.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorTerms {
    pub aniso: [f64; 2],
    pub noise: [f64; 2],
}

/// A tilt common to every star and to the science direction (the telescope's wind shake,
/// vibrations): its variance per axis (m² of Zernike coefficient) and its signature in one
/// star's measurement per axis (`rows` values: the measurement of a unit tilt on that axis; the
/// same for every star).
#[derive(Clone, Copy, Debug)]
pub struct CommonMode<'a> {
    pub var: [f64; 2],
    pub signature: [&'a [f64]; 2],
}

impl CommonMode<'_> {
    fn check(&self, nm: usize) -> Result<()> {
        for b in 0..2 {
            let (v, rows) = (self.var[b], self.signature[b].len());
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    format!("common_mode.var[{b}]"),
                    v,
                    "a variance, finite and ≥ 0 (m²)",
                ));
            }
            if rows == 0 || nm % rows != 0 {
                return Err(Error::invalid(
                    format!("common_mode.signature[{b}]"),
                    format!("{rows} values"),
                    format!("one star's measurement rows (a divisor of nm = {nm})"),
                ));
            }
        }
        Ok(())
    }
}

/// Reusable buffers.
#[derive(Default, Clone, Debug)]
pub struct Workspace {
    hc: Vec<f64>,
    css: Vec<f64>,
    cys: Vec<f64>,
    /// the reconstructor, 2 × nm
    pub r: Vec<f64>,
    rt: Vec<f64>,
    tmp: Vec<f64>,
    /// a common mode's signature over the stars: its non-zero entries (index, value)
    u: Vec<(usize, f64)>,
}

fn resize(v: &mut Vec<f64>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

impl Problem<'_> {
    fn check(&self) -> Result<()> {
        let (nx, nm) = (self.nx, self.nm);
        let bad = |name: &str, len: usize, want: usize| {
            Err(Error::invalid(
                name,
                format!("{len} values"),
                format!("expected {want}"),
            ))
        };
        if self.cxx.len() != nx * nx {
            return bad("cxx", self.cxx.len(), nx * nx);
        }
        if self.cyx.len() != 2 * nx {
            return bad("cyx", self.cyx.len(), 2 * nx);
        }
        if self.cyy.len() != 4 {
            return bad("cyy", self.cyy.len(), 4);
        }
        if self.noise.len() != nm * nm {
            return bad("noise", self.noise.len(), nm * nm);
        }
        match self.h {
            Some(h) if h.len() != nm * nx => bad("h", h.len(), nm * nx),
            None if nm != nx => bad("noise", nm, nx),
            _ => Ok(()),
        }
    }

    /// ws.cys = Σ_yx Hᵀ (2 × nm), ws.css = H Σ_xx Hᵀ (nm × nm) (and with H, ws.hc = H Σ_xx,
    /// nm × nx, on the way).
    fn project(&self, ws: &mut Workspace) {
        self.project_signal(ws);
        self.project_target(ws);
    }

    /// ws.cys = Σ_yx Hᵀ alone (ws.css of a problem with this Σ_xx and H kept).
    fn project_target(&self, ws: &mut Workspace) {
        let (nx, nm) = (self.nx, self.nm);
        resize(&mut ws.cys, 2 * nm);
        match self.h {
            None => ws.cys[..2 * nm].copy_from_slice(self.cyx),
            Some(h) => {
                for r in 0..2 {
                    for i in 0..nm {
                        let mut s = 0.0;
                        for k in 0..nx {
                            s += self.cyx[r * nx + k] * h[i * nx + k];
                        }
                        ws.cys[r * nm + i] = s;
                    }
                }
            }
        }
    }

    /// ws.css = H Σ_xx Hᵀ (and with H, ws.hc = H Σ_xx on the way).
    fn project_signal(&self, ws: &mut Workspace) {
        let (nx, nm) = (self.nx, self.nm);
        resize(&mut ws.css, nm * nm);
        match self.h {
            None => ws.css[..nm * nm].copy_from_slice(self.cxx),
            Some(h) => {
                resize(&mut ws.hc, nm * nx);
                for i in 0..nm {
                    for j in 0..nx {
                        let mut s = 0.0;
                        for k in 0..nx {
                            s += h[i * nx + k] * self.cxx[k * nx + j];
                        }
                        ws.hc[i * nx + j] = s;
                    }
                }
                for i in 0..nm {
                    for j in 0..nm {
                        let mut s = 0.0;
                        for k in 0..nx {
                            s += ws.hc[i * nx + k] * h[j * nx + k];
                        }
                        ws.css[i * nm + j] = s;
                    }
                }
            }
        }
    }

    /// MMSE reconstructor into `ws.r` (2 × nm).
    pub fn mmse(&self, ws: &mut Workspace) -> Result<()> {
        self.mmse_with(ws, None, false)
    }

    /// MMSE reconstructor into `ws.r` whose prior also holds a tilt common to every star and
    /// to the science (`common`: the telescope's wind shake and vibrations):
    /// H Σ_xx Hᵀ + σ²_b u_b u_bᵀ and Σ_yx Hᵀ + σ²_b e_b u_bᵀ per axis b (u_b: the signature
    /// tiled over the stars). `ws` keeps the projection of this problem *without* the common
    /// mode, so [`Problem::terms_with_projection`] and [`Problem::terms_against`] give the
    /// atmosphere's error terms of the reconstructor (the common mode is booked through the
    /// loop: budget::common_mode).
    pub fn mmse_with_common_mode(&self, ws: &mut Workspace, common: &CommonMode<'_>) -> Result<()> {
        common.check(self.nm)?;
        self.mmse_with(ws, Some(common), false)
    }

    /// [`Problem::mmse_with_common_mode`] when `ws` already holds the signal projection
    /// H Σ_xx Hᵀ of a problem with this one's Σ_xx and H, made by a call with this `common`
    /// (`signal_projected`: the batch kernel's second pass, and a rate with the same used
    /// stars as the last): only Σ_yx Hᵀ is recomputed (the same bits as a full projection),
    /// and `common` is not checked again.
    pub fn mmse_with_common_mode_reusing(
        &self,
        ws: &mut Workspace,
        common: &CommonMode<'_>,
        signal_projected: bool,
    ) -> Result<()> {
        // the call that projected checked this common mode (the kernel's prior is one per
        // system) against these measurements
        if !signal_projected {
            common.check(self.nm)?;
        }
        self.mmse_with(ws, Some(common), signal_projected)
    }

    /// [`Problem::mmse_with_common_mode`] and its (atmosphere's) error terms.
    pub fn mmse_terms_with_common_mode(
        &self,
        ws: &mut Workspace,
        common: &CommonMode<'_>,
    ) -> Result<ErrorTerms> {
        self.mmse_with_common_mode(ws, common)?;
        Ok(self.terms_projected(&ws.r, ws))
    }

    fn mmse_with(
        &self,
        ws: &mut Workspace,
        common: Option<&CommonMode<'_>>,
        signal_projected: bool,
    ) -> Result<()> {
        self.check()?;
        if signal_projected && ws.css.len() >= self.nm * self.nm {
            self.project_target(ws);
        } else {
            self.project(ws);
        }
        let nm = self.nm;
        resize(&mut ws.tmp, nm * nm);
        resize(&mut ws.r, 2 * nm);
        let c = &mut ws.tmp[..nm * nm];
        let (css, noise) = (&ws.css[..nm * nm], &self.noise[..nm * nm]);
        for k in 0..nm * nm {
            c[k] = css[k] + noise[k];
        }
        // Rᵀ = C⁻¹ Σ_sy (nm × 2), Σ_sy = Σ_ysᵀ
        resize(&mut ws.rt, 2 * nm);
        for i in 0..nm {
            ws.rt[i * 2] = ws.cys[i];
            ws.rt[i * 2 + 1] = ws.cys[nm + i];
        }
        if let Some(cm) = common {
            // the common tilt's rank-one terms per axis (added after the projection: ws keeps
            // the atmosphere's)
            let rt = &mut ws.rt[..2 * nm];
            for b in 0..2 {
                let (var, sig) = (cm.var[b], cm.signature[b]);
                if var == 0.0 {
                    continue;
                }
                // u_b: the signature tiled over the stars, its non-zero entries only: a zero
                // u_i adds var·0 = +0 to Rᵀ and C, which leaves every finite non-zero element
                // as it was (the modal sensor's u_b is one of a star's two rows: 3 × 3 of the
                // 6 × 6 terms; docs/performance.md "Batch kernel, 2026-12-22 (third pass)")
                let u = &mut ws.u;
                u.clear();
                let rows = sig.len();
                for st in 0..nm / rows {
                    for r in 0..rows {
                        if sig[r] != 0.0 {
                            u.push((st * rows + r, sig[r]));
                        }
                    }
                }
                for &(i, u_i) in u.iter() {
                    let ui = var * u_i;
                    rt[i * 2 + b] += ui;
                    let row = &mut c[i * nm..(i + 1) * nm];
                    for &(j, u_j) in u.iter() {
                        row[j] += ui * u_j;
                    }
                }
            }
        }
        if !cholesky(c, nm) {
            return Err(Error::invalid(
                "measurement covariance",
                "H Σ Hᵀ + Σ_η",
                "is not positive definite: coincident stars with zero noise, or NaN inputs",
            ));
        }
        cholesky_solve(&ws.tmp[..nm * nm], nm, &mut ws.rt[..2 * nm], 2);
        for i in 0..nm {
            ws.r[i] = ws.rt[i * 2];
            ws.r[nm + i] = ws.rt[i * 2 + 1];
        }
        Ok(())
    }

    /// Error terms of the reconstructor `r` (2 × nm). `ws` must hold this problem's projection
    /// (call after [`Problem::mmse`], or use [`Problem::assess`]).
    fn terms_projected(&self, r: &[f64], ws: &Workspace) -> ErrorTerms {
        self.terms_projected_in_blocks(r, ws, self.nm)
    }

    /// [`Problem::terms_projected`] for a measurement noise block-diagonal in blocks of
    /// `block` rows ([`quadratic_form_in_blocks`]).
    fn terms_projected_in_blocks(&self, r: &[f64], ws: &Workspace, block: usize) -> ErrorTerms {
        let nm = self.nm;
        let mut t = ErrorTerms::default();
        for a in 0..2 {
            let ra = &r[a * nm..(a + 1) * nm];
            let cys = &ws.cys[a * nm..(a + 1) * nm];
            let mut cross = 0.0;
            for i in 0..nm {
                cross += ra[i] * cys[i];
            }
            t.aniso[a] = self.cyy[a * 2 + a] - 2.0 * cross + quadratic_form(&ws.css[..nm * nm], ra);
            t.noise[a] = quadratic_form_in_blocks(self.noise, ra, block);
        }
        t
    }

    /// [`Problem::noise_terms`] for a measurement noise block-diagonal in blocks of `block`
    /// rows (one star's: the batch kernel's), the same bits ([`quadratic_form_in_blocks`]).
    pub fn noise_terms_in_blocks(&self, r: &[f64], block: usize) -> [f64; 2] {
        let nm = self.nm;
        [
            quadratic_form_in_blocks(self.noise, &r[..nm], block),
            quadratic_form_in_blocks(self.noise, &r[nm..2 * nm], block),
        ]
    }

    /// [`Problem::terms_with_projection`] for a measurement noise block-diagonal in blocks of
    /// `block` rows, the same bits.
    pub fn terms_with_projection_in_blocks(&self, r: &[f64], ws: &Workspace, block: usize) -> ErrorTerms {
        self.terms_projected_in_blocks(r, ws, block)
    }

    /// The noise terms R Σ_η Rᵀ per axis of `r` (2 × nm) alone: [`ErrorTerms::noise`] of
    /// [`Problem::assess`], the same sums, without the projection.
    pub fn noise_terms(&self, r: &[f64]) -> [f64; 2] {
        let nm = self.nm;
        [
            quadratic_form(self.noise, &r[..nm]),
            quadratic_form(self.noise, &r[nm..2 * nm]),
        ]
    }

    /// Check the problem and put its projection in `ws`, as [`Problem::assess`] does, for
    /// [`Problem::terms_with_projection`] and [`Problem::terms_against`] of a reconstructor
    /// built elsewhere.
    pub fn project_into(&self, ws: &mut Workspace) -> Result<()> {
        self.check()?;
        self.project(ws);
        Ok(())
    }

    /// Error terms of `r` against another target: the same unknowns, H and noise, but the
    /// target's covariance with the unknowns is `cyx` (2 × nx) — e.g. the science tilt at a
    /// later time (temporal prediction, the loop horizon). `ws` must hold the projection of a
    /// problem with this one's Σ_xx and H, and `base` the terms of `r` on that projection
    /// ([`Problem::terms_with_projection`]): only the cross term −2 r·Σ_syᵀ changes.
    pub fn terms_against(&self, r: &[f64], ws: &Workspace, cyx: &[f64], base: &ErrorTerms) -> ErrorTerms {
        let (nx, nm) = (self.nx, self.nm);
        let mut t = *base;
        for a in 0..2 {
            let ra = &r[a * nm..(a + 1) * nm];
            let cys = &ws.cys[a * nm..(a + 1) * nm];
            // index loops, the sums in the same order (see mmse_with)
            let mut old = -0.0;
            for i in 0..nm {
                old += ra[i] * cys[i];
            }
            let new: f64 = match self.h {
                None => {
                    let c = &cyx[a * nx..a * nx + nm];
                    let mut s = -0.0;
                    for i in 0..nm {
                        s += ra[i] * c[i];
                    }
                    s
                }
                // r·(Σ_yx Hᵀ)_a = Σ_i r_i Σ_k cyx_ak h_ik
                Some(h) => (0..nm)
                    .map(|i| ra[i] * (0..nx).map(|k| cyx[a * nx + k] * h[i * nx + k]).sum::<f64>())
                    .sum(),
            };
            t.aniso[a] += 2.0 * (old - new);
        }
        t
    }

    /// Error terms of `r` when `ws` holds the projection of a problem with the same Σ_xx, Σ_yx
    /// and H as this one (e.g. after [`Problem::mmse`] on a copy with another noise): saves the
    /// projection.
    pub fn terms_with_projection(&self, r: &[f64], ws: &Workspace) -> ErrorTerms {
        self.terms_projected(r, ws)
    }

    /// Error terms (per axis) of any reconstructor `r` (2 × nm).
    pub fn assess(&self, r: &[f64], ws: &mut Workspace) -> Result<ErrorTerms> {
        self.check()?;
        if r.len() != 2 * self.nm {
            return Err(Error::invalid(
                "reconstructor",
                format!("{} values", r.len()),
                format!("expected 2 × {}", self.nm),
            ));
        }
        self.project(ws);
        Ok(self.terms_projected(r, ws))
    }

    /// MMSE reconstructor and its error terms.
    pub fn mmse_terms(&self, ws: &mut Workspace) -> Result<ErrorTerms> {
        self.mmse(ws)?;
        Ok(self.terms_projected(&ws.r, ws))
    }
}

/// xᵀ M x for M block-diagonal in blocks of `block` rows (n = x.len(), a multiple of it): the
/// sums of [`quadratic_form`] without the products of the zero elements off the blocks. Those
/// add ±0 to an inner sum that starts at +0 and so is never −0: the same bits (for finite x).
#[inline]
fn quadratic_form_in_blocks(m: &[f64], x: &[f64], block: usize) -> f64 {
    let n = x.len();
    if block == 0 || block >= n || n % block != 0 {
        return quadratic_form(m, x);
    }
    // the modal sensor's tip/tilt block with its size a constant (the same sums)
    if block == 2 {
        return quadratic_form_in_blocks_of::<2>(m, x);
    }
    let mut s = 0.0;
    for b0 in (0..n).step_by(block) {
        let xb = &x[b0..b0 + block];
        for i in b0..b0 + block {
            let row = &m[i * n + b0..i * n + b0 + block];
            let mut q = 0.0;
            for j in 0..block {
                q += row[j] * xb[j];
            }
            s += x[i] * q;
        }
    }
    s
}

/// [`quadratic_form_in_blocks`] with the block size B known at compile time.
#[inline(always)]
fn quadratic_form_in_blocks_of<const B: usize>(m: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut s = 0.0;
    for b0 in (0..n).step_by(B) {
        let xb = &x[b0..b0 + B];
        for i in b0..b0 + B {
            let row = &m[i * n + b0..i * n + b0 + B];
            let mut q = 0.0;
            for j in 0..B {
                q += row[j] * xb[j];
            }
            s += x[i] * q;
        }
    }
    s
}

/// xᵀ M x for M n × n row-major (n = x.len()): Σ_i x_i (Σ_j M_ij x_j), summed in that order.
#[inline]
fn quadratic_form(m: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut s = 0.0;
    for (i, &xi) in x.iter().enumerate() {
        let row = &m[i * n..(i + 1) * n];
        let mut q = 0.0;
        for j in 0..n {
            q += row[j] * x[j];
        }
        s += xi * q;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mmse_limits() {
        // one star on axis (x = y), no noise → zero error; infinite noise → Σ_yy
        let c = [2.0, 0.3, 0.3, 1.5];
        let p = Problem {
            nx: 2,
            nm: 2,
            cxx: &c,
            cyx: &c,
            cyy: &c,
            h: None,
            noise: &[1e-14, 0.0, 0.0, 1e-14],
        };
        let mut ws = Workspace::default();
        let t = p.mmse_terms(&mut ws).unwrap();
        assert!(t.aniso[0].abs() < 1e-12 && t.noise[1].abs() < 1e-12, "{t:?}");
        let p = Problem {
            noise: &[1e14, 0.0, 0.0, 1e14],
            ..p
        };
        let t = p.mmse_terms(&mut ws).unwrap();
        assert!((t.aniso[0] + t.noise[0] - 2.0).abs() < 1e-10);
        assert!((t.aniso[1] + t.noise[1] - 1.5).abs() < 1e-10);
    }

    /// Two stars, tip and tilt decoupled: per axis A = Σ_xx + Σ_η (2 × 2), s = Σ_yx, and the
    /// common mode σ² 11ᵀ. By Sherman–Morrison the common-mode gain G = R·1 is
    /// (p + σ²q)/(1 + σ²q) with q = 1ᵀA⁻¹1, p = sᵀA⁻¹1 (A⁻¹ written out below).
    fn two_star_problem() -> ([f64; 16], [f64; 8], [f64; 4], [f64; 16]) {
        // per star [tip, tilt]; axis 0: variance 2, covariance 1.2; axis 1: 1.5, 0.7
        let mut cxx = [0.0; 16];
        let (v, c) = ([2.0, 1.5], [1.2, 0.7]);
        for a in 0..2 {
            for i in 0..2 {
                for j in 0..2 {
                    cxx[(2 * i + a) * 4 + 2 * j + a] = if i == j { v[a] } else { c[a] };
                }
            }
        }
        let cyx = [1.6, 0.0, 1.1, 0.0, 0.0, 1.3, 0.0, 0.9];
        let cyy = [2.0, 0.0, 0.0, 1.5];
        let mut noise = [0.0; 16];
        for (k, n) in [0.3, 0.5, 0.8, 0.2].iter().enumerate() {
            noise[k * 4 + k] = *n;
        }
        (cxx, cyx, cyy, noise)
    }

    #[test]
    fn the_common_mode_prior_passes_a_common_tilt_as_sherman_morrison_says() {
        // Independent truth: the closed form G = (p + σ²q)/(1 + σ²q) per axis (relative 1e-12:
        // a 4 × 4 Cholesky against a 2 × 2 inverse written out), so 1 − G = (1 − p)/(1 + σ²q)
        // → 0 as σ² ≫ the atmosphere and the noise (σ² = 10⁶: |1 − G| < 1e-6); the error terms
        // returned are the atmosphere's of that R, Σ_yy − 2 R·s + R Σ_xx Rᵀ and R Σ_η Rᵀ, written
        // out here (1e-12); σ² = 0 is the plain MMSE bit for bit.
        let (cxx, cyx, cyy, noise) = two_star_problem();
        let p = Problem {
            nx: 4,
            nm: 4,
            cxx: &cxx,
            cyx: &cyx,
            cyy: &cyy,
            h: None,
            noise: &noise,
        };
        let sig = [[1.0, 0.0], [0.0, 1.0]];
        let mut ws = Workspace::default();
        let plain = p.mmse_terms(&mut ws).unwrap();
        let r_plain = ws.r[..8].to_vec();
        let cm = CommonMode {
            var: [0.0; 2],
            signature: [&sig[0], &sig[1]],
        };
        assert_eq!(p.mmse_terms_with_common_mode(&mut ws, &cm).unwrap(), plain);
        assert_eq!(&ws.r[..8], &r_plain[..]);
        for var in [0.5, 30.0, 1e6] {
            let cm = CommonMode {
                var: [var, 2.0 * var],
                signature: [&sig[0], &sig[1]],
            };
            let t = p.mmse_terms_with_common_mode(&mut ws, &cm).unwrap();
            let r = ws.r[..8].to_vec();
            for a in 0..2 {
                let at = |i: usize, j: usize| {
                    cxx[(2 * i + a) * 4 + 2 * j + a] + noise[(2 * i + a) * 4 + 2 * j + a]
                };
                let det = at(0, 0) * at(1, 1) - at(0, 1) * at(1, 0);
                let inv = [at(1, 1) / det, -at(0, 1) / det, -at(1, 0) / det, at(0, 0) / det];
                let s = [cyx[a * 4 + a], cyx[a * 4 + 2 + a]];
                let q = inv.iter().sum::<f64>();
                let pp = s[0] * (inv[0] + inv[1]) + s[1] * (inv[2] + inv[3]);
                let v = cm.var[a];
                let want = (pp + v * q) / (1.0 + v * q);
                let g = r[a * 4 + a] + r[a * 4 + 2 + a];
                assert!(
                    (g - want).abs() <= 1e-12 * want,
                    "axis {a} σ² {v}: G {g} vs {want}"
                );
                if v >= 1e6 {
                    assert!((1.0 - g).abs() < 1e-6, "axis {a}: 1 − G = {}", 1.0 - g);
                }
                // the atmosphere's terms of this R, written out
                let ra = &r[a * 4..a * 4 + 4];
                let mut cross = 0.0;
                let mut quad = 0.0;
                let mut nz = 0.0;
                for i in 0..4 {
                    cross += ra[i] * cyx[a * 4 + i];
                    for j in 0..4 {
                        quad += ra[i] * cxx[i * 4 + j] * ra[j];
                        nz += ra[i] * noise[i * 4 + j] * ra[j];
                    }
                }
                let aniso = cyy[a * 2 + a] - 2.0 * cross + quad;
                assert!((t.aniso[a] - aniso).abs() <= 1e-12 * cyy[a * 2 + a], "axis {a}");
                assert!((t.noise[a] - nz).abs() <= 1e-12 * nz, "axis {a}");
            }
        }
        // the noise terms alone are those of the full assessment, bit for bit
        let cm = CommonMode {
            var: [0.7, 1.1],
            signature: [&sig[0], &sig[1]],
        };
        let t = p.mmse_terms_with_common_mode(&mut ws, &cm).unwrap();
        let r = ws.r[..8].to_vec();
        assert_eq!(p.noise_terms(&r), t.noise);
        assert_eq!(p.assess(&r, &mut ws).unwrap(), t);
        let bad = CommonMode {
            var: [-1.0, 0.0],
            signature: [&sig[0], &sig[1]],
        };
        let e = p.mmse_with_common_mode(&mut ws, &bad).unwrap_err().to_string();
        assert!(e.contains("invalid common_mode.var[0] = -1"), "{e}");
    }

    #[test]
    fn the_kernels_shortcuts_give_the_full_paths_bits() {
        // The batch kernel's shortcuts against the full computations they skip, bit for bit
        // (the same sums in the same order): the second pass reusing the first's signal
        // projection (here across a noise change and a new target, as with prediction), the
        // common mode's zero signature entries skipped (a modal tip/tilt signature), and the
        // noise's quadratic forms by star blocks. Three stars × (tip, tilt), random SPD Σ_xx
        // and 2 × 2 noise blocks (seed 3).
        let mut rng = crate::math::rng::SplitMix64::new(3);
        let nm = 6;
        let b: Vec<f64> = (0..nm * nm).map(|_| rng.uniform() - 0.5).collect();
        let mut cxx = vec![0.0; nm * nm];
        for i in 0..nm {
            for j in 0..nm {
                cxx[i * nm + j] = (0..nm).map(|k| b[i * nm + k] * b[j * nm + k]).sum::<f64>()
                    + if i == j { 0.5 } else { 0.0 };
            }
        }
        let cyx: Vec<f64> = (0..2 * nm).map(|_| 0.3 * (rng.uniform() - 0.5)).collect();
        let cyx2: Vec<f64> = cyx.iter().map(|v| v * 0.9).collect();
        let cyy = [1.0, 0.0, 0.0, 1.2];
        let block_noise = |rng: &mut crate::math::rng::SplitMix64| {
            let mut n = vec![0.0; nm * nm];
            for st in 0..3 {
                let (x, y, c) = (
                    0.1 + rng.uniform(),
                    0.1 + rng.uniform(),
                    0.05 * (rng.uniform() - 0.5),
                );
                let o = 2 * st;
                n[o * nm + o] = x;
                n[(o + 1) * nm + o + 1] = y;
                n[o * nm + o + 1] = c;
                n[(o + 1) * nm + o] = c;
            }
            n
        };
        let (n1, n2) = (block_noise(&mut rng), block_noise(&mut rng));
        let sig = [[1.0, 0.0], [0.0, 1.0]];
        let cm = CommonMode {
            var: [0.7, 0.4],
            signature: [&sig[0], &sig[1]],
        };
        let p1 = Problem {
            nx: nm,
            nm,
            cxx: &cxx,
            cyx: &cyx,
            cyy: &cyy,
            h: None,
            noise: &n1,
        };
        let p2 = Problem {
            noise: &n2,
            cyx: &cyx2,
            ..p1
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // the full path: a fresh workspace, every entry of the rank-one terms added
        let mut fresh = Workspace::default();
        p2.mmse_with_common_mode(&mut fresh, &cm).unwrap();
        let want = fresh.r[..2 * nm].to_vec();
        // dense rank-one terms written out (the loops before the zero entries were skipped)
        let mut c = vec![0.0; nm * nm];
        let mut rt = vec![0.0; 2 * nm];
        for i in 0..nm {
            for j in 0..nm {
                c[i * nm + j] = cxx[i * nm + j] + n2[i * nm + j];
            }
            rt[2 * i] = cyx2[i];
            rt[2 * i + 1] = cyx2[nm + i];
        }
        for bb in 0..2 {
            let u: Vec<f64> = (0..nm).map(|i| sig[bb][i % 2]).collect();
            for i in 0..nm {
                let ui = cm.var[bb] * u[i];
                rt[2 * i + bb] += ui;
                for j in 0..nm {
                    c[i * nm + j] += ui * u[j];
                }
            }
        }
        assert!(super::super::cholesky::cholesky(&mut c, nm));
        super::super::cholesky::cholesky_solve(&c, nm, &mut rt, 2);
        let dense: Vec<f64> = (0..nm)
            .map(|i| rt[2 * i])
            .chain((0..nm).map(|i| rt[2 * i + 1]))
            .collect();
        assert_eq!(bits(&want), bits(&dense), "sparse rank-one terms");
        // pass 1 then pass 2 reusing pass 1's signal projection
        let mut ws = Workspace::default();
        p1.mmse_with_common_mode(&mut ws, &cm).unwrap();
        p2.mmse_with_common_mode_reusing(&mut ws, &cm, true).unwrap();
        assert_eq!(bits(&ws.r[..2 * nm]), bits(&want), "reused projection");
        // the terms by blocks
        let r = want.clone();
        assert_eq!(p1.noise_terms_in_blocks(&r, 2), p1.noise_terms(&r));
        assert_eq!(
            p2.terms_with_projection_in_blocks(&r, &fresh, 2),
            p2.terms_with_projection(&r, &fresh)
        );
    }
}
