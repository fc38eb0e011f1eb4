//! Tip/tilt estimation in the science direction from natural-guide-star measurements
//! [seed §4.2–4.3; DESIGN §4 "Tomographic estimate"].
//!
//! Model: unknowns x (Zernike coefficients, m, of the modes at each star's direction; covariance
//! Σ_xx), measurements m = H x + η (H block-diagonal per star; η ~ N(0, Σ_η)), target y = the
//! science tip/tilt (Σ_yy, Σ_yx). Any linear estimate ŷ = R m has the error [seed eq. 14]
//!   E = Σ_yy − R H Σ_xy − Σ_yx Hᵀ Rᵀ + R H Σ_xx Hᵀ Rᵀ + R Σ_η Rᵀ = E_aniso + E_noise.
//! Reconstructors:
//! - MMSE (spatio-angular) R = Σ_yx Hᵀ (H Σ_xx Hᵀ + Σ_η)⁻¹ [seed eq. MMSE; Anderson & Moore];
//! - GLAO-like average of each star's own tip/tilt estimate, R = (1/K)[E_1 … E_K];
//! - virtual DMs over two layers [Correia et al. 2013; seed §4.2]: a ground layer carrying
//!   tip/tilt and an altitude layer (range h) carrying the meta-pupil's quadratic modes
//!   (focus, astigmatisms: the "plate-scale" modes, the only ones that give a tilt varying
//!   across the field), fitted by noise-weighted least squares to the stars' tip/tilt
//!   estimates and evaluated in the science direction. With tilt-only layers the two layers are
//!   indistinguishable and the estimate is the noise-weighted average of the stars' tilts — the
//!   GLAO average for equal noise (seed §4.2). Under-determined plate-scale modes (fewer than
//!   three stars) take the minimum-norm solution (regularisation 1e-9 of the normal matrix).
//!
//! Dense linear algebra here is small (2K × 2K for tip/tilt sensors) and runs from per-thread
//! workspaces without allocation once sized.

use crate::error::{Error, Result};

/// Choice of estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reconstructor {
    Mmse,
    GlaoAverage,
    /// Two-layer virtual DM; `altitude_m` is the range of the upper layer along the line of sight.
    VirtualDm {
        altitude_m: f64,
    },
}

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
}

fn resize(v: &mut Vec<f64>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

/// In-place Cholesky A = L Lᵀ (lower triangle, row-major n × n). False if not positive definite.
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solve L Lᵀ X = B in place, B n × nrhs row-major.
pub fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64], nrhs: usize) {
    for c in 0..nrhs {
        for i in 0..n {
            let mut s = b[i * nrhs + c];
            for k in 0..i {
                s -= l[i * n + k] * b[k * nrhs + c];
            }
            b[i * nrhs + c] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i * nrhs + c];
            for k in i + 1..n {
                s -= l[k * n + i] * b[k * nrhs + c];
            }
            b[i * nrhs + c] = s / l[i * n + i];
        }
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

    /// ws.hc = H Σ_xx (nm × nx), ws.cys = Σ_yx Hᵀ (2 × nm), ws.css = H Σ_xx Hᵀ (nm × nm).
    fn project(&self, ws: &mut Workspace) {
        let (nx, nm) = (self.nx, self.nm);
        resize(&mut ws.hc, nm * nx);
        resize(&mut ws.cys, 2 * nm);
        resize(&mut ws.css, nm * nm);
        match self.h {
            None => {
                ws.hc[..nm * nx].copy_from_slice(self.cxx);
                ws.cys[..2 * nm].copy_from_slice(self.cyx);
                ws.css[..nm * nm].copy_from_slice(self.cxx);
            }
            Some(h) => {
                for i in 0..nm {
                    for j in 0..nx {
                        let mut s = 0.0;
                        for k in 0..nx {
                            s += h[i * nx + k] * self.cxx[k * nx + j];
                        }
                        ws.hc[i * nx + j] = s;
                    }
                }
                for r in 0..2 {
                    for i in 0..nm {
                        let mut s = 0.0;
                        for k in 0..nx {
                            s += self.cyx[r * nx + k] * h[i * nx + k];
                        }
                        ws.cys[r * nm + i] = s;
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
        self.check()?;
        self.project(ws);
        let nm = self.nm;
        resize(&mut ws.tmp, nm * nm);
        resize(&mut ws.r, 2 * nm);
        let c = &mut ws.tmp[..nm * nm];
        for k in 0..nm * nm {
            c[k] = ws.css[k] + self.noise[k];
        }
        if !cholesky(c, nm) {
            return Err(Error::invalid(
                "measurement covariance",
                "H Σ Hᵀ + Σ_η",
                "is not positive definite: coincident stars with zero noise, or NaN inputs",
            ));
        }
        // Rᵀ = C⁻¹ Σ_sy (nm × 2), Σ_sy = Σ_ysᵀ
        resize(&mut ws.rt, 2 * nm);
        for i in 0..nm {
            ws.rt[i * 2] = ws.cys[i];
            ws.rt[i * 2 + 1] = ws.cys[nm + i];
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
        let nm = self.nm;
        let mut t = ErrorTerms::default();
        for a in 0..2 {
            let ra = &r[a * nm..(a + 1) * nm];
            let mut cross = 0.0;
            let mut quad = 0.0;
            let mut noise = 0.0;
            for i in 0..nm {
                cross += ra[i] * ws.cys[a * nm + i];
                let mut q = 0.0;
                let mut n = 0.0;
                for j in 0..nm {
                    q += ws.css[i * nm + j] * ra[j];
                    n += self.noise[i * nm + j] * ra[j];
                }
                quad += ra[i] * q;
                noise += ra[i] * n;
            }
            t.aniso[a] = self.cyy[a * 2 + a] - 2.0 * cross + quad;
            t.noise[a] = noise;
        }
        t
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
            let old: f64 = ra
                .iter()
                .zip(&ws.cys[a * nm..(a + 1) * nm])
                .map(|(x, y)| x * y)
                .sum();
            let new: f64 = match self.h {
                None => ra.iter().zip(&cyx[a * nx..a * nx + nm]).map(|(x, y)| x * y).sum(),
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

/// Pupil tip/tilt produced in direction (cx, cy) (footprint centre on the layer, metres) by the
/// quadratic modes (Noll 4, 5, 6) of a layer with normalisation radius `rm`, for a pupil of
/// radius `rp`: the gradient of a quadratic is linear, so its Zernike tilt over the footprint
/// is (rp/2)·∇f at the centre. Z4 = √3(2ρ² − 1), Z5 = 2√6 xy, Z6 = √6(x² − y²) (ρ = r/rm).
fn plate_scale_rows(cx: f64, cy: f64, rp: f64, rm: f64) -> [[f64; 3]; 2] {
    let k = 0.5 * rp / (rm * rm);
    let s3 = 3f64.sqrt();
    let s6 = 6f64.sqrt();
    [
        [k * 4.0 * s3 * cx, k * 2.0 * s6 * cy, k * 2.0 * s6 * cx],
        [k * 4.0 * s3 * cy, k * 2.0 * s6 * cx, -k * 2.0 * s6 * cy],
    ]
}

/// Per-star ingredients of the GLAO and virtual-DM reconstructors.
pub struct StarTilt<'a> {
    /// Star direction (rad).
    pub dir: (f64, f64),
    /// 2 × nm_i operator taking the star's measurements to its tip/tilt estimate (m).
    pub extract: &'a [f64],
    /// 2 × 2 noise covariance of that estimate (m²).
    pub tilt_noise: [f64; 4],
}

/// GLAO or virtual-DM reconstructor (2 × nm, nm = Σ nm_i, stars in order) into `r`.
/// `science` is the science direction (rad), `pupil_radius` in metres.
pub fn tilt_reconstructor(
    kind: Reconstructor,
    stars: &[StarTilt],
    science: (f64, f64),
    pupil_radius: f64,
    r: &mut Vec<f64>,
) -> Result<()> {
    let k = stars.len();
    if k == 0 {
        return Err(Error::invalid("stars", "[]", "at least one guide star"));
    }
    let nms: Vec<usize> = stars.iter().map(|s| s.extract.len() / 2).collect();
    let nm: usize = nms.iter().sum();
    r.clear();
    r.resize(2 * nm, 0.0);
    // per-star 2×2 weights applied to the star's tilt estimate, then mapped through `extract`
    let mut weights: Vec<[f64; 4]> = Vec::with_capacity(k);
    match kind {
        Reconstructor::GlaoAverage => {
            for _ in 0..k {
                weights.push([1.0 / k as f64, 0.0, 0.0, 1.0 / k as f64]);
            }
        }
        Reconstructor::VirtualDm { altitude_m } => {
            if !(altitude_m.is_finite() && altitude_m >= 0.0) {
                return Err(Error::invalid("altitude_m", altitude_m, "must be finite and ≥ 0"));
            }
            // unknowns u = [ground tip, ground tilt, b4, b5, b6]; t_i = A_i u
            let rows = |d: (f64, f64)| -> [[f64; 5]; 2] {
                let p = plate_scale_rows(altitude_m * d.0, altitude_m * d.1, pupil_radius, pupil_radius);
                [
                    [1.0, 0.0, p[0][0], p[0][1], p[0][2]],
                    [0.0, 1.0, p[1][0], p[1][1], p[1][2]],
                ]
            };
            let mut w_all = Vec::with_capacity(k);
            let mut nmat = [0.0; 25];
            for s in stars {
                let w = inv2(&s.tilt_noise).ok_or_else(|| {
                    Error::invalid(
                        "tilt_noise",
                        format!("{:?}", s.tilt_noise),
                        "must be positive definite",
                    )
                })?;
                let a = rows(s.dir);
                // N += Aᵀ W A
                for p in 0..5 {
                    for q in 0..5 {
                        let mut v = 0.0;
                        for i in 0..2 {
                            for j in 0..2 {
                                v += a[i][p] * w[i * 2 + j] * a[j][q];
                            }
                        }
                        nmat[p * 5 + q] += v;
                    }
                }
                w_all.push((a, w));
            }
            // minimum-norm plate-scale modes: a tiny ridge on them only
            let scale = (nmat[0] + nmat[6]).max(f64::MIN_POSITIVE);
            for p in 2..5 {
                nmat[p * 5 + p] += 1e-9 * scale;
            }
            let mut l = nmat;
            if !cholesky(&mut l, 5) {
                return Err(Error::invalid("virtual DM", "normal matrix", "is singular"));
            }
            // G = A_β N⁻¹ (2 × 5): solve N Gᵀ = A_βᵀ
            let ab = rows(science);
            let mut gt = [0.0; 10];
            for p in 0..5 {
                gt[p * 2] = ab[0][p];
                gt[p * 2 + 1] = ab[1][p];
            }
            cholesky_solve(&l, 5, &mut gt, 2);
            for (a, w) in &w_all {
                // weight_i = G A_iᵀ W_i (2 × 2)
                let mut aw = [[0.0; 2]; 5]; // A_iᵀ W_i
                for p in 0..5 {
                    for j in 0..2 {
                        aw[p][j] = (0..2).map(|i| a[i][p] * w[i * 2 + j]).sum();
                    }
                }
                let mut out = [0.0; 4];
                for r_ in 0..2 {
                    for j in 0..2 {
                        out[r_ * 2 + j] = (0..5).map(|p| gt[p * 2 + r_] * aw[p][j]).sum();
                    }
                }
                weights.push(out);
            }
        }
        Reconstructor::Mmse => {
            return Err(Error::invalid(
                "reconstructor",
                "mmse",
                "the MMSE reconstructor comes from Problem::mmse",
            ))
        }
    }
    let mut off = 0;
    for (s, (w, &ni)) in stars.iter().zip(weights.iter().zip(&nms)) {
        for a in 0..2 {
            for c in 0..ni {
                r[a * nm + off + c] = w[a * 2] * s.extract[c] + w[a * 2 + 1] * s.extract[ni + c];
            }
        }
        off += ni;
    }
    Ok(())
}

fn inv2(m: &[f64; 4]) -> Option<[f64; 4]> {
    let det = m[0] * m[3] - m[1] * m[2];
    (det > 0.0 && det.is_finite() && m[0] > 0.0).then(|| [m[3] / det, -m[1] / det, -m[2] / det, m[0] / det])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        let a0 = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let mut l = a0;
        assert!(cholesky(&mut l, 3));
        let x = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a0[i * 3 + j] * x[j]).sum())
            .collect();
        cholesky_solve(&l, 3, &mut b, 1);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }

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
}
