//! Closed-loop tip/tilt jitter budget of one asterism [seed §4.3, §5; Meimon et al. 2010]:
//! σ²(β) = σ²_tomography + σ²_noise + σ²_temporal (+ wind shake, vibrations) per axis, with the
//! frame rate chosen per asterism among the candidates and the controller tuned for the
//! asterism's noise level through prepared [`ControllerTable`]s (one per axis: tip and tilt
//! see different disturbances).
//!
//! Per candidate frame rate:
//! 1. per star: photo-electrons per sub-aperture per frame, slope noise and SNR
//!    ([`crate::noise`]); stars below the SNR threshold are not used at that rate;
//! 2. each used star's tip/tilt estimate (least squares over its valid sub-apertures) has the
//!    noise covariance σ²_η (D/2)² (D_uᵀD_u)⁻¹ (m² of Zernike coefficient; D_u the
//!    dimensionless Zernike-to-slope matrix, slope = (2/D) D_u a); with tip/tilt as the
//!    sensed modes these estimates are sufficient statistics, so the reconstruction runs on a
//!    2K × 2K problem;
//! 3. reconstructor with the measurement noise → per-axis noise σ²_n of the science estimate per
//!    frame → the controller table's choice for σ²_n gives the noise propagation coefficient
//!    NPC; the reconstructor is then recomputed for the loop-filtered noise NPC·Σ_η (the noise
//!    it carries in closed loop [seed §4.3]) and the controller re-chosen for its σ²_n;
//! 4. budget per axis: tomography (seed eq. 14 without noise) + NPC·σ²_n + the controller's
//!    residual on each disturbance component (∫|RTF|²·PSD). With a horizon table the
//!    tomography is assessed against the science tilt at the chosen node's loop horizon τ*
//!    and the atmosphere's residual is ∫|1 − e^{i2πντ*}T|²·PSD (the delay-like lag moved into
//!    the frozen-flow covariance); with prediction the MMSE of pass 2 also estimates the tilt
//!    at that horizon. docs/system.md §Loop horizon.
//!
//! The rate with the lowest σ²_x + σ²_y wins. No rate with a usable star (or with a feasible
//! controller) leaves the asterism invalid, reported with the open-loop (uncorrected) variance.

use crate::atmosphere::RAD_TO_MAS;
use crate::control::ControllerTable;
use crate::covariance::{CovarianceTable, PredictedCrossTable};
use crate::error::{Error, Result};
use crate::noise::{Detector, Spot};
use crate::tomography::{Problem, Reconstructor, StarTilt, Workspace};
use rayon::prelude::*;

/// Low-order sensor of the system.
#[derive(Clone, Debug)]
pub struct Sensor {
    pub detector: Detector,
    /// Number of valid sub-apertures (the flux is shared equally between them).
    pub n_valid: usize,
    /// Background photo-electrons per pixel per second (sky + dark).
    pub background_e_per_s: f64,
    /// Minimum SNR per sub-aperture for a star to be used.
    pub snr_min: f64,
    /// How a star's measurement enters the estimator ([`Sensor::new`]).
    pub model: MeasurementModel,
}

/// Per-star measurement model, per unit slope-noise variance σ² (rad²).
#[derive(Clone, Debug)]
pub enum MeasurementModel {
    /// D_u has full column rank: the star's least-squares modal estimate is a sufficient
    /// statistic, with noise σ² (D/2)² (D_uᵀD_u)⁻¹ (`shape`, n_modes × n_modes).
    Modal { shape: Vec<f64> },
    /// Otherwise (e.g. a 1×1 sensor and coma): the slopes themselves, s = (2/D) D_u a + η,
    /// noise σ² I; `h` is (2/D) D_u (n_slopes × n_modes).
    Slopes { h: Vec<f64>, n_slopes: usize },
}

impl Sensor {
    /// Sensor from its dimensionless Zernike-to-slope matrix `d_u` ((2 n_valid) × n_modes,
    /// rows x-slopes then y-slopes, modes starting with tip and tilt) for a telescope of
    /// diameter `diameter_m`.
    pub fn new(
        detector: Detector,
        d_u: &[f64],
        n_modes: usize,
        diameter_m: f64,
        background_e_per_s: f64,
        snr_min: f64,
    ) -> Result<(Self, TiltExtraction)> {
        if n_modes < 2 || d_u.is_empty() || d_u.len() % n_modes != 0 || (d_u.len() / n_modes) % 2 != 0 {
            return Err(Error::invalid(
                "slope_matrix",
                format!("{} values for {n_modes} modes", d_u.len()),
                "(2 n_valid) × n_modes, n_modes ≥ 2 (tip, tilt first)",
            ));
        }
        let ns = d_u.len() / n_modes;
        let n_valid = ns / 2;
        let k = 0.5 * diameter_m;
        // normal matrix D_uᵀ D_u
        let gram = |cols: usize| -> Vec<f64> {
            let mut g = vec![0.0; cols * cols];
            for i in 0..cols {
                for j in 0..cols {
                    g[i * cols + j] = (0..ns).map(|r| d_u[r * n_modes + i] * d_u[r * n_modes + j]).sum();
                }
            }
            g
        };
        let invert = |g: &[f64], n: usize| -> Option<Vec<f64>> {
            let mut l = g.to_vec();
            let scale = (0..n).map(|i| g[i * n + i]).fold(0.0, f64::max);
            if !crate::tomography::cholesky(&mut l, n) || (0..n).any(|i| l[i * n + i].powi(2) < 1e-10 * scale)
            {
                return None;
            }
            let mut inv = vec![0.0; n * n];
            for i in 0..n {
                inv[i * n + i] = 1.0;
            }
            crate::tomography::cholesky_solve(&l, n, &mut inv, n);
            Some(inv)
        };
        let model = match invert(&gram(n_modes), n_modes) {
            Some(inv) => MeasurementModel::Modal {
                shape: inv.iter().map(|v| v * k * k).collect(),
            },
            None => MeasurementModel::Slopes {
                h: d_u.iter().map(|v| v / k).collect(),
                n_slopes: ns,
            },
        };
        // tip/tilt of a star's own measurement (GLAO average, virtual DM)
        let tt_inv = invert(&gram(2), 2).ok_or_else(|| {
            Error::invalid(
                "slope_matrix",
                "tip/tilt columns",
                "the sensor must see tip and tilt",
            )
        })?;
        let extraction = match &model {
            MeasurementModel::Modal { shape } => {
                let mut e = vec![0.0; 2 * n_modes];
                e[0] = 1.0;
                e[n_modes + 1] = 1.0;
                TiltExtraction {
                    extract: e,
                    tilt_shape: [shape[0], shape[1], shape[n_modes], shape[n_modes + 1]],
                }
            }
            MeasurementModel::Slopes { .. } => {
                // least squares on the tip/tilt columns: â_tt = (D/2)(D_ttᵀD_tt)⁻¹ D_ttᵀ s
                let mut e = vec![0.0; 2 * ns];
                for a in 0..2 {
                    for r in 0..ns {
                        e[a * ns + r] =
                            k * (tt_inv[a * 2] * d_u[r * n_modes] + tt_inv[a * 2 + 1] * d_u[r * n_modes + 1]);
                    }
                }
                TiltExtraction {
                    extract: e,
                    tilt_shape: [
                        tt_inv[0] * k * k,
                        tt_inv[1] * k * k,
                        tt_inv[2] * k * k,
                        tt_inv[3] * k * k,
                    ],
                }
            }
        };
        Ok((
            Sensor {
                detector,
                n_valid,
                background_e_per_s,
                snr_min,
                model,
            },
            extraction,
        ))
    }

    /// Rows of one star's measurement.
    fn rows(&self, n_modes: usize) -> usize {
        match &self.model {
            MeasurementModel::Modal { .. } => n_modes,
            MeasurementModel::Slopes { n_slopes, .. } => *n_slopes,
        }
    }

    /// Axis (0: x, 1: y, 2: neither) of measurement row `r` of a star, for the per-axis
    /// loop-filtered noise.
    fn axis_of(&self, r: usize) -> usize {
        match &self.model {
            MeasurementModel::Modal { .. } => r.min(2),
            MeasurementModel::Slopes { n_slopes, .. } => usize::from(r >= n_slopes / 2),
        }
    }
}

/// The operator taking a star's measurement to its tip/tilt estimate (2 × rows) and that
/// estimate's noise covariance per unit σ².
#[derive(Clone, Debug)]
pub struct TiltExtraction {
    pub extract: Vec<f64>,
    pub tilt_shape: [f64; 4],
}

/// A guide star as the kernel sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Star {
    /// Direction (rad).
    pub x: f64,
    pub y: f64,
    /// Photo-electrons per second over the whole pupil in the sensing band(s).
    pub flux_e_per_s: f64,
    /// Spot at the star's position in the sensing band.
    pub spot: Spot,
}

/// Per-star figures at the chosen frame rate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StarReport {
    pub photons_per_subap_frame: f64,
    pub snr: f64,
    /// Slope noise rms per axis per sub-aperture (rad).
    pub sigma_rad: f64,
    pub usable: bool,
}

/// Budget terms in mas² per axis [x, y].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Budget {
    pub valid: bool,
    /// Index of the chosen frame rate (meaningless when invalid).
    pub rate: usize,
    /// Controller-table nodes chosen per axis.
    pub nodes: [usize; 2],
    /// Loop horizon per axis (s) at which the tomography was assessed (0 without horizons).
    pub horizon_s: [f64; 2],
    pub n_used: usize,
    pub tomography: [f64; 2],
    pub noise: [f64; 2],
    /// Residuals on the disturbance components (atmosphere, wind shake, vibrations).
    pub atmosphere: [f64; 2],
    pub windshake: [f64; 2],
    pub vibration: [f64; 2],
}

impl Budget {
    pub fn total(&self) -> [f64; 2] {
        let mut t = [0.0; 2];
        for a in 0..2 {
            t[a] = self.tomography[a]
                + self.noise[a]
                + self.atmosphere[a]
                + self.windshake[a]
                + self.vibration[a];
        }
        t
    }
}

/// Everything the kernel needs, prepared once per system.
#[derive(Clone, Debug)]
pub struct System {
    pub diameter_m: f64,
    /// Tip/tilt covariance table between natural stars (modes [2, 3]).
    pub covariance: CovarianceTable,
    pub sensor: Sensor,
    /// Controller tables for tip (x) and tilt (y), built on the same frame rates, with the
    /// residual split into components [atmosphere, wind shake, vibrations].
    pub tables: [ControllerTable; 2],
    pub reconstructor: Reconstructor,
    /// Tip/tilt extraction of one star's measurement (from [`Sensor::new`]).
    pub tilt: TiltExtraction,
    /// Uncorrected disturbance variance per axis (mas²) reported for invalid asterisms, split
    /// like the budget: [atmosphere, wind shake, vibrations] per axis.
    pub open_loop: [[f64; 3]; 2],
    /// Science–star covariances with the science tilt a horizon Δt ahead (None: the budget of
    /// a loop without lag bookkeeping, tomography at Δt = 0). With it, each axis's tomography
    /// is assessed at its controller node's loop horizon τ_g / rate, the controller tables
    /// carrying the matching advanced atmosphere component
    /// ([`ControllerTable::with_turbulence_horizon`]). docs/system.md §Loop horizon.
    pub horizon: Option<PredictedCrossTable>,
    /// Temporal prediction: the MMSE estimates the science tilt at the loop horizon instead of
    /// now [seed §4.2; Correia et al. 2015] (needs `horizon` and the MMSE reconstructor).
    pub predict: bool,
}

/// Per-thread buffers of the kernel.
#[derive(Default, Clone, Debug)]
pub struct Scratch {
    ws: Workspace,
    cov: Vec<f64>,
    blk: Vec<f64>,
    c0: Vec<f64>,
    cxx_full: Vec<f64>,
    cyx_full: Vec<f64>,
    cyy: [f64; 4],
    cxx: Vec<f64>,
    cyx: Vec<f64>,
    cyx_pred: Vec<f64>,
    cyx_h: Vec<f64>,
    hcols: Vec<f64>,
    h: Vec<f64>,
    noise: Vec<f64>,
    noise_cl: Vec<f64>,
    r: Vec<f64>,
    used: Vec<usize>,
    slope: Vec<(f64, f64)>,
}

impl System {
    pub fn check(&self) -> Result<()> {
        crate::error::positive("diameter_m", self.diameter_m)?;
        self.sensor.detector.check()?;
        let modes: Vec<u32> = self.covariance.model().modes().iter().map(|m| m.j).collect();
        if modes.len() < 2 || modes[..2] != [2, 3] {
            return Err(Error::invalid(
                "covariance",
                format!("modes {modes:?}"),
                "the asterism kernel needs a natural-star table whose modes start with tip and tilt (Noll 2, 3)",
            ));
        }
        let rows = self.sensor.rows(modes.len());
        let ok = match &self.sensor.model {
            MeasurementModel::Modal { shape } => shape.len() == modes.len() * modes.len(),
            MeasurementModel::Slopes { h, n_slopes } => h.len() == n_slopes * modes.len(),
        };
        if !ok || self.tilt.extract.len() != 2 * rows {
            return Err(Error::invalid(
                "sensor",
                format!("{} modes", modes.len()),
                "the sensor's slope matrix must have the covariance table's modes",
            ));
        }
        if self.sensor.n_valid == 0 {
            return Err(Error::invalid("n_valid", 0, "at least one valid sub-aperture"));
        }
        let [tx, ty] = &self.tables;
        if tx.frame_rates_hz != ty.frame_rates_hz {
            return Err(Error::invalid(
                "tables",
                "tip and tilt",
                "the two controller tables must share their frame rates",
            ));
        }
        if tx.frame_rates_hz.len() > 64 {
            return Err(Error::invalid(
                "frame_rates_hz",
                format!("{} rates", tx.frame_rates_hz.len()),
                "at most 64 candidate frame rates",
            ));
        }
        if tx.n_components != 3 || ty.n_components != 3 {
            return Err(Error::invalid(
                "tables",
                format!("{} / {} components", tx.n_components, ty.n_components),
                "split the controller tables into [atmosphere, wind shake, vibrations]",
            ));
        }
        if let Some(h) = &self.horizon {
            if h.n_modes() != modes.len() {
                return Err(Error::invalid(
                    "horizon",
                    "modes",
                    "the horizon table must have the covariance table's modes",
                ));
            }
            let (lo, hi) = h.horizon_range_s();
            for t in &self.tables {
                let (a, b) = t.horizon_range_s();
                if a < lo - 1e-12 || b > hi + 1e-12 {
                    return Err(Error::invalid(
                        "horizon",
                        format!("[{lo}, {hi}] s"),
                        format!("must cover the controller tables' loop horizons [{a}, {b}] s"),
                    ));
                }
            }
        }
        if self.predict {
            if self.horizon.is_none() {
                return Err(Error::invalid(
                    "reconstruction.prediction",
                    "true",
                    "temporal prediction needs the horizon table",
                ));
            }
            if self.reconstructor != Reconstructor::Mmse {
                return Err(Error::invalid(
                    "reconstruction.prediction",
                    "true",
                    "temporal prediction needs the MMSE reconstructor (the GLAO average and the \
                     virtual DM do not predict)",
                ));
            }
        }
        if !(self.sensor.snr_min.is_finite() && self.sensor.snr_min >= 0.0) {
            return Err(Error::invalid(
                "snr_min",
                self.sensor.snr_min,
                "must be finite and ≥ 0",
            ));
        }
        if !(self.sensor.background_e_per_s.is_finite() && self.sensor.background_e_per_s >= 0.0) {
            return Err(Error::invalid(
                "background_e_per_s",
                self.sensor.background_e_per_s,
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }

    pub fn frame_rates_hz(&self) -> &[f64] {
        &self.tables[0].frame_rates_hz
    }

    fn mas2_per_m2(&self) -> f64 {
        let k = 4.0 / self.diameter_m * RAD_TO_MAS;
        k * k
    }

    /// Slope noise of every star at frame rate `rate_hz`.
    fn star_noise(&self, stars: &[Star], rate_hz: f64, out: &mut Vec<(f64, f64)>) {
        out.clear();
        let s = &self.sensor;
        let bg = s.background_e_per_s / rate_hz;
        for st in stars {
            let nph = st.flux_e_per_s / (rate_hz * s.n_valid as f64);
            let n = s.detector.slope_noise(nph, bg, &st.spot);
            out.push((n.var, n.snr));
        }
    }

    /// Whether a star reaches the SNR threshold at `rate_hz`.
    pub fn usable_at(&self, star: &Star, rate_hz: f64) -> bool {
        let s = &self.sensor;
        let nph = star.flux_e_per_s / (rate_hz * s.n_valid as f64);
        let snr = s
            .detector
            .slope_noise(nph, s.background_e_per_s / rate_hz, &star.spot)
            .snr;
        snr >= s.snr_min && snr > 0.0
    }

    /// The budget reported for an asterism without usable star: the open-loop variance.
    pub fn open_loop_budget(&self) -> Budget {
        let ol = self.open_loop;
        Budget {
            valid: false,
            rate: 0,
            atmosphere: [ol[0][0], ol[1][0]],
            windshake: [ol[0][1], ol[1][1]],
            vibration: [ol[0][2], ol[1][2]],
            ..Budget::default()
        }
    }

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
            let rate = self.frame_rates_hz()[out.rate];
            let mut slope = std::mem::take(&mut sc.slope);
            self.star_noise(stars, rate, &mut slope);
            rep.clear();
            for (st, &(var, snr)) in stars.iter().zip(&slope) {
                rep.push(StarReport {
                    photons_per_subap_frame: st.flux_e_per_s / (rate * self.sensor.n_valid as f64),
                    snr,
                    sigma_rad: var.sqrt(),
                    usable: snr >= self.sensor.snr_min && snr > 0.0,
                });
            }
            sc.slope = slope;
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

    /// [`System::evaluate_bounded`] with the stars' horizon columns given (`cols`, star-major,
    /// [`PredictedCrossTable::column_len`] each): the asterism search reads them once per
    /// field star instead of once per asterism.
    pub(crate) fn evaluate_bounded_with(
        &self,
        stars: &[Star],
        science: (f64, f64),
        sc: &mut Scratch,
        bound: f64,
        cols: Option<&[f64]>,
    ) -> Result<Option<Budget>> {
        for (i, st) in stars.iter().enumerate() {
            if !(st.x.is_finite() && st.y.is_finite()) {
                return Err(Error::invalid(
                    format!("stars[{i}] position"),
                    format!("({}, {})", st.x, st.y),
                    "must be finite",
                ));
            }
            if !(st.flux_e_per_s.is_finite() && st.flux_e_per_s >= 0.0) {
                return Err(Error::invalid(
                    format!("stars[{i}] flux_e_per_s"),
                    st.flux_e_per_s,
                    "must be finite and ≥ 0 (a NaN magnitude gives no flux)",
                ));
            }
            let sp = &st.spot;
            if !(sp.strehl.is_finite()
                && (0.0..=1.0).contains(&sp.strehl)
                && sp.core_fwhm > 0.0
                && sp.halo_fwhm > 0.0
                && sp.core_fwhm.is_finite()
                && sp.halo_fwhm.is_finite())
            {
                return Err(Error::invalid(
                    format!("stars[{i}] spot"),
                    format!("{sp:?}"),
                    "Strehl in [0, 1] and finite FWHMs > 0",
                ));
            }
        }
        let k = stars.len();
        let m2 = self.mas2_per_m2();
        let nmod = self.covariance.model().n_modes();
        // covariances of all stars once: Σ_xx (K nmod)², Σ_yx (2 × K nmod), Σ_yy (tip/tilt)
        let nx = nmod * k;
        sc.cov.resize(self.covariance.model().scratch_len(), 0.0);
        sc.blk.resize(nmod * nmod, 0.0);
        sc.c0.resize(nmod * nmod, 0.0);
        sc.cxx_full.resize(nx * nx, 0.0);
        sc.cyx_full.resize(2 * nx, 0.0);
        self.covariance.block(0.0, 0.0, &mut sc.c0, &mut sc.cov)?;
        sc.cyy = [sc.c0[0], sc.c0[1], sc.c0[nmod], sc.c0[nmod + 1]];
        for i in 0..k {
            for j in i..k {
                if i == j {
                    sc.blk.copy_from_slice(&sc.c0);
                } else {
                    self.covariance.block(
                        stars[j].x - stars[i].x,
                        stars[j].y - stars[i].y,
                        &mut sc.blk,
                        &mut sc.cov,
                    )?;
                }
                for r in 0..nmod {
                    for c in 0..nmod {
                        let v = sc.blk[r * nmod + c];
                        sc.cxx_full[(nmod * i + r) * nx + nmod * j + c] = v;
                        sc.cxx_full[(nmod * j + c) * nx + nmod * i + r] = v;
                    }
                }
            }
            self.covariance.block(
                stars[i].x - science.0,
                stars[i].y - science.1,
                &mut sc.blk,
                &mut sc.cov,
            )?;
            for r in 0..2 {
                for c in 0..nmod {
                    sc.cyx_full[r * nx + nmod * i + c] = sc.blk[r * nmod + c];
                }
            }
        }
        if let (Some(tab), None) = (&self.horizon, cols) {
            // every star's science covariances over the horizons, read once per asterism
            let len = tab.column_len();
            sc.hcols.resize(k * len, 0.0);
            for (i, st) in stars.iter().enumerate() {
                tab.column(
                    st.x - science.0,
                    st.y - science.1,
                    &mut sc.hcols[i * len..(i + 1) * len],
                )?;
            }
        }
        // the horizon columns: the caller's, or those just read
        let hcols: &[f64] = cols.unwrap_or(&sc.hcols);
        let rates = self.frame_rates_hz();
        let rows = self.sensor.rows(nmod);
        let mut best: Option<Budget> = None;
        let mut best_total = bound;
        // rates in order of their best possible residual, so that a good budget is found
        // early and rates that cannot beat it are skipped (their residual alone is too large)
        let lower = |ri: usize| self.tables[0].min_residual(ri) + self.tables[1].min_residual(ri);
        let mut order: [usize; 64] = [0; 64];
        let nr = rates.len().min(64);
        for (i, o) in order.iter_mut().enumerate().take(nr) {
            *o = i;
        }
        order[..nr].sort_by(|&a, &b| {
            lower(a)
                .partial_cmp(&lower(b))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        for &ri in &order[..nr] {
            if lower(ri) >= best_total {
                continue;
            }
            let rate = rates[ri];
            let mut slope = std::mem::take(&mut sc.slope);
            self.star_noise(stars, rate, &mut slope);
            sc.used.clear();
            for (i, &(_, snr)) in slope.iter().enumerate() {
                if snr >= self.sensor.snr_min && snr > 0.0 {
                    sc.used.push(i);
                }
            }
            let ku = sc.used.len();
            if ku == 0 {
                sc.slope = slope;
                continue;
            }
            let n = nmod * ku;
            let nm = rows * ku;
            sc.cxx.resize(n * n, 0.0);
            sc.cyx.resize(2 * n, 0.0);
            sc.noise.clear();
            sc.noise.resize(nm * nm, 0.0);
            for (a, &i) in sc.used.iter().enumerate() {
                for (b, &j) in sc.used.iter().enumerate() {
                    for r in 0..nmod {
                        for c in 0..nmod {
                            sc.cxx[(nmod * a + r) * n + nmod * b + c] =
                                sc.cxx_full[(nmod * i + r) * nx + nmod * j + c];
                        }
                    }
                }
                for r in 0..2 {
                    for c in 0..nmod {
                        sc.cyx[r * n + nmod * a + c] = sc.cyx_full[r * nx + nmod * i + c];
                    }
                }
                let var = slope[i].0;
                match &self.sensor.model {
                    MeasurementModel::Modal { shape } => {
                        for r in 0..nmod {
                            for c in 0..nmod {
                                sc.noise[(nmod * a + r) * nm + nmod * a + c] = var * shape[r * nmod + c];
                            }
                        }
                    }
                    MeasurementModel::Slopes { .. } => {
                        for r in 0..rows {
                            sc.noise[(rows * a + r) * nm + rows * a + r] = var;
                        }
                    }
                }
            }
            let has_h = if let MeasurementModel::Slopes { h, n_slopes } = &self.sensor.model {
                // block-diagonal H = diag((2/D) D_u) over the used stars
                sc.h.clear();
                sc.h.resize(nm * n, 0.0);
                for a in 0..ku {
                    for r in 0..*n_slopes {
                        for c in 0..nmod {
                            sc.h[(rows * a + r) * n + nmod * a + c] = h[r * nmod + c];
                        }
                    }
                }
                true
            } else {
                false
            };
            sc.slope = slope;
            // pass 1: open-loop noise → controller choice → NPC per axis
            let p1 = Problem {
                nx: n,
                nm,
                cxx: &sc.cxx,
                cyx: &sc.cyx,
                cyy: &sc.cyy,
                h: if has_h { Some(&sc.h) } else { None },
                noise: &sc.noise,
            };
            let mut r = std::mem::take(&mut sc.r);
            let t1 = self.reconstruct(&p1, &sc.used, stars, science, &mut sc.ws, &mut r, &sc.slope)?;
            let mut npc = [0.0; 2];
            let mut nodes1 = [0usize; 2];
            let mut feasible = true;
            for a in 0..2 {
                let node = self.tables[a].select(ri, t1.noise[a] * m2);
                let (res, p) = self.tables[a].node(node);
                feasible &= res.is_finite() && p.is_finite();
                npc[a] = p;
                nodes1[a] = node;
            }
            if !feasible {
                sc.r = r;
                continue;
            }
            // pass 2: reconstructor for the loop-filtered noise NPC·Σ_η (per axis; rows of
            // neither axis, the higher modes, take the mean NPC)
            let npc_of = |row: usize| -> f64 {
                match self.sensor.axis_of(row % rows) {
                    0 => npc[0],
                    1 => npc[1],
                    _ => 0.5 * (npc[0] + npc[1]),
                }
            };
            sc.noise_cl.clear();
            sc.noise_cl.extend_from_slice(&sc.noise);
            for row in 0..nm {
                for col in 0..nm {
                    sc.noise_cl[row * nm + col] *= (npc_of(row) * npc_of(col)).sqrt();
                }
            }
            // loop horizon of a node on axis a, seconds
            let dt_of = |a: usize, node: usize| self.tables[a].horizon_frames(node) / rate;
            let p2 = match (&self.horizon, self.predict) {
                (Some(tab), true) => {
                    // temporal prediction: estimate the science tilt at pass 1's horizons
                    let dts = [dt_of(0, nodes1[0]), dt_of(1, nodes1[1])];
                    horizon_cyx(tab, hcols, &sc.used, dts, nmod, &mut sc.cyx_pred)?;
                    Problem {
                        noise: &sc.noise_cl,
                        cyx: &sc.cyx_pred,
                        ..p1
                    }
                }
                _ => Problem {
                    noise: &sc.noise_cl,
                    ..p1
                },
            };
            self.reconstruct(&p2, &sc.used, stars, science, &mut sc.ws, &mut r, &sc.slope)?;
            // p1 and p2 differ only by their noise and target: the projection in ws serves both
            let t = p1.terms_with_projection(&r, &sc.ws);
            let mut nodes = [0usize; 2];
            for a in 0..2 {
                nodes[a] = self.tables[a].select(ri, t.noise[a] * m2);
            }
            // the tomography is assessed against the science tilt at each axis's loop horizon
            let aniso = match &self.horizon {
                Some(tab) => {
                    let dts = [dt_of(0, nodes[0]), dt_of(1, nodes[1])];
                    if dts.iter().all(|d| d.is_finite()) {
                        horizon_cyx(tab, hcols, &sc.used, dts, nmod, &mut sc.cyx_h)?;
                        p1.terms_against(&r, &sc.ws, &sc.cyx_h, &t).aniso
                    } else {
                        [f64::NAN; 2]
                    }
                }
                None => t.aniso,
            };
            sc.r = r;
            let mut b = Budget {
                valid: true,
                rate: ri,
                n_used: ku,
                ..Budget::default()
            };
            for (a, &node) in nodes.iter().enumerate() {
                let s2 = t.noise[a] * m2;
                let (res, p) = self.tables[a].node(node);
                if !(res.is_finite() && p.is_finite() && aniso[a].is_finite()) {
                    feasible = false;
                    break;
                }
                b.nodes[a] = node;
                b.horizon_s[a] = dt_of(a, node);
                b.tomography[a] = aniso[a].max(0.0) * m2;
                b.noise[a] = p * s2;
                b.atmosphere[a] = self.tables[a].component(node, 0);
                b.windshake[a] = self.tables[a].component(node, 1);
                b.vibration[a] = self.tables[a].component(node, 2);
            }
            if !feasible {
                continue;
            }
            let tot = b.total();
            let s = tot[0] + tot[1];
            if s < best_total {
                best_total = s;
                best = Some(b);
            }
        }
        Ok(best)
    }

    /// Reconstructor of the configured kind into `r`; returns its error terms on `p`.
    /// `slope[i].0` is star i's slope-noise variance (for the tip/tilt noise of the GLAO and
    /// virtual-DM weights).
    #[allow(clippy::too_many_arguments)]
    fn reconstruct(
        &self,
        p: &Problem,
        used: &[usize],
        stars: &[Star],
        science: (f64, f64),
        ws: &mut Workspace,
        r: &mut Vec<f64>,
        slope: &[(f64, f64)],
    ) -> Result<crate::tomography::ErrorTerms> {
        match self.reconstructor {
            Reconstructor::Mmse => {
                let t = p.mmse_terms(ws)?;
                r.clear();
                r.extend_from_slice(&ws.r[..2 * p.nm]);
                Ok(t)
            }
            kind => {
                let sh = self.tilt.tilt_shape;
                // loop-filtered runs scale the noise: read the scale off the problem's noise
                let rows = self.tilt.extract.len() / 2;
                let tilts: Vec<StarTilt> = used
                    .iter()
                    .enumerate()
                    .map(|(a, &i)| {
                        let v = slope[i].0;
                        let d0 = p.noise[(rows * a) * p.nm + rows * a];
                        let base = match &self.sensor.model {
                            MeasurementModel::Modal { shape } => v * shape[0],
                            MeasurementModel::Slopes { .. } => v,
                        };
                        let scale = if base > 0.0 { d0 / base } else { 1.0 };
                        StarTilt {
                            dir: (stars[i].x, stars[i].y),
                            extract: &self.tilt.extract,
                            tilt_noise: [
                                v * sh[0] * scale,
                                v * sh[1] * scale,
                                v * sh[2] * scale,
                                v * sh[3] * scale,
                            ],
                        }
                    })
                    .collect();
                crate::tomography::tilt_reconstructor(kind, &tilts, science, 0.5 * self.diameter_m, r)?;
                p.assess(r, ws)
            }
        }
    }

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
                    self.evaluate(buf, sci, sc, None)
                },
            )
            .collect()
    }
}

/// Σ_yx (2 × K·nmod) of the used stars with the science tip at horizon `dt_s[0]` and the
/// science tilt at `dt_s[1]`, from each star's horizon column (`cols`, star-major).
fn horizon_cyx(
    tab: &PredictedCrossTable,
    cols: &[f64],
    used: &[usize],
    dt_s: [f64; 2],
    nmod: usize,
    out: &mut Vec<f64>,
) -> Result<()> {
    let n = nmod * used.len();
    let len = tab.column_len();
    out.clear();
    out.resize(2 * n, 0.0);
    for (a, &i) in used.iter().enumerate() {
        for r in 0..2 {
            tab.row_from_column(
                &cols[i * len..(i + 1) * len],
                dt_s[r],
                r,
                &mut out[r * n + nmod * a..r * n + nmod * (a + 1)],
            )?;
        }
    }
    Ok(())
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
