//! The batch driver: many asterisms in parallel over per-thread scratch (CSR offsets into
//! the star indices).

use super::evaluate::Scratch;
use super::star::Star;
use super::terms::Budget;
use super::PreparedSystem;
use crate::error::{Error, Result};
use rayon::prelude::*;

impl PreparedSystem {
    /// Budgets of many asterisms (parallel over asterisms): asterism a uses
    /// `stars[indices[offsets[a]..offsets[a + 1]]]`, seen from `science[a]` (or `science[0]`
    /// for all when it holds one direction).
    pub fn evaluate_batch(
        &self,
        stars: &[Star],
        offsets: &[usize],
        indices: &[u32],
        science: &[(f64, f64)],
    ) -> Result<Vec<Budget>> {
        check_offsets(offsets, indices.len(), "len(indices)")?;
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= stars.len()) {
            return Err(Error::invalid(
                "indices",
                bad,
                format!("star indices must be < {} (the number of stars)", stars.len()),
            ));
        }
        let n = offsets.len() - 1;
        if !(science.len() == 1 || science.len() == n) {
            return Err(Error::invalid(
                "science",
                format!("{} directions", science.len()),
                format!("give one direction or one per asterism ({n})"),
            ));
        }
        let (order, nr) = self.rates_by_lower_bound();
        (0..n)
            .into_par_iter()
            .map_init(
                || (Scratch::default(), Vec::new()),
                |(sc, buf): &mut (Scratch, Vec<Star>), a| {
                    buf.clear();
                    buf.extend(
                        indices[offsets[a]..offsets[a + 1]]
                            .iter()
                            .map(|&i| stars[i as usize]),
                    );
                    let sci = if science.len() == 1 {
                        science[0]
                    } else {
                        science[a]
                    };
                    // as PreparedSystem::evaluate without reports, the rate order sorted once
                    Ok(self
                        .evaluate_in_order(
                            buf,
                            sci,
                            sc,
                            f64::INFINITY,
                            None,
                            &order[..nr],
                            self.books_exact(),
                        )?
                        .unwrap_or_else(|| self.open_loop_budget()))
                },
            )
            .collect()
    }
}

/// CSR offsets over `total` items: start at 0, end at `total`, never decrease.
pub(crate) fn check_offsets(offsets: &[usize], total: usize, what: &str) -> Result<()> {
    if offsets.first() != Some(&0) || offsets.last() != Some(&total) {
        return Err(Error::invalid(
            "offsets",
            format!("{} values", offsets.len()),
            format!("must start at 0 and end at {what} ({total})"),
        ));
    }
    if let Some(w) = offsets.windows(2).position(|w| w[1] < w[0]) {
        return Err(Error::invalid(
            format!("offsets[{}]", w + 1),
            offsets[w + 1],
            "must not decrease",
        ));
    }
    Ok(())
}
