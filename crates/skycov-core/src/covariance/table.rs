//! The tabulated covariance: radial functions sampled on a uniform grid of separations once
//! per system, interpolated by cubic Hermite (value and derivative at each node).

use super::checks::check_directions;
use super::exact::scatter_blocks;
use super::model::CovarianceModel;
use crate::cancel::{never, poll, Cancel};
use crate::error::{Error, Result};
use rayon::prelude::*;

impl CovarianceModel {
    /// Tabulate the radial functions for separations in [0, max_separation] radians.
    /// `n_nodes` defaults to a spacing of 1/40 of D/h_max (cubic Hermite error ≲ 1e-6 of the
    /// variance, see docs/validation.md).
    pub fn table(&self, max_separation: f64, n_nodes: Option<usize>) -> Result<CovarianceTable> {
        self.table_interruptible(max_separation, n_nodes, &never)
    }

    /// [`CovarianceModel::table`], stopped with an "interrupted" error once `cancel` says so
    /// (polled per table node).
    pub fn table_interruptible(
        &self,
        max_separation: f64,
        n_nodes: Option<usize>,
        cancel: Cancel<'_>,
    ) -> Result<CovarianceTable> {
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
                if cancel() {
                    return (Vec::new(), Vec::new());
                }
                let mut v = vec![0.0; nk];
                let mut d = vec![0.0; nk];
                self.radial(&prep, i as f64 * ds, &mut v, Some(&mut d));
                (v, d)
            })
            .collect();
        poll(cancel)?;
        let mut values = Vec::with_capacity(n_nodes * nk);
        let mut slopes = Vec::with_capacity(n_nodes * nk);
        for (v, d) in rows {
            values.extend(v);
            slopes.extend(d.into_iter().map(|x| x * ds));
        }
        let mut table = CovarianceTable {
            model: self.clone(),
            ds,
            n_nodes,
            values,
            slopes,
            zero_block: Vec::new(),
        };
        let nm = self.n_modes();
        let mut zero = vec![0.0; nm * nm];
        table.block(0.0, 0.0, &mut zero, &mut vec![0.0; self.scratch_len()])?;
        table.zero_block = zero;
        Ok(table)
    }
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
    /// [`CovarianceTable::block`] at zero separation (n_modes², row-major): every asterism's
    /// Σ_yy and diagonal blocks, looked up once.
    zero_block: Vec<f64>,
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
    /// The block at zero separation, as [`CovarianceTable::block`]`(0, 0)` gives it.
    pub fn zero_block(&self) -> &[f64] {
        &self.zero_block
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
