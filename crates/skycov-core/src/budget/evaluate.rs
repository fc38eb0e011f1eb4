//! The budget of one asterism: its covariances once, then every candidate frame rate
//! ([`super::rate`]) in order of its best possible residual, keeping the rate with the lowest
//! σ²_x + σ²_y; rates whose residual alone cannot beat the best so far are skipped.

use super::covariances::AsterismCovariances;
use super::horizon::HorizonColumns;
use super::rate::RateBuffers;
use super::star::{check_stars, Star, StarReport};
use super::terms::Budget;
use super::PreparedSystem;
use crate::error::Result;
use crate::noise::SpotResponse;
use crate::tomography::Workspace;

/// Per-thread buffers of the kernel.
#[derive(Default, Clone, Debug)]
pub struct Scratch {
    covariances: AsterismCovariances,
    rate: RateBuffers,
    ws: Workspace,
    /// the reconstructor, 2 × nm
    r: Vec<f64>,
    /// the stars' (radial, tangential) noise responses, shared by the rates
    responses: Vec<[SpotResponse; 2]>,
}

/// At most this many candidate frame rates (checked by [`PreparedSystem::check`]).
pub(super) const MAX_RATES: usize = 64;

impl PreparedSystem {
    /// Budget of one asterism seen from `science` (rad); `reports` (if given) receives the
    /// per-star figures at the chosen rate (or at the slowest rate when invalid).
    pub fn evaluate(
        &self,
        stars: &[Star],
        science: (f64, f64),
        sc: &mut Scratch,
        reports: Option<&mut Vec<StarReport>>,
    ) -> Result<Budget> {
        let out = self
            .evaluate_bounded(stars, science, sc, f64::INFINITY)?
            .unwrap_or_else(|| self.open_loop_budget());
        if let Some(rep) = reports {
            self.star_reports(stars, out.rate, &mut sc.rate.slope, rep);
        }
        Ok(out)
    }

    /// The best budget of one asterism whose total (σ²_x + σ²_y) is below `bound`, or None
    /// (no usable star, no feasible controller, or nothing below the bound). Rates whose
    /// smallest possible residual reaches the bound are not evaluated.
    pub fn evaluate_bounded(
        &self,
        stars: &[Star],
        science: (f64, f64),
        sc: &mut Scratch,
        bound: f64,
    ) -> Result<Option<Budget>> {
        self.evaluate_bounded_with(stars, science, sc, bound, None)
    }

    /// [`PreparedSystem::evaluate_bounded`] with the stars' horizon columns given (`cols`, star-major,
    /// [`crate::covariance::PredictedCrossTable::column_len`] each): the asterism search reads
    /// them once per field star instead of once per asterism.
    pub(crate) fn evaluate_bounded_with(
        &self,
        stars: &[Star],
        science: (f64, f64),
        sc: &mut Scratch,
        bound: f64,
        cols: Option<&[f64]>,
    ) -> Result<Option<Budget>> {
        let (order, nr) = self.rates_by_lower_bound();
        self.evaluate_in_order(stars, science, sc, bound, cols, &order[..nr], self.books_exact())
    }

    /// The budget of one asterism booked with the exact loop-filtered tomography (every rate
    /// tried, as [`PreparedSystem::evaluate`] of a system prepared with "exact"): the asterism
    /// search's report of its chosen asterism under "exact_chosen". None as
    /// [`PreparedSystem::evaluate_bounded`].
    pub(crate) fn evaluate_exact_with(
        &self,
        stars: &[Star],
        science: (f64, f64),
        sc: &mut Scratch,
        cols: Option<&[f64]>,
    ) -> Result<Option<Budget>> {
        let (order, nr) = self.rates_by_lower_bound();
        self.evaluate_in_order(stars, science, sc, f64::INFINITY, cols, &order[..nr], true)
    }

    /// [`PreparedSystem::evaluate_bounded_with`] trying the rates in `order` (that of
    /// [`PreparedSystem::rates_by_lower_bound`]): the batch driver sorts them once per batch, not
    /// once per asterism. `exact`: book the tomography exactly (with the exact tables).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn evaluate_in_order(
        &self,
        stars: &[Star],
        science: (f64, f64),
        sc: &mut Scratch,
        bound: f64,
        cols: Option<&[f64]>,
        order: &[usize],
        exact: bool,
    ) -> Result<Option<Budget>> {
        check_stars(stars)?;
        self.asterism_covariances(stars, science, &mut sc.covariances, cols.is_none(), exact)?;
        // the horizon columns: the caller's, or those just read (or located)
        let hcols = match cols {
            Some(c) => HorizonColumns::Read(c),
            None => sc.covariances.horizon_columns(),
        };
        sc.rate.new_asterism();
        self.star_responses(stars, &mut sc.responses);
        let mut best: Option<Budget> = None;
        let mut best_total = bound;
        for &ri in order {
            if self.rate_lower_bound(ri) >= best_total {
                continue;
            }
            let budget = self.evaluate_rate(
                ri,
                best_total,
                stars,
                &sc.responses,
                science,
                hcols,
                &sc.covariances,
                &mut sc.rate,
                &mut sc.ws,
                &mut sc.r,
            )?;
            // the common-mode terms through the reconstructor left in sc.r (pass 2)
            if let Some(b) = budget.map(|b| self.book_common_mode(b, &sc.r)) {
                let s = b.total_xy();
                if s < best_total {
                    best_total = s;
                    best = Some(b);
                }
            }
        }
        Ok(best)
    }

    /// Smallest possible σ²_x + σ²_y at rate index `ri`: the tables' nodes with the most the
    /// common-mode booking can take off them ([`PreparedSystem::update_bound_shift`]; the
    /// tables' smallest residuals before it is computed), and the telescope jitter added after
    /// the loop (a budget adds tomography and noise to them; the loop-filtered jitter is ≥ 0).
    #[inline]
    pub(super) fn rate_lower_bound(&self, ri: usize) -> f64 {
        let r = self.telescope_jitter.residual;
        let floor = match self.common.rate_floor.get(ri) {
            Some(&f) => f,
            None => self.tables[0].min_residual(ri) + self.tables[1].min_residual(ri),
        };
        floor + (r[0] + r[1])
    }

    /// Rate indices in order of their lower bound, so that a good budget is found early and
    /// rates that cannot beat it are skipped; and how many there are.
    #[inline]
    pub(super) fn rates_by_lower_bound(&self) -> ([usize; MAX_RATES], usize) {
        let mut order = [0; MAX_RATES];
        let nr = self.frame_rates_hz().len().min(MAX_RATES);
        for (i, o) in order.iter_mut().enumerate().take(nr) {
            *o = i;
        }
        order[..nr].sort_by(|&a, &b| {
            self.rate_lower_bound(a)
                .partial_cmp(&self.rate_lower_bound(b))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        (order, nr)
    }
}

/// What the end-to-end Monte Carlo ([`crate::end_to_end`]) takes from the budget of one
/// asterism: the chosen rate and nodes, the used stars, their slope-noise variances and the
/// reconstructor of pass 2 at that rate (the matrix whose error terms the budget reports).
#[derive(Clone, Debug)]
pub struct LoopDesign {
    pub budget: Budget,
    pub rate_hz: f64,
    /// Indices (into the asterism) of the stars used at the chosen rate.
    pub used: Vec<usize>,
    /// Slope-noise variance (rad², the mean of the axes) per star of the asterism at the chosen
    /// rate ...
    pub slope_var: Vec<f64>,
    /// ... and its x/y block [σ_xx, σ_xy, σ_xy, σ_yy] (the star's radial/tangential response
    /// rotated by its position angle, budget/star.rs; σ_xx = σ_yy = slope_var for the analytic
    /// spot).
    pub slope_block: Vec<[f64; 4]>,
    /// Reconstructor, 2 × nm row-major (nm = rows per star × used stars).
    pub reconstructor: Vec<f64>,
}

impl PreparedSystem {
    /// The [`LoopDesign`] of one asterism (None when no rate has a usable star).
    pub fn loop_design(&self, stars: &[Star], science: (f64, f64)) -> Result<Option<LoopDesign>> {
        let mut sc = Scratch::default();
        let b = self.evaluate(stars, science, &mut sc, None)?;
        if !b.valid {
            return Ok(None);
        }
        // the chosen rate again: its pass-2 reconstructor is left in sc.r
        self.asterism_covariances(stars, science, &mut sc.covariances, true, self.books_exact())?;
        let (hcols, hsites) = (sc.covariances.hcols.clone(), sc.covariances.hsites.clone());
        let cols = if hsites.is_empty() {
            HorizonColumns::Read(&hcols)
        } else {
            HorizonColumns::Sites(&hsites)
        };
        sc.rate.new_asterism();
        self.star_responses(stars, &mut sc.responses);
        let again = self.evaluate_rate(
            b.rate,
            f64::INFINITY,
            stars,
            &sc.responses,
            science,
            cols,
            &sc.covariances,
            &mut sc.rate,
            &mut sc.ws,
            &mut sc.r,
        )?;
        debug_assert_eq!(again.map(|x| x.nodes), Some(b.nodes));
        let mut used = Vec::new();
        self.used_stars(&sc.rate.slope, b.rate, &mut used);
        Ok(Some(LoopDesign {
            budget: b,
            rate_hz: self.frame_rates_hz()[b.rate],
            used,
            slope_var: sc.rate.slope.iter().map(|s| s.mean).collect(),
            slope_block: sc.rate.slope.iter().map(|s| s.block()).collect(),
            reconstructor: sc.r.clone(),
        }))
    }
}
