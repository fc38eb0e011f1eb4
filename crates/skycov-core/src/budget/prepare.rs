//! The preparation of a system for the asterism kernel, in one call: from a typed
//! [`PrepareSpec`] (atmosphere, telescope, sensor, reconstructor, the loop's controller-table
//! spec, the per-axis disturbances) to a checked [`PreparedSystem`]. The steps, in order:
//! 1. the sensor's measurement model from its slope matrix ([`Sensor::new`]);
//! 2. per axis, the controller table on the total disturbance (atmosphere + wind shake +
//!    vibrations), its residual split over the three components — with loop horizons, the
//!    atmosphere booked at each node's horizon ([`ControllerTable::with_turbulence_horizon`],
//!    docs/system.md §Loop horizon);
//!    and through every node the common-mode integrals of the wind shake and vibrations
//!    ([`super::common_mode`]);
//! 3. the natural-star covariance table of the modes (tip, tilt first) up to the largest
//!    star–star separation of the field [seed §4.1];
//! 4. with loop horizons, the frozen-flow science–star table over the tables' horizons, from
//!    each profile layer's wind ([`layer_wind_mps`], the one home of the wind vector).
//!
//! Independent steps run side by side on rayon (the two axes' tables and step 3; then step 4
//! and the common modes); each is deterministic, so the result is the serial one.

use super::common_mode::{leak_integrals, CommonModes};
use super::loop_filtered::{self, LoopFiltered, TomographyBooking};
use super::sensor::Sensor;
use super::PreparedSystem;
use crate::atmosphere::{Atmosphere, Telescope};
use crate::cancel::Cancel;
use crate::control::tables::TableSpec;
use crate::control::{Controller, ControllerTable, Mirrors};
use crate::covariance::displacement::layer_wind_mps;
use crate::covariance::{CovarianceModel, CovarianceTable, PredictedCrossTable};
use crate::error::{Error, Result};
use crate::noise::Detector;
use crate::tomography::Reconstructor;

/// The low-order sensor: detector and centroider, its dimensionless Zernike-to-slope matrix
/// D_u ((2 n_valid) × n_modes row-major, the covariance table's modes), the background and
/// the SNR threshold of a usable star.
#[derive(Clone, Debug)]
pub struct SensorSpec {
    pub detector: Detector,
    pub slope_matrix: Vec<f64>,
    /// Sky + dark photo-electrons per pixel per second.
    pub background_e_per_s: f64,
    pub snr_min: f64,
    /// The threshold per candidate frame rate (`LoopSpec::frame_rates_hz`' order; empty:
    /// `snr_min` at every rate).
    pub snr_min_per_rate: Vec<f64>,
}

/// What the two axes' controller tables share: the candidate frame rates, the loop (delay,
/// mirrors), the margins and the noise grid (per-frame variances in mas², log-spaced).
#[derive(Clone, Debug)]
pub struct LoopSpec {
    pub frame_rates_hz: Vec<f64>,
    pub delay_frames: f64,
    pub mirrors: Option<Mirrors>,
    pub min_gain_margin_db: f64,
    pub min_phase_margin_deg: f64,
    pub noise_min: f64,
    pub noise_max: f64,
    pub n_noise: usize,
}

/// One axis (tip x or tilt y): the controller kind its table tunes, and its disturbance PSDs
/// (mas²/Hz on [`PrepareSpec::f_hz`]) split as [atmosphere, wind shake, vibrations].
#[derive(Clone, Debug)]
pub struct AxisSpec {
    pub template: Controller,
    pub components: [Vec<f64>; 3],
}

/// Everything a [`PreparedSystem`] is built from.
#[derive(Clone, Debug)]
pub struct PrepareSpec {
    pub atmosphere: Atmosphere,
    pub telescope: Telescope,
    /// Noll modes of the covariance table and of the sensor (tip and tilt first).
    pub modes: Vec<u32>,
    /// Largest star–star separation the covariance table serves (rad).
    pub max_separation_rad: f64,
    pub sensor: SensorSpec,
    pub reconstructor: Reconstructor,
    pub control: LoopSpec,
    /// Frequencies (Hz) of the disturbance PSDs.
    pub f_hz: Vec<f64>,
    /// Tip (x) and tilt (y).
    pub axes: [AxisSpec; 2],
    /// Open-loop variance per axis (mas²) reported for invalid asterisms, split like the
    /// budget: [atmosphere, wind shake, vibrations].
    pub open_loop: [[f64; 3]; 2],
    /// Loop-horizon bookkeeping: tomography assessed at each controller node's loop horizon
    /// through a frozen-flow table (false: at Δt = 0).
    pub horizon: bool,
    /// Temporal prediction by the MMSE (needs `horizon`).
    pub predict: bool,
    /// With `horizon`: the exact loop-filtered tomography or the horizon bookkeeping
    /// ([`super::loop_filtered`]).
    pub tomography: TomographyBooking,
}

/// Component of the disturbance that is frozen-flow turbulence (booked at the loop horizon).
const TURBULENCE: usize = 0;
/// Components common to every direction (the telescope moves): in the MMSE prior and booked
/// through the loop with the reconstructor's common-mode gain.
const WIND_SHAKE: usize = 1;
const VIBRATIONS: usize = 2;

impl PreparedSystem {
    /// Build and check the prepared system of `spec` (seconds: the covariance, controller and
    /// horizon tables); `cancel` is polled by each build ([`crate::cancel::never`] if none).
    pub fn prepare(spec: &PrepareSpec, cancel: Cancel<'_>) -> Result<Self> {
        if spec.predict && !spec.horizon {
            return Err(Error::invalid(
                "reconstruction.prediction",
                "true",
                "temporal prediction needs the loop-horizon table (horizon = true)",
            ));
        }
        // the sensor first: cheap, and a bad slope matrix is reported before seconds of tables
        let (sensor, tilt) = Sensor::new(
            spec.sensor.detector,
            &spec.sensor.slope_matrix,
            spec.modes.len(),
            spec.telescope.diameter_m,
            spec.sensor.background_e_per_s,
            spec.sensor.snr_min,
            spec.sensor.snr_min_per_rate.clone(),
        )?;
        sensor.check_thresholds(spec.control.frame_rates_hz.len())?;
        // the two axes' tables and the covariance table are independent: built side by side
        // (each is deterministic, so the result does not depend on the thread count; errors
        // are reported in the serial order: tip's table, tilt's, the covariance)
        let ((tx, ty), covariance) = rayon::join(
            || rayon::join(|| axis_table(spec, 0, cancel), || axis_table(spec, 1, cancel)),
            || covariance_table(spec, cancel),
        );
        let tables = [tx?, ty?];
        let covariance = covariance?;
        // so are the frozen-flow tables and the common modes, which need the controller tables
        let (frozen, common) = rayon::join(
            || frozen_flow_tables(spec, &covariance, &tables, cancel),
            || common_modes(spec, &sensor, &tables, cancel),
        );
        let (horizon, loop_filtered) = frozen?;
        let common = common?;
        let mut sys = PreparedSystem {
            diameter_m: spec.telescope.diameter_m,
            covariance,
            sensor,
            tables,
            reconstructor: spec.reconstructor,
            tilt,
            open_loop: spec.open_loop,
            horizon,
            loop_filtered,
            tomography: spec.tomography,
            predict: spec.predict,
            telescope_jitter: Default::default(),
            common,
        };
        sys.update_bound_shift();
        sys.check()?;
        Ok(sys)
    }
}

/// Steps 4 and 4b: with loop horizons, the frozen-flow table and (when some evaluation books
/// exactly: "exact", "exact_chosen") the exact bookkeeping from the nodes' impulse responses,
/// whose lags the table must then cover.
fn frozen_flow_tables(
    spec: &PrepareSpec,
    covariance: &CovarianceTable,
    tables: &[ControllerTable; 2],
    cancel: Cancel<'_>,
) -> Result<(Option<PredictedCrossTable>, Option<LoopFiltered>)> {
    if !spec.horizon {
        return Ok((None, None));
    }
    let responses = match spec.tomography.needs_exact_tables() {
        true => Some(loop_filtered::node_responses(
            tables,
            spec.control.delay_frames,
            spec.control.mirrors,
            cancel,
        )?),
        false => None,
    };
    let lags = responses.as_ref().map(loop_filtered::lag_range_s);
    let tab = horizon_table(&spec.atmosphere, covariance, tables, lags, cancel)?;
    let exact = responses.map(|r| LoopFiltered::new(&r, &tab)).transpose()?;
    Ok((Some(tab), exact))
}

/// Step 2b: the wind shake and vibrations as common-mode disturbances ([`super::common_mode`]):
/// their leak integrals through every node of both tables, the tip/tilt signature of the sensor.
fn common_modes(
    spec: &PrepareSpec,
    sensor: &Sensor,
    tables: &[ControllerTable; 2],
    cancel: Cancel<'_>,
) -> Result<CommonModes> {
    let lp = &spec.control;
    let leak = [0, 1].map(|a| {
        let (own, other) = (&spec.axes[a].components, &spec.axes[1 - a].components);
        let pairs = [
            (&own[WIND_SHAKE][..], &other[WIND_SHAKE][..]),
            (&own[VIBRATIONS][..], &other[VIBRATIONS][..]),
        ];
        leak_integrals(
            &tables[a],
            &spec.f_hz,
            &pairs,
            lp.delay_frames,
            lp.mirrors,
            cancel,
        )
    });
    let [x, y] = leak;
    Ok(CommonModes::new(&sensor.model, spec.modes.len(), [x?, y?]))
}

/// Step 3: the natural-star table of the modes (sources at infinity).
fn covariance_table(spec: &PrepareSpec, cancel: Cancel<'_>) -> Result<CovarianceTable> {
    let model = CovarianceModel::new(
        &spec.atmosphere,
        &spec.telescope,
        &spec.modes,
        f64::INFINITY,
        f64::INFINITY,
    )?;
    model.table_interruptible(spec.max_separation_rad, None, cancel)
}

/// Step 2: axis `a`'s controller table on the total disturbance, split over its components.
fn axis_table(spec: &PrepareSpec, a: usize, cancel: Cancel<'_>) -> Result<ControllerTable> {
    let axis = &spec.axes[a];
    let lp = &spec.control;
    let n = spec.f_hz.len();
    for (c, psd) in axis.components.iter().enumerate() {
        if psd.len() != n {
            return Err(Error::invalid(
                format!("axes[{a}].components[{c}]"),
                format!("{} values", psd.len()),
                format!("one per frequency of f_hz ({n})"),
            ));
        }
    }
    // the total in the order atmosphere + wind shake + vibrations
    let [atm, ws, vib] = &axis.components;
    let total: Vec<f64> = (0..n).map(|i| atm[i] + ws[i] + vib[i]).collect();
    let table = ControllerTable::build(
        &TableSpec {
            template: &axis.template,
            f_hz: &spec.f_hz,
            psd: &total,
            frame_rates_hz: &lp.frame_rates_hz,
            delay_frames: lp.delay_frames,
            mirrors: lp.mirrors,
            min_gain_margin_db: lp.min_gain_margin_db,
            min_phase_margin_deg: lp.min_phase_margin_deg,
            noise_min: lp.noise_min,
            noise_max: lp.noise_max,
            n_noise: lp.n_noise,
        },
        cancel,
    )?;
    let comps = axis.components.to_vec();
    if spec.horizon {
        // frozen flow is booked at each node's loop horizon; wind shake and vibrations are not
        // frozen flow
        table.with_turbulence_horizon_interruptible(
            &spec.f_hz,
            &comps,
            TURBULENCE,
            lp.delay_frames,
            lp.mirrors,
            cancel,
        )
    } else {
        table.with_components_interruptible(&spec.f_hz, &comps, lp.delay_frames, lp.mirrors, cancel)
    }
}

/// Step 4: science–star covariances over the horizons of both tables' nodes, from the wind
/// (vx, vy) of every profile layer.
fn horizon_table(
    atm: &Atmosphere,
    covariance: &CovarianceTable,
    tables: &[ControllerTable; 2],
    lags: Option<(f64, f64)>,
    cancel: Cancel<'_>,
) -> Result<PredictedCrossTable> {
    let wind: Vec<(f64, f64)> = atm.layers().iter().map(layer_wind_mps).collect();
    let (ax, bx) = tables[0].horizon_range_s();
    let (ay, by) = tables[1].horizon_range_s();
    let (al, bl) = lags.unwrap_or((0.0, 0.0));
    covariance.model().predicted_cross_table_interruptible(
        &wind,
        ax.min(ay).min(al),
        bx.max(by).max(bl),
        covariance.max_separation(),
        None,
        cancel,
    )
}

#[cfg(test)]
mod tests {
    use super::super::fixture;
    use super::*;
    use crate::cancel::never;

    #[test]
    fn the_horizon_table_carries_each_layers_wind() {
        // Independent truth: the exact frozen-flow block on axis at horizon Δt, displacements
        // v_l Δt written here from the fixture's profile (layer 0: 10 m/s towards +x, layer 1:
        // 20 m/s towards +y). The prepared table interpolates in Δt: 2e-6 of the tip variance
        // (the on-axis bound of covariance::predicted's test). The same block with the two
        // winds exchanged differs by > 1e-3 of the variance, so the check sees the wiring.
        let sys = fixture::system(Reconstructor::Mmse, true);
        let tab = sys.horizon.as_ref().expect("horizon table");
        let (_, dt) = tab.horizon_range_s();
        assert!(dt > 0.01, "a horizon of some frames: {dt} s");
        let model = sys.covariance.model();
        let mut var = [0.0; 4];
        model.block_exact(0.0, 0.0, &mut var).unwrap();
        let exact = |v: [(f64, f64); 2]| {
            let d: Vec<(f64, f64)> = v.iter().map(|w| (w.0 * dt, w.1 * dt)).collect();
            let mut out = [0.0; 4];
            model.block_exact_displaced(&d, &mut out).unwrap();
            out
        };
        let want = exact([(10.0, 0.0), (0.0, 20.0)]);
        let swapped = exact([(0.0, 20.0), (10.0, 0.0)]);
        let mut got = [0.0; 4];
        tab.block(0.0, 0.0, dt, &mut got).unwrap();
        for k in 0..4 {
            let err = (got[k] - want[k]).abs() / var[0];
            assert!(err < 2e-6, "entry {k}: {} vs {} ({err:e})", got[k], want[k]);
        }
        let diff = (0..4).map(|k| (swapped[k] - want[k]).abs()).fold(0.0, f64::max) / var[0];
        assert!(diff > 1e-3, "exchanged winds differ by {diff:e} only");
    }

    #[test]
    fn bad_specs_are_refused_by_name_before_any_table() {
        let err = |spec: &PrepareSpec| PreparedSystem::prepare(spec, &never).unwrap_err().to_string();
        let mut s = fixture::spec(Reconstructor::Mmse, false);
        s.axes[1].components[2].pop();
        assert!(
            err(&s).contains("invalid axes[1].components[2] = 239 values: one per frequency of f_hz (240)"),
            "{}",
            err(&s)
        );
        let mut s = fixture::spec(Reconstructor::Mmse, false);
        s.predict = true;
        assert!(
            err(&s).contains("invalid reconstruction.prediction = true"),
            "{}",
            err(&s)
        );
        let mut s = fixture::spec(Reconstructor::Mmse, false);
        s.sensor.slope_matrix = vec![2.0, 0.0, 0.0];
        assert!(
            err(&s).contains("invalid slope_matrix = 3 values for 2 modes"),
            "{}",
            err(&s)
        );
        // a cancelled preparation stops with "interrupted"
        let stop = || true;
        let s = fixture::spec(Reconstructor::Mmse, true);
        assert_eq!(
            PreparedSystem::prepare(&s, &stop).unwrap_err(),
            crate::cancel::interrupted()
        );
    }
}
