//! Asterism search per star field [issue: sky coverage at scale; MAOS skyc and TIPTOP do the
//! same screening]: merge stars closer than the keep-out radius, keep the N brightest usable
//! ones, evaluate every asterism of 1 … k stars with the closed-loop budget and keep the best.
//!
//! - Keep-out merging: a star within `keepout` of a brighter kept star is merged into it (its
//!   flux added; position and spot stay the brighter star's — an unresolved pair centroids on
//!   the brighter one to first order). Processing in order of decreasing flux makes it
//!   deterministic.
//! - Usable: SNR ≥ the threshold at the slowest candidate rate (the best SNR a star can have).
//! - Enumeration: subsets in lexicographic order of the brightness ranking; an asterism
//!   replaces the best only when strictly better, so ties go to the earlier (brighter) set.
//! - Bound: the budget of an asterism at a rate is at least the controller tables' smallest
//!   residual at that rate; rates that cannot beat the field's best so far are skipped
//!   ([`crate::budget::System::evaluate_bounded`]), and an asterism with no such rate is skipped.
//! - A field with no usable star is kept invalid with the open-loop variance.

use crate::budget::{Budget, Scratch, Star, System};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchConfig {
    /// Keep-out radius (rad).
    pub keepout: f64,
    /// Number of brightest usable stars considered.
    pub max_stars: usize,
    /// Largest asterism (stars).
    pub max_ngs: usize,
}

impl SearchConfig {
    pub fn check(&self) -> Result<()> {
        if !(self.keepout.is_finite() && self.keepout >= 0.0) {
            return Err(Error::invalid("keepout", self.keepout, "must be finite and ≥ 0"));
        }
        if !(1..=16).contains(&self.max_stars) {
            return Err(Error::invalid("max_stars", self.max_stars, "between 1 and 16"));
        }
        if !(1..=4).contains(&self.max_ngs) {
            return Err(Error::invalid("max_ngs", self.max_ngs, "between 1 and 4"));
        }
        Ok(())
    }
}

/// Best asterism of a field.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FieldResult {
    pub budget: Budget,
    /// Indices (into the field's input stars) of the asterism's stars; `u32::MAX` pads.
    pub stars: [u32; 4],
    pub n_ngs: usize,
    /// Stars after keep-out merging, and how many of them are usable.
    pub n_stars: usize,
    pub n_usable: usize,
}

/// Per-thread buffers of the search.
#[derive(Default, Clone, Debug)]
pub struct SearchScratch {
    kernel: Scratch,
    order: Vec<usize>,
    merged: Vec<(Star, u32)>,
    cand: Vec<(Star, u32)>,
    ast: Vec<Star>,
    /// horizon columns of the candidates, and of the current asterism
    cols: Vec<f64>,
    ast_cols: Vec<f64>,
}

impl System {
    /// Best asterism of one field (`stars`: the field's stars, any order).
    pub fn search_field(
        &self,
        stars: &[Star],
        science: (f64, f64),
        cfg: &SearchConfig,
        sc: &mut SearchScratch,
    ) -> Result<FieldResult> {
        merge_keepout(stars, cfg.keepout, &mut sc.order, &mut sc.merged)?;
        let n_usable = self.candidates(&sc.merged, cfg.max_stars, &mut sc.cand);
        let mut best = FieldResult {
            budget: self.open_loop_budget(),
            stars: [u32::MAX; 4],
            n_ngs: 0,
            n_stars: sc.merged.len(),
            n_usable,
        };
        let n = sc.cand.len();
        // the candidates' horizon columns, read once per field
        let len = self.horizon.as_ref().map_or(0, |t| t.column_len());
        if let Some(tab) = &self.horizon {
            sc.cols.resize(n * len, 0.0);
            for (j, (s, _)) in sc.cand.iter().enumerate() {
                tab.column(
                    s.x - science.0,
                    s.y - science.1,
                    &mut sc.cols[j * len..(j + 1) * len],
                )?;
            }
        }
        let mut best_total = f64::INFINITY;
        let mut idx = [0usize; 4];
        for k in 1..=cfg.max_ngs.min(n) {
            // lexicographic k-subsets of 0..n
            for (j, v) in idx.iter_mut().enumerate().take(k) {
                *v = j;
            }
            loop {
                sc.ast.clear();
                sc.ast.extend(idx[..k].iter().map(|&j| sc.cand[j].0));
                sc.ast_cols.clear();
                for &j in &idx[..k] {
                    sc.ast_cols.extend_from_slice(&sc.cols[j * len..(j + 1) * len]);
                }
                let cols = self.horizon.as_ref().map(|_| &sc.ast_cols[..]);
                if let Some(b) =
                    self.evaluate_bounded_with(&sc.ast, science, &mut sc.kernel, best_total, cols)?
                {
                    let tot = b.total_xy();
                    if tot < best_total {
                        best_total = tot;
                        best.budget = b;
                        best.n_ngs = k;
                        best.stars = [u32::MAX; 4];
                        for (slot, &j) in best.stars.iter_mut().zip(&idx[..k]) {
                            *slot = sc.cand[j].1;
                        }
                    }
                }
                if !next_subset(&mut idx[..k], n) {
                    break;
                }
            }
        }
        Ok(best)
    }

    /// The usable merged stars (SNR threshold at the slowest candidate rate, the best SNR a
    /// star can have), the brightest `max_stars` of them into `cand`; returns how many are
    /// usable.
    fn candidates(&self, merged: &[(Star, u32)], max_stars: usize, cand: &mut Vec<(Star, u32)>) -> usize {
        let slowest = self
            .frame_rates_hz()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        cand.clear();
        let mut n_usable = 0;
        for &(s, i) in merged {
            if self.usable_at(&s, slowest) {
                n_usable += 1;
                if cand.len() < max_stars {
                    cand.push((s, i));
                }
            }
        }
        n_usable
    }

    /// Best asterisms of many fields in parallel: field f holds
    /// `stars[offsets[f]..offsets[f + 1]]`.
    pub fn search_fields(
        &self,
        stars: &[Star],
        offsets: &[usize],
        science: (f64, f64),
        cfg: &SearchConfig,
    ) -> Result<Vec<FieldResult>> {
        cfg.check()?;
        crate::budget::check_offsets(offsets, stars.len(), "the number of stars")?;
        (0..offsets.len() - 1)
            .into_par_iter()
            .map_init(SearchScratch::default, |sc, f| {
                self.search_field(&stars[offsets[f]..offsets[f + 1]], science, cfg, sc)
            })
            .collect()
    }
}

/// Keep-out merging: stars in order of decreasing flux (ties: input order); a star within
/// `keepout` of a brighter kept star adds its flux to it. `merged` receives the kept stars
/// with their input index, brightest first.
fn merge_keepout(
    stars: &[Star],
    keepout: f64,
    order: &mut Vec<usize>,
    merged: &mut Vec<(Star, u32)>,
) -> Result<()> {
    order.clear();
    order.extend(0..stars.len());
    order.sort_by(|&a, &b| {
        stars[b]
            .flux_e_per_s
            .partial_cmp(&stars[a].flux_e_per_s)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
    merged.clear();
    let k2 = keepout * keepout;
    for &i in order.iter() {
        let s = stars[i];
        if !(s.flux_e_per_s.is_finite() && s.x.is_finite() && s.y.is_finite()) {
            return Err(Error::invalid(
                format!("stars[{i}]"),
                format!("{s:?}"),
                "finite position and flux",
            ));
        }
        match merged
            .iter_mut()
            .find(|(m, _)| (m.x - s.x).powi(2) + (m.y - s.y).powi(2) < k2)
        {
            Some((m, _)) => m.flux_e_per_s += s.flux_e_per_s,
            None => merged.push((s, i as u32)),
        }
    }
    Ok(())
}

/// Advance `idx` (a strictly increasing k-subset of 0..n) to the next subset in
/// lexicographic order; false after the last one.
fn next_subset(idx: &mut [usize], n: usize) -> bool {
    let k = idx.len();
    let mut p = k;
    while p > 0 && idx[p - 1] == n - k + p - 1 {
        p -= 1;
    }
    if p == 0 {
        return false;
    }
    idx[p - 1] += 1;
    for q in p..k {
        idx[q] = idx[q - 1] + 1;
    }
    true
}
