//! The closed tip/tilt loop frame by frame, on the budget's own design of the asterism
//! ([`PreparedSystem::loop_design`]: the chosen rate, the used stars, the pass-2 reconstructor R
//! and each axis's controller-table node) with everything else measured, not modelled:
//!
//! 1. turbulence: the science and used stars' Noll tip/tilt on the layer screens
//!    ([`Turbulence`]) at `sub_steps` instants per frame (the midpoints (j + ½)T/m; by default
//!    [`auto_sub_steps`]: ≈ 12 800 instants per second, at most 64 per frame);
//! 2. wind shake and vibrations: random-phase realisations of the per-axis PSDs of the spec
//!    (`psd::timeseries`) at the same instants, common to every direction (they move the
//!    telescope);
//! 3. per axis the loop's correction, mirrors included
//!    ([`crate::control::closed_loop::LoopStepper`]): its frame average c̄_k for the sensor and
//!    its continuous value c(t) at the instants (the exact intersample response of the mirrors'
//!    state-space); each used star's measured residual m_i = sensor(φ̄_i − c̄_k), φ̄ the frame
//!    average of the instants (the sensor integrates); the reconstruction in pseudo-open loop
//!    ŷ = R (m + c̄_k 1) — the real-time computer adds back the correction it applied (assumed
//!    known exactly), so the MMSE acts on the open-loop statistics it was built for
//!    [Ellerbroek & Vogel 2003; seed §4.3] — and the controller of the node driven by ŷ;
//! 4. the science residual φ_sci(t) + shake(t) − c(t) per axis, its mean square over the frame
//!    (1/T)∫(φ − c)² = ⟨φ²⟩ − 2⟨φc⟩ + (1/T)∫c², the disturbance and the cross term from the
//!    instants, (1/T)∫c² exactly from the mirrors' state (M4 rings within a 100 Hz frame: 4
//!    instants alone would overstate the noise by 15 %), accumulated after a burn-in: the time
//!    average of the continuous residual the science camera integrates, the quantity of the
//!    budget (docs/controllers.md §Noise propagation).
//!
//! Terms are isolated by switching the inputs off with the same design and random streams
//! (turbulence, noise, wind shake, vibrations); the mean square per axis carries its standard
//! error from batch means (contiguous batches much longer than the loop's correlation time).

use super::sensor::{GaussianSensor, TiltSensor};
use super::tilt::Turbulence;
use crate::atmosphere::RAD_TO_MAS;
use crate::budget::{Budget, LoopDesign, MeasurementModel, PrepareSpec, PreparedSystem, Star};
use crate::cancel::{poll, Cancel};
use crate::control::Loop;
use crate::error::{Error, Result};
use crate::math::rng::{mix64, SplitMix64};

/// Most frames of one run (burn-in included): 10⁷ (5.6 h at 500 Hz).
pub const MAX_FRAMES: usize = 10_000_000;
/// Most instants of one run (frames × sub_steps): the wind-shake series is drawn at twice
/// that rate (2²⁵: a 1 GiB FFT buffer).
pub const MAX_INSTANTS: usize = 1 << 25;
/// Most instants per frame: the stepper's (its continuous correction at each instant).
pub const MAX_SUB_STEPS: usize = crate::control::closed_loop::MAX_INSTANTS;
/// Instants per second of simulated time by default. The residual's mean square mixes the
/// instants' quadrature of ⟨φ²⟩ − 2⟨φc⟩ with the exact (1/T)∫c²: where the loop rejects a
/// large slow disturbance deeply (173 mas of wind shake on y, residual a few mas²), the
/// quadrature's error of the cross term is not small against the residual. Measured
/// (HARMONI, seed 1, 20 s, wind shake alone, y): the double stage at 200 Hz gives 3.68 / 2.03 /
/// 1.965 mas² at 4 / 8 / 16 instants per frame against the budget's 1.961; LQG-AR2 at 800 Hz
/// 0.01445 / 0.01234 / 0.01221 (seed 2: 0.0200 / 0.0159 / 0.0156); the integrator, whose
/// residual is not a deep rejection, moves by < 0.3 %. 12 800 /s (16 per 800 Hz frame, 64 per
/// 200 Hz frame, 64 — the most — from 200 Hz down) is twice the spacing at which both had
/// converged to ≈ 1 %.
pub const INSTANTS_PER_SECOND: f64 = 12_800.0;

/// The default instants per frame at `rate_hz`: [`INSTANTS_PER_SECOND`] / rate, rounded up,
/// in [4, [`MAX_SUB_STEPS`]].
pub fn auto_sub_steps(rate_hz: f64) -> usize {
    let n = (INSTANTS_PER_SECOND / rate_hz).ceil();
    if n.is_finite() && n >= 4.0 {
        (n as usize).min(MAX_SUB_STEPS)
    } else {
        4
    }
}

/// Which inputs of the loop are on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Terms {
    pub turbulence: bool,
    pub noise: bool,
    pub windshake: bool,
    pub vibration: bool,
}

impl Terms {
    pub const ALL: Terms = Terms {
        turbulence: true,
        noise: true,
        windshake: true,
        vibration: true,
    };
}

/// A run: its length, seed, inputs and sampling.
#[derive(Clone, Copy, Debug)]
pub struct SimConfig {
    /// Simulated time after the burn-in (s).
    pub duration_s: f64,
    pub burn_in_s: f64,
    pub seed: u64,
    pub terms: Terms,
    /// Instants per frame, in [4, [`MAX_SUB_STEPS`]]: averaged by the sensor, sampled for the
    /// science; None: [`auto_sub_steps`] at the design's rate.
    pub sub_steps: Option<usize>,
    /// Pupil sampling of the screens (pixels across D), in [8, 64].
    pub pupil_px: usize,
    /// Batches of the batch-means standard error, in [2, 1000].
    pub n_batches: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            duration_s: 10.0,
            burn_in_s: 0.2,
            seed: 1,
            terms: Terms::ALL,
            sub_steps: None,
            pupil_px: 32,
            n_batches: 20,
        }
    }
}

/// Result of one run (variances in mas² per axis [x, y]).
#[derive(Clone, Debug)]
pub struct SimResult {
    /// The analytic budget of the same asterism (its design drives the run).
    pub budget: Budget,
    pub rate_hz: f64,
    pub used: Vec<usize>,
    /// Frames accumulated (after the burn-in).
    pub n_frames: usize,
    /// Instants per frame the run sampled (the config's, or [`auto_sub_steps`]).
    pub sub_steps: usize,
    /// Mean-square science residual and its batch-means standard error.
    pub mean_square: [f64; 2],
    pub std_error: [f64; 2],
    /// Mean square of the science disturbance (open loop) and of the reconstruction error
    /// φ_sci − R φ_stars (no noise, no loop) over the same frames.
    pub open_loop: [f64; 2],
    pub reconstruction: [f64; 2],
    /// Mean square of the reconstructed tilt's measurement noise R (m − m_true) per frame: the
    /// σ²_n the loop propagates.
    pub estimate_noise: [f64; 2],
    /// The reconstructor's gain on a tilt common to every star, G[a][b] = Σ_i R[a, (i, b)]
    /// ([xx, xy, yx, yy]): what the loop sees of the wind shake and vibrations (I for the GLAO
    /// average; an MMSE shrinks towards its atmospheric prior and, off axis, mixes the axes).
    pub common_gain: [f64; 4],
}

/// Run the loop of one asterism with the budget's noise model ([`GaussianSensor`]); `spec` is
/// the spec `sys` was prepared from (its loop, atmosphere and disturbance PSDs). `Ok(None)`
/// when the budget finds no usable star (nothing to close the loop on).
pub fn simulate_asterism(
    spec: &PrepareSpec,
    sys: &PreparedSystem,
    stars: &[Star],
    science: (f64, f64),
    cfg: &SimConfig,
    cancel: Cancel<'_>,
) -> Result<Option<SimResult>> {
    let Some(design) = sys.loop_design(stars, science)? else {
        return Ok(None);
    };
    // without noise the sensor still draws its normals: the other streams stay the same
    let mut sensor = if cfg.terms.noise {
        GaussianSensor::from_design(sys, &design)?
    } else {
        GaussianSensor::new(&vec![[0.0; 4]; stars.len()])?
    };
    simulate_with_sensor(spec, sys, &design, stars, science, cfg, &mut sensor, cancel).map(Some)
}

/// The run's frames, burn-in frames and instants per frame, or an error naming the field.
fn check_config(cfg: &SimConfig, rate_hz: f64) -> Result<(usize, usize, usize)> {
    let ok = |v: f64| v.is_finite() && v >= 0.0;
    if !(ok(cfg.duration_s) && cfg.duration_s > 0.0) {
        return Err(Error::invalid(
            "duration_s",
            cfg.duration_s,
            "finite and > 0 (seconds)",
        ));
    }
    if !ok(cfg.burn_in_s) {
        return Err(Error::invalid(
            "burn_in_s",
            cfg.burn_in_s,
            "finite and ≥ 0 (seconds)",
        ));
    }
    let ns = cfg.sub_steps.unwrap_or_else(|| auto_sub_steps(rate_hz));
    if !(4..=MAX_SUB_STEPS).contains(&ns) {
        return Err(Error::invalid(
            "sub_steps",
            ns,
            format!(
                "instants per frame in [4, {MAX_SUB_STEPS}] (the sensor's average and the science residual's samples), or none: {} at {rate_hz} Hz",
                auto_sub_steps(rate_hz)
            ),
        ));
    }
    if !(2..=1000).contains(&cfg.n_batches) {
        return Err(Error::invalid("n_batches", cfg.n_batches, "in [2, 1000]"));
    }
    let frames = (cfg.duration_s * rate_hz).round();
    let burn = (cfg.burn_in_s * rate_hz).round();
    if frames + burn > MAX_FRAMES as f64 {
        return Err(Error::invalid(
            "duration_s",
            cfg.duration_s,
            format!("at {rate_hz} Hz at most {MAX_FRAMES} frames (burn-in included)"),
        ));
    }
    let (frames, burn) = (frames as usize, burn as usize);
    if (frames + burn) * ns > MAX_INSTANTS {
        return Err(Error::invalid(
            "duration_s",
            cfg.duration_s,
            format!("at {rate_hz} Hz with {ns} instants per frame at most {MAX_INSTANTS} instants (burn-in included)"),
        ));
    }
    if frames < 10 * cfg.n_batches {
        return Err(Error::invalid(
            "duration_s",
            cfg.duration_s,
            format!(
                "{frames} frames at {rate_hz} Hz: at least 10 per batch ({} batches)",
                cfg.n_batches
            ),
        ));
    }
    Ok((frames, burn, ns))
}

/// Wind shake (component 1) and vibrations (2) of axis `a` sampled at `rate` (twice the
/// instants' rate: the odd samples are the instants, the sub-interval midpoints), in rad.
fn shake_series(
    spec: &PrepareSpec,
    a: usize,
    comp: usize,
    rate: f64,
    n: usize,
    seed: u64,
) -> Result<Vec<f64>> {
    let npow = n.next_power_of_two().max(2);
    let key = mix64(seed ^ mix64(0x5eed_0000 + (a * 4 + comp) as u64));
    let s = crate::psd::timeseries(&spec.f_hz, &spec.axes[a].components[comp], rate, npow, key, false)?;
    Ok(s[..n].iter().map(|v| v / RAD_TO_MAS).collect())
}

/// [`simulate_asterism`] with any [`TiltSensor`] and a given design.
#[allow(clippy::too_many_arguments)]
pub fn simulate_with_sensor(
    spec: &PrepareSpec,
    sys: &PreparedSystem,
    design: &LoopDesign,
    stars: &[Star],
    science: (f64, f64),
    cfg: &SimConfig,
    sensor: &mut dyn TiltSensor,
    cancel: Cancel<'_>,
) -> Result<SimResult> {
    if sys.covariance.model().n_modes() != 2 || !matches!(sys.sensor.model, MeasurementModel::Modal { .. }) {
        return Err(Error::invalid(
            "reconstruction.n_modes",
            sys.covariance.model().n_modes(),
            "the end-to-end loop measures tip and tilt only: n_modes = 3 (Noll 2, 3) with a sensor resolving both",
        ));
    }
    let rate = design.rate_hz;
    let (frames, burn, ns) = check_config(cfg, rate)?;
    let total = frames + burn;
    let ku = design.used.len();
    let r = &design.reconstructor;
    if r.len() != 4 * ku {
        return Err(Error::invalid(
            "reconstructor",
            r.len(),
            format!("2 × {} values", 2 * ku),
        ));
    }
    // the controller of each axis's node, in the loop the tables were built for
    let mut steppers = Vec::with_capacity(2);
    for a in 0..2 {
        let c = sys.tables[a]
            .node_controller(design.budget.nodes[a])
            .ok_or_else(|| Error::invalid("controller node", design.budget.nodes[a], "a feasible node"))?;
        let lp = Loop::new(c.clone(), rate, spec.control.delay_frames, spec.control.mirrors)?;
        steppers.push(lp.stepper_with_instants(ns)?);
    }
    // directions: science first, then the used stars
    let mut dirs = vec![science];
    dirs.extend(design.used.iter().map(|&i| (stars[i].x, stars[i].y)));
    let max_off = dirs.iter().map(|d| d.0.hypot(d.1)).fold(0.0, f64::max);
    let k_tilt = 4.0 / sys.diameter_m; // Noll coefficient (m) → tilt angle (rad)
    let t_run = total as f64 / rate;
    let turb = if cfg.terms.turbulence {
        Some(Turbulence::new(
            &spec.atmosphere,
            sys.diameter_m,
            cfg.pupil_px,
            t_run,
            max_off,
            cfg.seed,
        )?)
    } else {
        None
    };
    poll(cancel)?;
    let zeros = vec![0.0; total * ns];
    let mut shake = [zeros.clone(), zeros.clone()];
    for (a, s) in shake.iter_mut().enumerate() {
        for (comp, on) in [(1, cfg.terms.windshake), (2, cfg.terms.vibration)] {
            if on {
                // at the midpoints (k + (j + ½)/m)T, where the turbulence and c(t) are sampled
                // (a start-of-interval sample would lag by T/2m: 0.1 mas of the 173 mas shake)
                let ts = shake_series(spec, a, comp, 2.0 * rate * ns as f64, 2 * total * ns, cfg.seed)?;
                s.iter_mut()
                    .zip(ts.iter().skip(1).step_by(2))
                    .for_each(|(x, v)| *x += v);
            }
        }
    }
    let mut rng = SplitMix64::new(mix64(cfg.seed ^ 0x006e_6f69_7365));
    let nb = cfg.n_batches;
    let per_batch = frames / nb;
    let mut batch = vec![[0.0f64; 2]; nb];
    let (mut ol, mut rec) = ([0.0; 2], [0.0; 2]);
    let mut phi = vec![[0.0f64; 2]; dirs.len()];
    // the science direction's turbulent tilt at each instant
    let mut sci_at = vec![[0.0f64; 2]; ns];
    let mut pol = vec![0.0f64; 2 * ku];
    let mut err = vec![0.0f64; 2 * ku];
    let mut est = [0.0; 2];
    let mut residual = vec![[0.0f64; 2]; ku];
    let mut measured = Vec::with_capacity(ku);
    for k in 0..total {
        if k % 1000 == 0 {
            poll(cancel)?;
        }
        // 1.-2. the frame-averaged disturbance of every direction (the science's per instant)
        for p in phi.iter_mut() {
            *p = [0.0; 2];
        }
        let w = 1.0 / ns as f64;
        if let Some(t) = &turb {
            for (s, sa) in sci_at.iter_mut().enumerate() {
                let time = (k as f64 + (s as f64 + 0.5) * w) / rate;
                for (j, (p, &d)) in phi.iter_mut().zip(&dirs).enumerate() {
                    let a = t.tilt(d, time);
                    if j == 0 {
                        *sa = [a[0] * k_tilt, a[1] * k_tilt];
                    }
                    p[0] += a[0] * k_tilt * w;
                    p[1] += a[1] * k_tilt * w;
                }
            }
        }
        let frame = k * ns..(k + 1) * ns;
        let shake_k = [0, 1].map(|a| shake[a][frame.clone()].iter().sum::<f64>() * w);
        // 3. correction, measurements, pseudo-open-loop reconstruction, controllers
        let c = [steppers[0].correction(), steppers[1].correction()];
        // the science residual over this frame (before the step moves to the next one)
        let mut ms = [0.0; 2];
        let mut ms_ol = [0.0; 2];
        // (1/T)∫(φ − c)² = ⟨φ²⟩ − 2⟨φ c⟩ + (1/T)∫c²: the disturbance (slow) at the instants, the
        // mirrors' ringing in ∫c² exactly (LoopStepper::mean_square_correction)
        for (ax, st) in steppers.iter().enumerate() {
            for (s, cs) in st.corrections_at_instants().iter().enumerate() {
                let sci = sci_at[s][ax] + shake[ax][k * ns + s];
                ms[ax] += (sci * sci - 2.0 * sci * cs) * w;
                ms_ol[ax] += sci * sci * w;
            }
            ms[ax] = (ms[ax] + st.mean_square_correction()) * RAD_TO_MAS * RAD_TO_MAS;
            ms_ol[ax] *= RAD_TO_MAS * RAD_TO_MAS;
        }
        let mut rec_true = [0.0; 2];
        // every used star's measured residual of this frame at once (TiltSensor::measure_frame)
        for (a, res) in residual.iter_mut().enumerate() {
            let p = phi[a + 1];
            *res = [p[0] + shake_k[0] - c[0], p[1] + shake_k[1] - c[1]];
        }
        sensor.measure_frame(&design.used, &residual, &mut rng, &mut measured);
        for (a, &m) in measured.iter().enumerate() {
            let p = phi[a + 1];
            let truth = [p[0] + shake_k[0], p[1] + shake_k[1]];
            pol[2 * a] = m[0] + c[0];
            pol[2 * a + 1] = m[1] + c[1];
            err[2 * a] = m[0] - (truth[0] - c[0]);
            err[2 * a + 1] = m[1] - (truth[1] - c[1]);
            for ax in 0..2 {
                rec_true[ax] += r[ax * 2 * ku + 2 * a] * p[0] + r[ax * 2 * ku + 2 * a + 1] * p[1];
            }
        }
        for (ax, st) in steppers.iter_mut().enumerate() {
            let y: f64 = (0..2 * ku).map(|j| r[ax * 2 * ku + j] * pol[j]).sum();
            st.step(y);
        }
        // 4. the science residual after the burn-in
        if k >= burn {
            let b = ((k - burn) / per_batch).min(nb - 1);
            for ax in 0..2 {
                batch[b][ax] += ms[ax];
                ol[ax] += ms_ol[ax];
                rec[ax] += ((phi[0][ax] - rec_true[ax]) * RAD_TO_MAS).powi(2);
                let e: f64 = (0..2 * ku).map(|j| r[ax * 2 * ku + j] * err[j]).sum();
                est[ax] += (e * RAD_TO_MAS).powi(2);
            }
        }
    }
    let mut mean = [0.0; 2];
    let mut se = [0.0; 2];
    for ax in 0..2 {
        // batch b holds per_batch frames, the last one the remainder too
        let means: Vec<f64> = (0..nb)
            .map(|b| {
                let len = if b == nb - 1 {
                    frames - per_batch * (nb - 1)
                } else {
                    per_batch
                };
                batch[b][ax] / len as f64
            })
            .collect();
        mean[ax] = batch.iter().map(|v| v[ax]).sum::<f64>() / frames as f64;
        let m = means.iter().sum::<f64>() / nb as f64;
        let var = means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (nb - 1) as f64;
        se[ax] = (var / nb as f64).sqrt();
        ol[ax] /= frames as f64;
        rec[ax] /= frames as f64;
        est[ax] /= frames as f64;
    }
    Ok(SimResult {
        budget: design.budget,
        rate_hz: rate,
        used: design.used.clone(),
        n_frames: frames,
        sub_steps: ns,
        mean_square: mean,
        std_error: se,
        open_loop: ol,
        reconstruction: rec,
        estimate_noise: est,
        common_gain: [0, 1, 2, 3].map(|k| (0..ku).map(|a| r[(k / 2) * 2 * ku + 2 * a + k % 2]).sum()),
    })
}
