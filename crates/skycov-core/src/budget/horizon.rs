//! Loop-horizon bookkeeping of the budget (docs/system.md §Loop horizon): each axis's
//! tomography is assessed against the science tilt at its controller node's loop horizon τ*,
//! from the frozen-flow [`PredictedCrossTable`] columns of the used stars.

use super::PreparedSystem;
use crate::covariance::{ColumnSite, PredictedCrossTable};
use crate::error::Result;
use crate::tomography::{ErrorTerms, Problem, Workspace};

/// The used stars' horizon columns as the kernel has them: read whole (star-major,
/// [`PredictedCrossTable::column_len`] each: the search reads them once per field star, and the
/// exact bookkeeping needs every horizon), or where to read them (one [`ColumnSite`] per star:
/// a frame rate needs 4 horizons of each).
#[derive(Clone, Copy, Debug)]
pub(super) enum HorizonColumns<'a> {
    Read(&'a [f64]),
    Sites(&'a [ColumnSite]),
}

impl PreparedSystem {
    /// Loop horizon (s) per axis of the controller nodes `nodes` at frame rate `rate_hz`
    /// (0 without horizons, NaN at an infeasible node).
    #[inline]
    pub(super) fn horizons_s(&self, nodes: [usize; 2], rate_hz: f64) -> [f64; 2] {
        [
            self.tables[0].horizon_frames(nodes[0]) / rate_hz,
            self.tables[1].horizon_frames(nodes[1]) / rate_hz,
        ]
    }

    /// Anisoplanatism per axis of the reconstructor `r` (m²) against the science tilt at the
    /// horizons `dt_s`; `t` holds its terms at Δt = 0 on `p` (projection in `ws`). NaN when
    /// a horizon is not finite (an infeasible node). Without a horizon table: `t.aniso`. With
    /// the exact bookkeeping ([`super::loop_filtered`]; `cols.1`: the star pairs' columns, None
    /// for the horizon bookkeeping) it is the exact loop-filtered residual
    /// of the atmosphere at the nodes `nodes` less the tables' temporal term at τ*, so that
    /// the budget's tomography + temporal is that exact residual; `aux` is a scratch buffer.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub(super) fn tomography_at_horizon(
        &self,
        p: &Problem,
        r: &[f64],
        ws: &Workspace,
        t: &ErrorTerms,
        cols: (HorizonColumns<'_>, Option<&[f64]>),
        used: &[usize],
        n_stars: usize,
        nodes: [usize; 2],
        dt_s: [f64; 2],
        aux: &mut Vec<f64>,
    ) -> Result<[f64; 2]> {
        let Some(tab) = &self.horizon else {
            return Ok(t.aniso);
        };
        if !dt_s.iter().all(|d| d.is_finite()) {
            return Ok([f64::NAN; 2]);
        }
        let (hcols, pcols) = cols;
        let mut exact = [None; 2];
        if let (Some(lf), Some(pcols), HorizonColumns::Read(hcols)) = (&self.loop_filtered, pcols, hcols) {
            modal_reconstructor(p, r, aux);
            let m2 = self.mas2_per_m2();
            for (a, o) in exact.iter_mut().enumerate() {
                let rho = &aux[a * p.nx..(a + 1) * p.nx];
                *o = lf
                    .residual(a, nodes[a], rho, hcols, pcols, used, n_stars)
                    .map(|e| e - self.tables[a].component(nodes[a], 0) / m2);
            }
            if let [Some(x), Some(y)] = exact {
                return Ok([x, y]);
            }
        }
        // the horizon bookkeeping (for the axes without an exact value)
        let nmod = self.covariance.model().n_modes();
        horizon_cyx(tab, hcols, used, dt_s, nmod, aux)?;
        let at = p.terms_against(r, ws, aux, t).aniso;
        Ok([exact[0].unwrap_or(at[0]), exact[1].unwrap_or(at[1])])
    }
}

/// The reconstructor on the stars' modes, ρ = R H (2 × nx; R itself without H) into `out`.
fn modal_reconstructor(p: &Problem, r: &[f64], out: &mut Vec<f64>) {
    let (nx, nm) = (p.nx, p.nm);
    out.clear();
    match p.h {
        None => out.extend_from_slice(&r[..2 * nm]),
        Some(h) => {
            out.resize(2 * nx, 0.0);
            for a in 0..2 {
                for i in 0..nm {
                    let ri = r[a * nm + i];
                    for (o, &hv) in out[a * nx..(a + 1) * nx].iter_mut().zip(&h[i * nx..(i + 1) * nx]) {
                        *o += ri * hv;
                    }
                }
            }
        }
    }
}

/// Σ_yx (2 × K·nmod) of the used stars with the science tip at horizon `dt_s[0]` and the
/// science tilt at `dt_s[1]`, from each star's horizon column (`cols`).
pub(super) fn horizon_cyx(
    tab: &PredictedCrossTable,
    cols: HorizonColumns<'_>,
    used: &[usize],
    dt_s: [f64; 2],
    nmod: usize,
    out: &mut Vec<f64>,
) -> Result<()> {
    let n = nmod * used.len();
    let len = tab.column_len();
    // every value is written below
    if out.len() != 2 * n {
        out.clear();
        out.resize(2 * n, 0.0);
    }
    // the horizons' interpolation weights once per axis, not per star
    let w = [
        tab.checked_horizon_weights(dt_s[0])?,
        tab.checked_horizon_weights(dt_s[1])?,
    ];
    for (a, &i) in used.iter().enumerate() {
        for r in 0..2 {
            let o = &mut out[r * n + nmod * a..r * n + nmod * (a + 1)];
            match cols {
                HorizonColumns::Read(c) => {
                    tab.row_from_column_weights(&c[i * len..(i + 1) * len], w[r], r, o)
                }
                HorizonColumns::Sites(s) => tab.row_at_weights(&s[i], w[r], r, o),
            }
        }
    }
    Ok(())
}
