//! The asterism's covariances, computed once per asterism before the frame rates are tried:
//! Σ_xx between all its stars (K·nmod)², Σ_yx with the science tip/tilt (2 × K·nmod), Σ_yy,
//! and, with a loop-horizon table, every star's science covariances over the horizons.

use super::horizon::HorizonColumns;
use super::star::Star;
use super::PreparedSystem;
use crate::covariance::ColumnSite;
use crate::error::Result;

/// Covariance buffers of one asterism (all stars, used or not at a given rate).
#[derive(Default, Clone, Debug)]
pub(super) struct AsterismCovariances {
    /// Unknowns over all stars: nmod · K.
    pub(super) nx: usize,
    /// Σ_xx (nx × nx), Σ_yx (2 × nx), Σ_yy (2 × 2), row-major.
    pub(super) cxx: Vec<f64>,
    pub(super) cyx: Vec<f64>,
    pub(super) cyy: [f64; 4],
    /// Horizon columns of the stars (star-major), when read here with the exact bookkeeping;
    /// without it, where to read them (`hsites`, one per star).
    pub(super) hcols: Vec<f64>,
    pub(super) hsites: Vec<ColumnSite>,
    /// With the exact bookkeeping: the columns of the star pairs i < j ([`super::loop_filtered`]).
    pub(super) pcols: Vec<f64>,
    /// Whether this asterism is booked exactly (its pair columns read).
    pub(super) exact: bool,
    /// Look-up scratch of the covariance table, one block, the zero-separation block.
    table_scratch: Vec<f64>,
    blk: Vec<f64>,
    c0: Vec<f64>,
}

impl PreparedSystem {
    /// Fill `ac` for `stars` seen from `science`; `read_columns`: also read the stars' horizon
    /// columns (when the caller has not); `exact`: book the asterism's tomography exactly
    /// (when the exact tables exist).
    pub(super) fn asterism_covariances(
        &self,
        stars: &[Star],
        science: (f64, f64),
        ac: &mut AsterismCovariances,
        read_columns: bool,
        exact: bool,
    ) -> Result<()> {
        let k = stars.len();
        let nmod = self.covariance.model().n_modes();
        let nx = nmod * k;
        ac.nx = nx;
        ac.table_scratch
            .resize(self.covariance.model().scratch_len(), 0.0);
        ac.blk.resize(nmod * nmod, 0.0);
        ac.c0.resize(nmod * nmod, 0.0);
        ac.cxx.resize(nx * nx, 0.0);
        ac.cyx.resize(2 * nx, 0.0);
        ac.c0.copy_from_slice(self.covariance.zero_block());
        ac.cyy = [ac.c0[0], ac.c0[1], ac.c0[nmod], ac.c0[nmod + 1]];
        for i in 0..k {
            for j in i..k {
                if i == j {
                    ac.blk.copy_from_slice(&ac.c0);
                } else {
                    self.covariance.block(
                        stars[j].x - stars[i].x,
                        stars[j].y - stars[i].y,
                        &mut ac.blk,
                        &mut ac.table_scratch,
                    )?;
                }
                for r in 0..nmod {
                    for c in 0..nmod {
                        let v = ac.blk[r * nmod + c];
                        ac.cxx[(nmod * i + r) * nx + nmod * j + c] = v;
                        ac.cxx[(nmod * j + c) * nx + nmod * i + r] = v;
                    }
                }
            }
            self.covariance.block(
                stars[i].x - science.0,
                stars[i].y - science.1,
                &mut ac.blk,
                &mut ac.table_scratch,
            )?;
            for r in 0..2 {
                for c in 0..nmod {
                    ac.cyx[r * nx + nmod * i + c] = ac.blk[r * nmod + c];
                }
            }
        }
        ac.exact = exact && self.loop_filtered.is_some();
        ac.hsites.clear();
        if let (Some(tab), true) = (&self.horizon, read_columns) {
            if ac.exact {
                // every star's science covariances over the horizons, read once per asterism
                let len = tab.column_len();
                ac.hcols.resize(k * len, 0.0);
                for (i, st) in stars.iter().enumerate() {
                    tab.column(
                        st.x - science.0,
                        st.y - science.1,
                        &mut ac.hcols[i * len..(i + 1) * len],
                    )?;
                }
            } else {
                // the horizons a rate needs are read when it needs them (4 of the column's)
                for st in stars {
                    ac.hsites
                        .push(tab.column_site(st.x - science.0, st.y - science.1)?);
                }
            }
        }
        self.pair_columns(stars, ac.exact, &mut ac.pcols)
    }
}

impl AsterismCovariances {
    /// The stars' horizon columns as read here: whole with the exact bookkeeping, else their
    /// sites (empty without a horizon table).
    pub(super) fn horizon_columns(&self) -> HorizonColumns<'_> {
        if self.hsites.is_empty() {
            HorizonColumns::Read(&self.hcols)
        } else {
            HorizonColumns::Sites(&self.hsites)
        }
    }
}
