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
}
