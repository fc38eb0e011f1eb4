//! Asterism search per star field [issue: sky coverage at scale; MAOS skyc and TIPTOP do the
//! same screening]: merge stars closer than the keep-out radius, keep the N brightest usable
//! ones, evaluate every asterism of 1 … k stars with the closed-loop budget and keep the best.
//!
//! - Keep-out merging: a star within `keepout` of a brighter kept star is merged into it (its
//!   flux added; position and spot stay the brighter star's — an unresolved pair centroids on
//!   the brighter one to first order). Processing in order of decreasing flux makes it
//!   deterministic.
//! - Usable: SNR ≥ the threshold at some candidate rate (lowfs.snr_min, or its per-rate
//!   table). The SNR falls with the rate (photons and background per frame ∝ 1/rate,
//!   [`crate::noise`] SNR), so only the rates that lower the threshold below every slower
//!   rate's are tried, slowest first: with one threshold, the slowest rate alone.
//! - Enumeration: subsets in lexicographic order of the brightness ranking; an asterism
//!   replaces the best only when strictly better, so ties go to the earlier (brighter) set.
//! - Bound: the budget of an asterism at a rate is at least the controller tables' smallest
//!   residual at that rate; rates that cannot beat the field's best so far are skipped
//!   ([`crate::budget::PreparedSystem::evaluate_bounded`]), and an asterism with no such rate is skipped.
//! - Hardware limits: at most `max_ngs` stars (the sensor's pick-off arms; HARMONI 2) and no two
//!   closer than `min_separation` (two arms cannot patrol closer): such asterisms are not
//!   evaluated.
//! - A field with no usable star is kept invalid with the open-loop variance.
//! - Report: with `reconstruction.tomography = "exact_chosen"` the ranking books the horizon
//!   (the fast kernel) and the chosen asterism's budget is re-evaluated with the exact
//!   loop-filtered tomography ([`crate::budget::loop_filtered`]), its frame rate chosen again.

use crate::budget::{Budget, PreparedSystem, Scratch, Star, TomographyBooking};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchConfig {
    /// Keep-out radius (rad).
    pub keepout: f64,
    /// Number of brightest usable stars considered.
    pub max_stars: usize,
    /// Largest asterism (stars): the pick-off arms of the low-order sensor (HARMONI: 2).
    pub max_ngs: usize,
    /// Smallest distance between two stars of an asterism (rad): two pick-off arms cannot
    /// patrol closer than this; asterisms with a closer pair are not evaluated (0: no limit).
    /// Keep-out merging (an unresolved pair seen as one star) is a different thing and stays.
    pub min_separation: f64,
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
        if !(self.min_separation.is_finite() && self.min_separation >= 0.0) {
            return Err(Error::invalid(
                "min_separation",
                self.min_separation,
                "must be finite and ≥ 0 (rad)",
            ));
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
    /// frame-rate indices the usability pre-filter tries ([`PreparedSystem::screening_rates`])
    screen: Vec<usize>,
    ast: Vec<Star>,
    /// horizon columns of the candidates, and of the current asterism
    cols: Vec<f64>,
    ast_cols: Vec<f64>,
}

impl PreparedSystem {
    /// Best asterism of one field (`stars`: the field's stars, any order).
    pub fn search_field(
        &self,
        stars: &[Star],
        science: (f64, f64),
        cfg: &SearchConfig,
        sc: &mut SearchScratch,
    ) -> Result<FieldResult> {
        merge_keepout(stars, cfg.keepout, &mut sc.order, &mut sc.merged)?;
        self.screening_rates(&mut sc.screen);
        let n_usable = self.candidates(&sc.merged, &sc.screen, cfg.max_stars, &mut sc.cand);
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
        let mut best_idx = idx;
        for k in 1..=cfg.max_ngs.min(n) {
            // lexicographic k-subsets of 0..n
            for (j, v) in idx.iter_mut().enumerate().take(k) {
                *v = j;
            }
            loop {
                if !separated(&sc.cand, &idx[..k], cfg.min_separation) {
                    if !next_subset(&mut idx[..k], n) {
                        break;
                    }
                    continue;
                }
                self.gather(&idx[..k], len, sc);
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
                        best_idx = idx;
                    }
                }
                if !next_subset(&mut idx[..k], n) {
                    break;
                }
            }
        }
        if self.tomography == TomographyBooking::ExactChosen && best.n_ngs > 0 {
            // the chosen asterism's report booked exactly (its rate choice again, every rate)
            self.gather(&best_idx[..best.n_ngs], len, sc);
            let cols = self.horizon.as_ref().map(|_| &sc.ast_cols[..]);
            if let Some(b) = self.evaluate_exact_with(&sc.ast, science, &mut sc.kernel, cols)? {
                best.budget = b;
            }
        }
        Ok(best)
    }

    /// The asterism of candidates `idx` and its horizon columns into `sc.ast`, `sc.ast_cols`.
    #[inline]
    fn gather(&self, idx: &[usize], len: usize, sc: &mut SearchScratch) {
        sc.ast.clear();
        sc.ast.extend(idx.iter().map(|&j| sc.cand[j].0));
        sc.ast_cols.clear();
        for &j in idx {
            sc.ast_cols.extend_from_slice(&sc.cols[j * len..(j + 1) * len]);
        }
    }

    /// The frame-rate indices a star's usability is tried at, slowest first: a rate whose
    /// threshold is no lower than a slower rate's cannot accept a star that rate rejects (the
    /// SNR falls with the rate), so only the rates setting a new lowest threshold are kept.
    fn screening_rates(&self, out: &mut Vec<usize>) {
        let rates = self.frame_rates_hz();
        out.clear();
        out.extend(0..rates.len());
        out.sort_by(|&a, &b| rates[a].total_cmp(&rates[b]));
        let mut lowest = f64::INFINITY;
        out.retain(|&ri| {
            let t = self.sensor.snr_threshold(ri);
            let keep = t < lowest;
            lowest = lowest.min(t);
            keep
        });
    }

    /// The usable merged stars (SNR ≥ the threshold at one of the `screen` rates, i.e. at some
    /// candidate rate), the brightest `max_stars` of them into `cand`; returns how many are
    /// usable.
    fn candidates(
        &self,
        merged: &[(Star, u32)],
        screen: &[usize],
        max_stars: usize,
        cand: &mut Vec<(Star, u32)>,
    ) -> usize {
        cand.clear();
        let mut n_usable = 0;
        for &(s, i) in merged {
            if screen.iter().any(|&ri| self.usable_at(&s, ri)) {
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

/// Whether every pair of the candidates `idx` is at least `min_sep` apart (the pick-off arms).
#[inline]
fn separated(cand: &[(Star, u32)], idx: &[usize], min_sep: f64) -> bool {
    if min_sep <= 0.0 {
        return true;
    }
    let m2 = min_sep * min_sep;
    idx.iter().enumerate().all(|(p, &i)| {
        idx[p + 1..].iter().all(|&j| {
            let (a, b) = (&cand[i].0, &cand[j].0);
            (a.x - b.x).powi(2) + (a.y - b.y).powi(2) >= m2
        })
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::budget::fixture::{self, star, OPEN_LOOP};
    use crate::tomography::Reconstructor;

    /// Brute force: every asterism of 1…`max_ngs` of the field's stars whose pairs are all at
    /// least `min_sep` apart (rad), evaluated one by one with `evaluate`; the smallest
    /// σ²_x + σ²_y and its stars (input indices, sorted).
    fn brute_force(sys: &PreparedSystem, stars: &[Star], max_ngs: u32, min_sep: f64) -> (f64, Vec<u32>) {
        let n = stars.len();
        let mut best = (f64::INFINITY, Vec::new());
        for mask in 1u32..(1 << n) {
            if mask.count_ones() > max_ngs {
                continue;
            }
            let pick: Vec<u32> = (0..n as u32).filter(|i| mask >> i & 1 == 1).collect();
            let close = pick.iter().any(|&i| {
                pick.iter().any(|&j| {
                    let (a, b) = (stars[i as usize], stars[j as usize]);
                    i < j && ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt() < min_sep
                })
            });
            if close {
                continue;
            }
            let ast: Vec<Star> = pick.iter().map(|&i| stars[i as usize]).collect();
            let b = sys
                .evaluate(&ast, (0.0, 0.0), &mut Scratch::default(), None)
                .unwrap();
            if b.valid && b.total_xy() < best.0 {
                best = (b.total_xy(), pick);
            }
        }
        best
    }

    fn field() -> Vec<Star> {
        vec![
            star(22.0, -4.0, 3e4, 0.4),
            star(-9.0, 14.0, 2e5, 0.4),
            star(4.0, 27.0, 8e4, 0.4),
            star(-18.0, -16.0, 5e5, 0.4),
            star(12.0, 9.0, 1.5e4, 0.4),
        ]
    }

    #[test]
    fn best_asterism_is_the_brute_force_minimum() {
        // Five usable stars (no keep-out merging), all asterisms of 1…3 stars: the search's
        // best equals the minimum over the 25 asterisms evaluated one by one, with and
        // without the loop-horizon table (whose columns the search reads once per field).
        // Relative 1e-12: the search orders an asterism's stars by brightness, the brute force
        // by input index, so the same solve runs in another order (rounding only).
        let cfg = SearchConfig {
            keepout: fixture::arcsec(0.1),
            max_stars: 8,
            max_ngs: 3,
            min_separation: 0.0,
        };
        for horizon in [false, true] {
            let sys = fixture::system(Reconstructor::Mmse, horizon);
            let stars = field();
            let (want, pick) = brute_force(&sys, &stars, 3, 0.0);
            let got = sys
                .search_field(&stars, (0.0, 0.0), &cfg, &mut SearchScratch::default())
                .unwrap();
            assert!(got.budget.valid, "{got:?}");
            let tot = got.budget.total_xy();
            assert!(
                (tot - want).abs() <= 1e-12 * want,
                "horizon {horizon}: {tot} vs {want}"
            );
            let mut chosen: Vec<u32> = got.stars[..got.n_ngs].to_vec();
            chosen.sort();
            assert_eq!(chosen, pick, "horizon {horizon}");
            assert_eq!((got.n_stars, got.n_usable), (5, 5));
            // more than one star wins here (the search is not trivially the brightest star)
            assert!(got.n_ngs > 1, "{got:?}");
        }
    }

    #[test]
    fn exact_chosen_ranks_with_the_horizon_and_reports_the_exact_budget_of_its_choice() {
        // "exact_chosen": the chosen asterism is the brute-force minimum of the same system's
        // horizon bookkeeping (its single evaluations book the horizon), and the reported
        // budget is that asterism's budget under "exact" (a system prepared with it: the same
        // tables, since both build the impulse responses and the table's wider lags), to 1e-9
        // relative: the same computation, the stars given in the search's order (brightest
        // first; in another order a star pair's column is read at the opposite offset, which
        // the table interpolates to ~1e-6 of the budget, not to rounding). The exact booking
        // moves the report here by more than 1e-6 of it (the test sees the re-evaluation), and
        // the plain "horizon" system chooses the same stars.
        use crate::budget::TomographyBooking;
        let cfg = SearchConfig {
            keepout: fixture::arcsec(0.1),
            max_stars: 8,
            max_ngs: 3,
            min_separation: 0.0,
        };
        let prep = |t: TomographyBooking| {
            let mut spec = fixture::spec(Reconstructor::Mmse, true);
            spec.tomography = t;
            PreparedSystem::prepare(&spec, &crate::cancel::never).unwrap()
        };
        let chosen_sys = prep(TomographyBooking::ExactChosen);
        let exact_sys = prep(TomographyBooking::Exact);
        let stars = field();
        let got = chosen_sys
            .search_field(&stars, (0.0, 0.0), &cfg, &mut SearchScratch::default())
            .unwrap();
        let (horizon_best, pick) = brute_force(&chosen_sys, &stars, 3, 0.0);
        let mut chosen: Vec<u32> = got.stars[..got.n_ngs].to_vec();
        chosen.sort();
        assert_eq!(chosen, pick);
        let ast: Vec<Star> = got.stars[..got.n_ngs]
            .iter()
            .map(|&i| stars[i as usize])
            .collect();
        let want = exact_sys
            .evaluate(&ast, (0.0, 0.0), &mut Scratch::default(), None)
            .unwrap();
        assert!(want.valid && got.budget.valid);
        assert_eq!((got.budget.rate, got.budget.nodes), (want.rate, want.nodes));
        let (t, w) = (got.budget.total_xy(), want.total_xy());
        assert!((t - w).abs() <= 1e-9 * w, "{t} vs {w}");
        for a in 0..2 {
            let (g, e) = (got.budget.tomography[a], want.tomography[a]);
            assert!((g - e).abs() <= 1e-9 * w, "axis {a}: {g} vs {e}");
        }
        assert!(
            (t - horizon_best).abs() > 1e-6 * w,
            "{t} vs the horizon's {horizon_best}"
        );
        let plain = fixture::system(Reconstructor::Mmse, true)
            .search_field(&stars, (0.0, 0.0), &cfg, &mut SearchScratch::default())
            .unwrap();
        let mut plain_stars: Vec<u32> = plain.stars[..plain.n_ngs].to_vec();
        plain_stars.sort();
        assert_eq!(plain_stars, pick);
    }

    #[test]
    fn pickoff_limits_are_the_brute_force_minimum_over_the_allowed_asterisms() {
        // The hardware limits: at most 2 stars (HARMONI's two pick-off arms) and no pair closer
        // than 20″ (3 of the field's 10 pairs are closer: 16.4, 18.4, 19.7″). The search's best equals the minimum
        // over the allowed asterisms evaluated one by one (relative 1e-12, as above); its
        // stars respect both limits, and the unrestricted best (3 stars) is better or equal, so
        // the limits do cost something here.
        let sys = fixture::system(Reconstructor::Mmse, true);
        let stars = field();
        let sep = fixture::arcsec(20.0);
        let cfg = SearchConfig {
            keepout: fixture::arcsec(0.1),
            max_stars: 8,
            max_ngs: 2,
            min_separation: sep,
        };
        let (want, pick) = brute_force(&sys, &stars, 2, sep);
        let got = sys
            .search_field(&stars, (0.0, 0.0), &cfg, &mut SearchScratch::default())
            .unwrap();
        let tot = got.budget.total_xy();
        assert!((tot - want).abs() <= 1e-12 * want, "{tot} vs {want}");
        let mut chosen: Vec<u32> = got.stars[..got.n_ngs].to_vec();
        chosen.sort();
        assert_eq!(chosen, pick);
        assert!(got.n_ngs <= 2);
        let (free, _) = brute_force(&sys, &stars, 3, 0.0);
        assert!(free < want, "{free} vs {want}");
        // a separation larger than the field leaves single stars only
        let wide = SearchConfig {
            min_separation: fixture::arcsec(100.0),
            ..cfg
        };
        let got = sys
            .search_field(&stars, (0.0, 0.0), &wide, &mut SearchScratch::default())
            .unwrap();
        assert_eq!(got.n_ngs, 1);
        let (want, _) = brute_force(&sys, &stars, 1, 0.0);
        assert!((got.budget.total_xy() - want).abs() <= 1e-12 * want);
        // bad limits are refused by name
        for (bad, key) in [
            (SearchConfig { max_ngs: 0, ..cfg }, "max_ngs"),
            (
                SearchConfig {
                    min_separation: -1e-6,
                    ..cfg
                },
                "min_separation",
            ),
        ] {
            let e = sys
                .search_fields(&stars, &[0, 5], (0.0, 0.0), &bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("invalid {key}")), "{e}");
        }
    }

    /// The fixture with the SNR threshold `per_rate` (one per fixture rate; empty: `SNR_MIN`
    /// at every rate), or with the single rate `only` and no threshold.
    fn with_thresholds(per_rate: &[f64], only: Option<f64>) -> PreparedSystem {
        let mut spec = fixture::spec(Reconstructor::Mmse, false);
        spec.sensor.snr_min_per_rate = per_rate.to_vec();
        if let Some(r) = only {
            spec.control.frame_rates_hz = vec![r];
            spec.sensor.snr_min = 0.0;
        }
        PreparedSystem::prepare(&spec, &crate::cancel::never).unwrap()
    }

    /// Independent SNR of a fixture star with Strehl 1 (no halo) at `rate_hz`: the 1×1 quad
    /// cell reads 4 pixels of 1 e⁻ read noise, no background, F = 1, so SNR = N/√(N + 4) with
    /// N = flux/rate photo-electrons per frame [crate::noise SNR].
    fn snr(flux: f64, rate_hz: f64) -> f64 {
        let n = flux / rate_hz;
        n / (n + 4.0 * fixture::READ_NOISE_E.powi(2)).sqrt()
    }

    #[test]
    fn a_per_rate_threshold_picks_the_rate_and_stars_of_the_brute_force() {
        // Thresholds 3, 3, 12 at 100, 250, 500 Hz. Star B (1e6 e⁻/s: SNR 44.7 at 500 Hz) is
        // usable everywhere; star M (19 800 e⁻/s: SNR 13.9, 8.7, 6.0) passes at 100 and
        // 250 Hz and fails the 500 Hz threshold (margins ≥ 2× on either side, so the
        // decision does not hinge on rounding). Brute force written here: at each rate the
        // stars the closed-form SNR above admits, evaluated by a one-rate system of the same
        // fixture with no threshold; the kernel's chosen rate is the smallest total, its used
        // stars that rate's admitted ones, and its budget that of the one-rate system
        // (relative 1e-12: the same tables and solve, per-rate tables built alone).
        let thr = [3.0, 3.0, 12.0];
        let sys = with_thresholds(&thr, None);
        let stars = [star(-6.0, 9.0, 1e6, 1.0), star(14.0, -3.0, 19_800.0, 1.0)];
        let mut best = (f64::INFINITY, 0, Vec::new());
        for (ri, &rate) in fixture::RATES_HZ.iter().enumerate() {
            let admitted: Vec<usize> = (0..stars.len())
                .filter(|&i| snr(stars[i].flux_e_per_s, rate) >= thr[ri])
                .collect();
            let one = with_thresholds(&[], Some(rate));
            let ast: Vec<Star> = admitted.iter().map(|&i| stars[i]).collect();
            let b = one
                .evaluate(&ast, (0.0, 0.0), &mut Scratch::default(), None)
                .unwrap();
            assert!(b.valid && b.n_used == admitted.len(), "{rate} Hz: {b:?}");
            if b.total_xy() < best.0 {
                best = (b.total_xy(), ri, admitted);
            }
        }
        let (want, want_rate, want_used) = best;
        assert_eq!(want_used.len(), if want_rate == 2 { 1 } else { 2 });
        let design = sys.loop_design(&stars, (0.0, 0.0)).unwrap().unwrap();
        assert_eq!(design.budget.rate, want_rate);
        assert_eq!(design.used, want_used);
        let tot = design.budget.total_xy();
        assert!((tot - want).abs() <= 1e-12 * want, "{tot} vs {want}");
        // the per-star reports at the chosen rate follow that rate's threshold
        let mut rep = Vec::new();
        sys.evaluate(&stars, (0.0, 0.0), &mut Scratch::default(), Some(&mut rep))
            .unwrap();
        let usable: Vec<bool> = rep.iter().map(|r| r.usable).collect();
        let want_flags: Vec<bool> = (0..2).map(|i| want_used.contains(&i)).collect();
        assert_eq!(usable, want_flags);
        // the threshold matters here: with 3 at every rate the answer differs
        let uniform = fixture::system(Reconstructor::Mmse, false)
            .evaluate(&stars, (0.0, 0.0), &mut Scratch::default(), None)
            .unwrap();
        assert_ne!(uniform.total_xy(), tot);
    }

    #[test]
    fn the_search_admits_a_star_usable_only_at_a_fast_rate_with_a_lower_threshold() {
        // Thresholds 20, 20, 2 at 100, 250, 500 Hz: a star of 14 250 e⁻/s has SNR 11.8 at
        // 100 Hz (< 20) but 5.0 at 500 Hz (≥ 2): usable at 500 Hz only, which the slowest-rate
        // screen would miss. Field: that star, one of 3e5 e⁻/s (SNR 54.7 at 100 Hz: usable at
        // every rate), one of 50 e⁻/s (SNR 0.24 at 100 Hz: never). The search's best equals the
        // brute force over every asterism (evaluated one by one, relative 1e-12 as above),
        // and n_usable is the closed-form count (a star is usable if some rate admits it).
        let thr = [20.0, 20.0, 2.0];
        let sys = with_thresholds(&thr, None);
        let stars = vec![
            star(8.0, 8.0, 14_250.0, 1.0),
            star(-20.0, 5.0, 3e5, 1.0),
            star(3.0, -25.0, 50.0, 1.0),
        ];
        let want_usable = stars
            .iter()
            .filter(|s| (0..3).any(|ri| snr(s.flux_e_per_s, fixture::RATES_HZ[ri]) >= thr[ri]))
            .count();
        assert_eq!(want_usable, 2);
        let cfg = SearchConfig {
            keepout: fixture::arcsec(0.1),
            max_stars: 8,
            max_ngs: 3,
            min_separation: 0.0,
        };
        let got = sys
            .search_field(&stars, (0.0, 0.0), &cfg, &mut SearchScratch::default())
            .unwrap();
        assert_eq!((got.n_stars, got.n_usable), (3, want_usable));
        let (want, pick) = brute_force(&sys, &stars, 3, 0.0);
        let tot = got.budget.total_xy();
        assert!((tot - want).abs() <= 1e-12 * want, "{tot} vs {want}");
        let mut chosen: Vec<u32> = got.stars[..got.n_ngs].to_vec();
        chosen.sort();
        assert_eq!(chosen, pick);
        // the fast-only star alone is a valid asterism, at the fastest rate
        let alone = sys
            .evaluate(&stars[..1], (0.0, 0.0), &mut Scratch::default(), None)
            .unwrap();
        assert!(alone.valid && alone.rate == 2, "{alone:?}");
    }

    #[test]
    fn bad_per_rate_thresholds_are_refused_by_name() {
        // one threshold per fixture rate (3), each finite and ≥ 0
        for (thr, want) in [
            (vec![3.0], "invalid snr_min_per_rate = 1 thresholds"),
            (vec![3.0, f64::NAN, 3.0], "invalid snr_min_per_rate[1] = NaN"),
            (vec![3.0, 3.0, -1.0], "invalid snr_min_per_rate[2] = -1"),
        ] {
            let mut spec = fixture::spec(Reconstructor::Mmse, false);
            spec.sensor.snr_min_per_rate = thr;
            let e = PreparedSystem::prepare(&spec, &crate::cancel::never)
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{e}");
        }
    }

    #[test]
    fn keepout_merges_and_an_unusable_field_is_invalid_at_the_open_loop() {
        // Two stars 0.05″ apart with keep-out 0.1″ merge into one of the summed flux; a field
        // of stars at 1 e⁻/s (SNR < 3 at every rate) is invalid with the fixture's open-loop
        // variance, no star chosen.
        let sys = fixture::system(Reconstructor::Mmse, false);
        let cfg = SearchConfig {
            keepout: fixture::arcsec(0.1),
            max_stars: 8,
            max_ngs: 3,
            min_separation: 0.0,
        };
        let mut sc = SearchScratch::default();
        let pair = [star(5.0, 5.0, 1e5, 0.4), star(5.05, 5.0, 3e5, 0.4)];
        let got = sys.search_field(&pair, (0.0, 0.0), &cfg, &mut sc).unwrap();
        assert_eq!((got.n_stars, got.n_ngs, got.stars[0]), (1, 1, 1));
        let merged = star(5.05, 5.0, 4e5, 0.4);
        let alone = sys
            .evaluate(&[merged], (0.0, 0.0), &mut Scratch::default(), None)
            .unwrap();
        assert_eq!(got.budget, alone);
        let faint = [star(10.0, 0.0, 1.0, 0.4), star(-3.0, 7.0, 1.0, 0.4)];
        let got = sys.search_field(&faint, (0.0, 0.0), &cfg, &mut sc).unwrap();
        assert!(!got.budget.valid);
        assert_eq!((got.n_stars, got.n_usable, got.n_ngs), (2, 0, 0));
        assert_eq!(got.stars, [u32::MAX; 4]);
        assert_eq!(got.budget.temporal, [OPEN_LOOP[0][0], OPEN_LOOP[1][0]]);
        assert_eq!(got.budget.total_xy(), 900.0 + 25.0 + 4.0 + 950.0 + 25.0 + 4.0);
    }
}
