//! Frozen-flow science–star covariances over loop horizons (docs/system.md §Loop horizon).

use super::displacement::footprint_displacement;
use super::model::CovarianceModel;
use crate::cancel::{never, poll, Cancel};
use crate::error::{Error, Result};
use rayon::prelude::*;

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
        self.predicted_cross_table_interruptible(wind_mps, dt_min_s, dt_max_s, max_separation, step, &never)
    }

    /// [`CovarianceModel::predicted_cross_table`], stopped with an "interrupted" error once
    /// `cancel` says so (polled per grid row).
    pub fn predicted_cross_table_interruptible(
        &self,
        wind_mps: &[(f64, f64)],
        dt_min_s: f64,
        dt_max_s: f64,
        max_separation: f64,
        step: Option<f64>,
        cancel: Cancel<'_>,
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
        let utab = unit.table_interruptible(rho_max.max(1e-3) * 1.001, None, cancel)?;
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
                if cancel() {
                    return Vec::new();
                }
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
                        for &(h, w, v) in &layers {
                            let (dx, dy) = footprint_displacement(h, v, (tx, ty), dt);
                            utab.block(dx, dy, &mut blk, &mut scratch)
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
        poll(cancel)?;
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

/// Where a [`PredictedCrossTable::column`] is read: the offsets of the four grid corners'
/// columns in the table and their bilinear weights, in the order of its sums.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ColumnSite {
    base: [usize; 4],
    w: [f64; 4],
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
        let site = self.column_site(dx, dy)?;
        let len = self.column_len();
        out[..len].iter_mut().for_each(|v| *v = 0.0);
        for (&base, &c) in site.base.iter().zip(&site.w) {
            for (o, &x) in out[..len].iter_mut().zip(&self.values[base..base + len]) {
                *o += c * f64::from(x);
            }
        }
        Ok(())
    }

    /// Where [`PredictedCrossTable::column`] reads the offset (dx, dy) radians: the four grid
    /// corners and their bilinear weights, checked as it checks them.
    pub fn column_site(&self, dx: f64, dy: f64) -> Result<ColumnSite> {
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
        let mut site = ColumnSite::default();
        let mut k = 0;
        for (j, wy) in [(iy, 1.0 - ty), (iy + 1, ty)] {
            for (i, wx) in [(ix, 1.0 - tx), (ix + 1, tx)] {
                site.base[k] = (j * n + i) * len;
                site.w[k] = wx * wy;
                k += 1;
            }
        }
        Ok(site)
    }

    /// [`PredictedCrossTable::row_from_column`] of the column at `site` without reading the
    /// whole column: the four horizons around `dt_s` only, each value summed over the corners
    /// as [`PredictedCrossTable::column`] sums it (the same bits). The batch kernel's path: a
    /// rate needs 4 of the column's horizons.
    #[inline]
    pub fn row_at(&self, site: &ColumnSite, dt_s: f64, r: usize, out: &mut [f64]) -> Result<()> {
        let w = self.checked_horizon_weights(dt_s)?;
        self.row_at_weights(site, w, r, out);
        Ok(())
    }

    /// [`PredictedCrossTable::row_at`] with the horizon's weights given
    /// ([`PredictedCrossTable::checked_horizon_weights`]: the kernel computes them once per
    /// horizon, not once per star).
    #[inline]
    pub fn row_at_weights(&self, site: &ColumnSite, (it, wt): (usize, [f64; 4]), r: usize, out: &mut [f64]) {
        let nm = self.n_modes;
        let m = 2 * nm;
        // the four corners' runs over the four horizons, sliced once (one bounds check each)
        let run = |c: usize| &self.values[site.base[c] + it * m..site.base[c] + (it + 4) * m];
        let corners = [run(0), run(1), run(2), run(3)];
        for (k, o) in out[..nm].iter_mut().enumerate() {
            let mut s = -0.0;
            for q in 0..4 {
                let e = q * m + r * nm + k;
                let mut v = 0.0;
                for c in 0..4 {
                    v += site.w[c] * f64::from(corners[c][e]);
                }
                s += wt[q] * v;
            }
            *o = s;
        }
    }

    /// Row `r` (0: science tip, 1: tilt; n_modes values) at horizon `dt_s` from a
    /// [`PredictedCrossTable::column`]: cubic Lagrange through the four horizons around it
    /// (fourth-order error).
    #[inline]
    pub fn row_from_column(&self, col: &[f64], dt_s: f64, r: usize, out: &mut [f64]) -> Result<()> {
        let w = self.checked_horizon_weights(dt_s)?;
        self.row_from_column_weights(col, w, r, out);
        Ok(())
    }

    /// [`PredictedCrossTable::row_from_column`] with the horizon's weights given.
    #[inline]
    pub fn row_from_column_weights(
        &self,
        col: &[f64],
        (it, wt): (usize, [f64; 4]),
        r: usize,
        out: &mut [f64],
    ) {
        let nm = self.n_modes;
        let m = 2 * nm;
        // index loops, each sum from −0 in the order of `Sum for f64` (the kernel's hot path:
        // in the quick build the adaptors were calls)
        for (k, o) in out[..nm].iter_mut().enumerate() {
            let mut s = -0.0;
            for q in 0..4 {
                s += wt[q] * col[(it + q) * m + r * nm + k];
            }
            *o = s;
        }
    }

    /// [`PredictedCrossTable::horizon_weights`] of a horizon checked to be in the table's range.
    #[inline]
    pub fn checked_horizon_weights(&self, dt_s: f64) -> Result<(usize, [f64; 4])> {
        let (lo, hi) = self.horizon_range_s();
        let tol = 1e-9 * (hi - lo).abs().max(1e-9);
        if !(dt_s >= lo - tol && dt_s <= hi + tol) {
            return Err(Error::invalid(
                "horizon_s",
                dt_s,
                format!("the prediction table covers horizons in [{lo}, {hi}] s"),
            ));
        }
        Ok(self.horizon_weights(dt_s))
    }

    /// Number of tabulated horizons (a column holds `n_horizons` blocks of 2 × n_modes).
    pub fn n_horizons(&self) -> usize {
        self.n_dt
    }

    /// The interpolation in the horizon as weights on the table's horizons: the value at `dt_s`
    /// is Σ_q w_q · (value at horizon node it + q), cubic Lagrange through the four nodes
    /// around Δt (fourth-order error). Clamped to the covered range (callers check it).
    #[inline]
    pub fn horizon_weights(&self, dt_s: f64) -> (usize, [f64; 4]) {
        let nt = self.n_dt;
        let ut = if self.ddt > 0.0 {
            ((dt_s - self.dt_min_s) / self.ddt).clamp(0.0, (nt - 1) as f64)
        } else {
            0.0
        };
        let it = (ut.floor() as usize).saturating_sub(1).min(nt - 4);
        let u = ut - it as f64;
        let wt = [
            -(u - 1.0) * (u - 2.0) * (u - 3.0) / 6.0,
            u * (u - 2.0) * (u - 3.0) / 2.0,
            -u * (u - 1.0) * (u - 3.0) / 2.0,
            u * (u - 1.0) * (u - 2.0) / 6.0,
        ];
        (it, wt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::{Atmosphere, Telescope};
    use crate::covariance::displacement::layer_wind_mps;

    #[test]
    fn cancelled_tables_stop_with_interrupted() {
        let atm = Atmosphere::new(
            &[0.0, 8000.0],
            &[0.7, 0.3],
            &[10.0, 20.0],
            &[0.0, 90.0],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        let m = CovarianceModel::new(&atm, &Telescope::elt(), &[2, 3], f64::INFINITY, f64::INFINITY).unwrap();
        let stop = || true;
        let err = m.table_interruptible(1e-4, None, &stop).unwrap_err();
        assert_eq!(err, crate::cancel::interrupted());
        let wind: Vec<(f64, f64)> = atm.layers().iter().map(layer_wind_mps).collect();
        let err = m
            .predicted_cross_table_interruptible(&wind, 0.0, 0.01, 1e-4, None, &stop)
            .unwrap_err();
        assert_eq!(err, crate::cancel::interrupted());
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
        let wind: Vec<(f64, f64)> = atm.layers().iter().map(layer_wind_mps).collect();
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
        assert!(t.column_site(121.0 * as_rad, 0.0).is_err());
        let site = t.column_site(0.0, 0.0).unwrap();
        assert!(t.row_at(&site, 0.06, 0, &mut got).is_err());
    }

    #[test]
    fn a_row_read_at_its_site_is_the_row_of_the_whole_column() {
        // The kernel's path (row_at: the four horizons around Δt, each value summed over the
        // four grid corners) against the whole column then row_from_column: the same sums in
        // the same order, so bit for bit, at offsets on and between grid nodes and horizons
        // on and between the tabulated ones, both rows.
        let atm = Atmosphere::new(
            &[0.0, 9000.0],
            &[0.7, 0.3],
            &[9.0, 25.0],
            &[30.0, 200.0],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        let m = CovarianceModel::new(&atm, &Telescope::elt(), &[2, 3], f64::INFINITY, f64::INFINITY).unwrap();
        let wind: Vec<(f64, f64)> = atm.layers().iter().map(layer_wind_mps).collect();
        let as_rad = 1.0 / crate::atmosphere::RAD_TO_ARCSEC;
        let t = m
            .predicted_cross_table(&wind, 0.0, 0.03, 60.0 * as_rad, None)
            .unwrap();
        let mut col = vec![0.0; t.column_len()];
        let (mut a, mut b) = (vec![0.0; 2], vec![0.0; 2]);
        for &(x, y) in &[(0.0, 0.0), (12.34, -56.7), (-60.0, 60.0), (3.3e-3, 41.0)] {
            let (dx, dy) = (x * as_rad, y * as_rad);
            t.column(dx, dy, &mut col).unwrap();
            let site = t.column_site(dx, dy).unwrap();
            for dt in [0.0, 0.0011, 0.0123, 0.03] {
                for r in 0..2 {
                    t.row_from_column(&col, dt, r, &mut a).unwrap();
                    t.row_at(&site, dt, r, &mut b).unwrap();
                    for k in 0..2 {
                        assert_eq!(a[k].to_bits(), b[k].to_bits(), "({x}, {y})″ Δt {dt} row {r}");
                    }
                }
            }
        }
    }
}
