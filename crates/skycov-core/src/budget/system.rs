//! The prepared system of the asterism kernel: covariance table, sensor, controller tables,
//! reconstructor, open-loop variance and (optionally) the loop-horizon table, with its check.

use super::common_mode::{leak_integrals, CommonModes};
use super::evaluate::MAX_RATES;
use super::sensor::{MeasurementModel, Sensor, TiltExtraction};
use super::terms::Budget;
use crate::atmosphere::tilt_mas2_per_m2;
use crate::cancel::Cancel;
use crate::control::{ControllerTable, Mirrors};
use crate::covariance::{CovarianceTable, PredictedCrossTable};
use crate::error::{Error, Result};
use crate::tomography::Reconstructor;

/// Everything the kernel needs, prepared once per system.
#[derive(Clone, Debug)]
pub struct PreparedSystem {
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
    /// ([`crate::control::ControllerTable::with_turbulence_horizon`]). docs/system.md §Loop horizon.
    pub horizon: Option<PredictedCrossTable>,
    /// The exact loop-filtered tomography's weights per controller node (None: the horizon
    /// bookkeeping). docs/system.md §Loop horizon, [`super::loop_filtered`].
    pub loop_filtered: Option<super::LoopFiltered>,
    /// Which evaluations book the exact loop-filtered tomography (with `loop_filtered`): every
    /// one, or the asterism search's chosen asterism only ([`super::TomographyBooking`]).
    pub tomography: super::TomographyBooking,
    /// Temporal prediction: the MMSE estimates the science tilt at the loop horizon instead of
    /// now [seed §4.2; Correia et al. 2015] (needs `horizon` and the MMSE reconstructor).
    pub predict: bool,
    /// The unmodelled telescope jitter of the residual floor (none by default;
    /// [`PreparedSystem::with_telescope_jitter`]).
    pub telescope_jitter: TelescopeJitter,
    /// The disturbances common to every star and the science (wind shake, vibrations, the
    /// loop-filtered telescope jitter): in the MMSE prior, and their leak through the loop per
    /// node ([`super::common_mode`]).
    pub common: CommonModes,
}

/// The unmodelled telescope jitter per axis (mas²) [TIPTOP `jitter_FWHM`: a Gaussian kernel
/// convolved with the final PSF, σ = FWHM/(2√(2 ln 2)) per axis; docs/system.md "Residual
/// floor"], in two forms that add: `residual`, a variance added after the loop (as TIPTOP
/// does), and `filtered[a][node]`, the residual ∫|RTF|²·PSD of a jitter PSD through the
/// controller of each table node (rejected inside the loop's band, amplified above it; empty:
/// none). `open_loop`: what an invalid asterism reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TelescopeJitter {
    pub residual: [f64; 2],
    pub filtered: [Vec<f64>; 2],
    pub open_loop: [f64; 2],
}

/// A jitter PSD for the loop-filtered form: per axis (mas²/Hz on `f_hz`), and the loop it goes
/// through (the controller tables' delay and mirrors).
#[derive(Clone, Copy, Debug)]
pub struct JitterPsd<'a> {
    pub f_hz: &'a [f64],
    pub psd: [&'a [f64]; 2],
    pub delay_frames: f64,
    pub mirrors: Option<Mirrors>,
}

impl PreparedSystem {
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
        if tx.frame_rates_hz.len() > MAX_RATES {
            return Err(Error::invalid(
                "frame_rates_hz",
                format!("{} rates", tx.frame_rates_hz.len()),
                format!("at most {MAX_RATES} candidate frame rates"),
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
        if self.loop_filtered.is_some() && self.horizon.is_none() {
            return Err(Error::invalid(
                "reconstruction.tomography",
                "\"exact\"",
                "the exact loop-filtered tomography needs the horizon table",
            ));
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
        self.sensor.check_thresholds(self.frame_rates_hz().len())?;
        if !(self.sensor.background_e_per_s.is_finite() && self.sensor.background_e_per_s >= 0.0) {
            return Err(Error::invalid(
                "background_e_per_s",
                self.sensor.background_e_per_s,
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }

    /// The system with the telescope jitter of the residual floor: `residual` (mas² per axis,
    /// added after the loop), optionally a PSD through each table node's controller (its
    /// residual per node, the same split as the tables' own components
    /// [`ControllerTable::with_components`]), and `open_loop` (mas² per axis, reported for
    /// invalid asterisms). The controllers stay tuned on [atmosphere, wind shake, vibrations].
    pub fn with_telescope_jitter(
        mut self,
        residual: [f64; 2],
        open_loop: [f64; 2],
        psd: Option<JitterPsd<'_>>,
        cancel: Cancel<'_>,
    ) -> Result<Self> {
        for (name, v) in [("residual", residual), ("open_loop", open_loop)] {
            for (a, x) in v.iter().enumerate() {
                if !(x.is_finite() && *x >= 0.0) {
                    return Err(Error::invalid(
                        format!("telescope_jitter.{name}[{a}]"),
                        x,
                        "a variance in mas², finite and ≥ 0",
                    ));
                }
            }
        }
        let mut filtered = [Vec::new(), Vec::new()];
        // the jitter's common-mode share (none without a PSD): prior and leak integrals
        for a in 0..2 {
            self.common.var_mas2[a][2] = 0.0;
            for l in self.common.leak[a].iter_mut() {
                l[2] = Default::default();
            }
        }
        if let Some(j) = psd {
            for (a, t) in self.tables.iter().enumerate() {
                let pair = [(j.psd[a], j.psd[1 - a])];
                let leak = leak_integrals(t, j.f_hz, &pair, j.delay_frames, j.mirrors, cancel)?;
                self.common.var_mas2[a][2] = crate::psd::integrate(j.f_hz, j.psd[a]);
                for (l, n) in self.common.leak[a].iter_mut().zip(leak) {
                    l[2] = n[0];
                }
                let split = t.clone().with_components_interruptible(
                    j.f_hz,
                    &[j.psd[a].to_vec()],
                    j.delay_frames,
                    j.mirrors,
                    cancel,
                )?;
                let n_nodes = t.frame_rates_hz.len() * t.n_noise;
                // infeasible nodes are NaN and never chosen
                filtered[a] = (0..n_nodes).map(|n| split.component(n, 0)).collect();
            }
        }
        self.telescope_jitter = TelescopeJitter {
            residual,
            filtered,
            open_loop,
        };
        self.update_bound_shift();
        Ok(self)
    }

    pub fn frame_rates_hz(&self) -> &[f64] {
        &self.tables[0].frame_rates_hz
    }
    /// mas² per m² of tip/tilt coefficient (4a/D in mas, squared).
    #[inline]
    pub(super) fn mas2_per_m2(&self) -> f64 {
        tilt_mas2_per_m2(self.diameter_m)
    }

    /// The budget reported for an asterism without usable star: the open-loop variance.
    pub fn open_loop_budget(&self) -> Budget {
        let ol = self.open_loop;
        Budget {
            valid: false,
            rate: 0,
            temporal: [ol[0][0], ol[1][0]],
            windshake: [ol[0][1], ol[1][1]],
            vibration: [ol[0][2], ol[1][2]],
            telescope_jitter: self.telescope_jitter.open_loop,
            ..Budget::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixture::{self, star, DELAY_FRAMES, RATES_HZ};
    use super::super::tests::{design_gain, leak_quadrature};
    use super::super::{Budget, Scratch};
    use super::*;
    use crate::cancel::never;
    use crate::control::Loop;

    /// TIPTOP's HARMONI_MCAO jitter_FWHM 2.53 mas as a one-axis variance: σ = FWHM/(2√(2 ln 2))
    /// (a Gaussian's FWHM), σ² = 1.1544 mas², written out here.
    const SIGMA2_2P53: f64 = (2.53 / 2.354_820_045_030_949) * (2.53 / 2.354_820_045_030_949);

    fn bright(sys: &PreparedSystem) -> Budget {
        sys.evaluate(
            &[star(3.0, -2.0, 1e7, 0.5)],
            (0.0, 0.0),
            &mut Scratch::default(),
            None,
        )
        .unwrap()
    }

    #[test]
    fn residual_jitter_adds_after_the_loop_and_changes_nothing_else() {
        // The residual form is a variance added to each axis after the loop: the jitter term is
        // exactly σ² per axis (1.1544 mas² for 2.53 mas FWHM, 0.3 mas² on y), every other term
        // is the no-floor budget's bit for bit (same rate, same nodes: a constant cannot change
        // the rate choice), and the total grows by exactly σ² per axis (to rounding, 1e-12).
        let sys = fixture::system(Reconstructor::Mmse, false);
        let before = bright(&sys);
        let with = sys
            .clone()
            .with_telescope_jitter([SIGMA2_2P53, 0.3], [SIGMA2_2P53, 0.3], None, &never)
            .unwrap();
        let b = bright(&with);
        assert!((SIGMA2_2P53 - 1.1544).abs() < 1e-4, "{SIGMA2_2P53}");
        assert_eq!(b.telescope_jitter, [SIGMA2_2P53, 0.3]);
        assert_eq!(
            Budget {
                telescope_jitter: [0.0; 2],
                ..b
            },
            before
        );
        for a in 0..2 {
            let d = b.total()[a] - before.total()[a];
            assert!((d - [SIGMA2_2P53, 0.3][a]).abs() < 1e-12 * before.total()[a].max(1.0));
        }
        // an invalid asterism (no usable star) reports the open-loop jitter
        let faint = with
            .evaluate(
                &[star(3.0, 0.0, 1.0, 0.5)],
                (0.0, 0.0),
                &mut Scratch::default(),
                None,
            )
            .unwrap();
        assert!(!faint.valid);
        assert_eq!(faint.telescope_jitter, [SIGMA2_2P53, 0.3]);
    }

    #[test]
    fn filtered_jitter_is_the_chosen_controllers_rejection_of_its_psd() {
        // Independent truth: the chosen node's controller as a `Loop` at the chosen rate, the
        // jitter PSD's residual ∫|1 − G_aa H|²·PSD + G_ab² ∫|H|²·PSD (H = 1 − RTF) by the test's
        // own trapezoid (relative 1e-9: four tabulated integrals against the direct integrand). Two PSDs of ≈ 1 mas² each: a peak at 0.2 Hz, deep inside the loop's band,
        // is rejected below 1e-3 of its variance (measured 3.2e-6 at 500 Hz); a flat PSD over
        // 150–250 Hz, above the bandwidth, is not rejected: ≥ 0.5 of it, overshoot allowed up
        // to 4× (measured 1.83×: amplified, and the rate choice moves to 250 Hz for it).
        let base = fixture::system(Reconstructor::Mmse, false);
        let (f, _) = fixture::spectra();
        let peak: Vec<f64> = f
            .iter()
            .map(|&x| (-0.5 * ((x - 0.2) / 0.02).powi(2)).exp())
            .collect();
        let norm = crate::psd::integrate(&f, &peak);
        let peak: Vec<f64> = peak.iter().map(|p| p / norm).collect();
        let flat: Vec<f64> = f
            .iter()
            .map(|&x| {
                if (150.0..=250.0).contains(&x) {
                    1.0 / 100.0
                } else {
                    0.0
                }
            })
            .collect();
        for (psd, lo, hi) in [(&peak, 0.0, 1e-3), (&flat, 0.5, 4.0)] {
            let j = JitterPsd {
                f_hz: &f,
                psd: [psd, psd],
                delay_frames: DELAY_FRAMES,
                mirrors: None,
            };
            let sys = base
                .clone()
                .with_telescope_jitter([0.0; 2], [1.0; 2], Some(j), &never)
                .unwrap();
            let b = bright(&sys);
            // the jitter moves the telescope: common to the star and the science, it goes
            // through the reconstructor's common-mode gain G (≈ 1 − 1e-4 for this star)
            let g = design_gain(&sys, &[star(3.0, -2.0, 1e7, 0.5)]);
            for a in 0..2 {
                let ctl = sys.tables[a].node_controller(b.nodes[a]).unwrap().clone();
                let lp = Loop::new(ctl, RATES_HZ[b.rate], DELAY_FRAMES, None).unwrap();
                let want = leak_quadrature(&lp, &f, psd, psd, g[a][a], g[a][1 - a]);
                let got = b.telescope_jitter[a];
                assert!(
                    (got - want).abs() <= 1e-9 * want,
                    "axis {a}: {got} vs {want} (G {g:?})"
                );
                let input = crate::psd::integrate(&f, psd);
                assert!(
                    got >= lo * input && got <= hi * input,
                    "axis {a}: {got} of {input}"
                );
            }
        }
    }

    #[test]
    fn bad_jitter_is_refused_by_name() {
        let sys = fixture::system(Reconstructor::Mmse, false);
        let e = sys
            .with_telescope_jitter([-1.0, 0.0], [0.0; 2], None, &never)
            .unwrap_err()
            .to_string();
        assert!(e.contains("invalid telescope_jitter.residual[0] = -1"), "{e}");
    }
}
