//! Tip/tilt loop models and controllers [seed §2.1, §3; Roddier 1999; Correia et al. 2010].
//!
//! Two loop models share one controller description (a discrete SISO state-space from the
//! measured residual e_k to the command u_k, positive gains correct):
//!
//! * the **discrete loop**: r_k = φ_k − u_{k−d}, e_k = r_k + η_k, so h_ol(z) = z^{−d} C(z) and
//!   NTF = h_ol/(1 + h_ol). The closed forms of DESIGN.md hold here: an integrator with d = 2
//!   propagates noise by g(1+g)/((1−g)(2+g)) and is stable for g < 1.
//! * the **hybrid loop** with mirror dynamics [seed eq. 1]:
//!   h_ol(s) = h_wfs h_dac h_lag h_ctr (h_low h_M5 + (1 − h_low) h_M4), s = 2πiν,
//!   h_wfs = h_dac = (1 − e^{−sT})/(sT), h_lag = e^{−sτ} with τ = (d − 1)T (so the total delay at low
//!   frequency is d frames, as in the discrete loop), h_ctr = C(e^{sT}), M4 = ω²/(s² + 2ξωs + ω²)
//!   (ξ = 0.35, 500 Hz), M5 = ω/(s + ω) (10 Hz), h_low = 1/(1 + s/ω_low) (10 Hz);
//!   RTF = 1/(1 + h_ol), NTF = h_sys/(1 + h_ol) with h_sys = h_ol/h_wfs [seed eqs. 9–10].
//!   Its closed-loop poles and time-domain simulation use the exact discretisation of the
//!   mirrors with the held, delayed command and the frame-integrating sensor (matrix
//!   exponential of the augmented system), so stability is decided by poles, not by plots.
//!
//! Noise propagation: 2T ∫_0^{1/2T} |NTF|² dν [seed §4.3]; residual: ∫ |RTF|² PSD dν.

use crate::error::{positive, Error, Result};
use faer::c64;
use rayon::prelude::*;
use std::f64::consts::PI;

use crate::math::expm::expm;
use crate::math::linalg::{matmul, solve_complex, transpose};
use crate::math::optimise::{bisect, nelder_mead, scan_then_golden};
pub use crate::math::riccati::solve_dare;

/// Discrete SISO state-space x' = A x + B e, u = C x + D e (A row-major n×n).
#[derive(Clone, Debug, PartialEq)]
pub struct StateSpace {
    pub n: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
    pub d: f64,
}

impl StateSpace {
    /// Realisation of H(z) = (b0 + b1 z⁻¹ + …)/(a0 + a1 z⁻¹ + …) (controllable canonical form).
    pub fn from_tf(num: &[f64], den: &[f64]) -> Result<Self> {
        if den.is_empty() || den[0] == 0.0 || !den[0].is_finite() {
            return Err(Error::invalid(
                "den",
                format!("{den:?}"),
                "leading denominator coefficient must be non-zero",
            ));
        }
        if num.len() > den.len() {
            return Err(Error::invalid(
                "num",
                format!("{num:?}"),
                "transfer function must be proper in z⁻¹",
            ));
        }
        let a0 = den[0];
        let n = den.len() - 1;
        let a: Vec<f64> = den.iter().map(|v| v / a0).collect();
        let mut b = vec![0.0; n + 1];
        for (i, v) in num.iter().enumerate() {
            b[i] = v / a0;
        }
        let d = b[0];
        let mut am = vec![0.0; n * n];
        for j in 0..n {
            am[j] = -a[j + 1];
        }
        for i in 1..n {
            am[i * n + i - 1] = 1.0;
        }
        let mut bm = vec![0.0; n];
        if n > 0 {
            bm[0] = 1.0;
        }
        let cm: Vec<f64> = (1..=n).map(|i| b[i] - d * a[i]).collect();
        Ok(StateSpace {
            n,
            a: am,
            b: bm,
            c: cm,
            d,
        })
    }

    /// C (zI − A)⁻¹ B + D. Allocation-free for n ≤ 16 (every controller here), as it runs for
    /// every frequency of every tuning candidate.
    pub fn freq(&self, z: c64) -> c64 {
        let n = self.n;
        if n == 0 {
            return c64::new(self.d, 0.0);
        }
        const SMALL: usize = 16;
        let zero = c64::new(0.0, 0.0);
        let mut m_stack = [zero; SMALL * SMALL];
        let mut x_stack = [zero; SMALL];
        let mut m_heap;
        let mut x_heap;
        let (m, x): (&mut [c64], &mut [c64]) = if n <= SMALL {
            (&mut m_stack[..n * n], &mut x_stack[..n])
        } else {
            m_heap = vec![zero; n * n];
            x_heap = vec![zero; n];
            (&mut m_heap[..], &mut x_heap[..])
        };
        for i in 0..n {
            x[i] = c64::new(self.b[i], 0.0);
            for j in 0..n {
                m[i * n + j] = c64::new(-self.a[i * n + j], 0.0);
            }
            m[i * n + i] += z;
        }
        solve_complex(m, x, n);
        let mut y = c64::new(self.d, 0.0);
        for i in 0..n {
            y += x[i] * self.c[i];
        }
        y
    }

    /// Transfer function in w = z⁻¹: (num, den) with den[0] = 1, such that
    /// H = num(w)/den(w) — from the Faddeev–LeVerrier recursion
    /// (zI − A)⁻¹ = Σ_k z^{n−1−k} M_k / det(zI − A), M_0 = I, c_k = −tr(A M_{k−1})/k,
    /// M_k = A M_{k−1} + c_k I [Faddeev & Faddeeva 1963]. Well conditioned for the small,
    /// well-scaled controllers here; used where C(z) is evaluated at many frequencies.
    pub fn to_tf(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.n;
        let mut den = vec![1.0; n + 1];
        let mut num = vec![0.0; n + 1];
        num[0] = self.d;
        let mut mk: Vec<f64> = (0..n * n)
            .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
            .collect();
        for k in 1..=n {
            // C M_{k−1} B is the coefficient of z^{n−k} in the adjugate numerator
            let cmb: f64 = (0..n)
                .map(|i| self.c[i] * (0..n).map(|j| mk[i * n + j] * self.b[j]).sum::<f64>())
                .sum();
            let am = matmul(&self.a, &mk, n, n, n);
            let ck = -(0..n).map(|i| am[i * n + i]).sum::<f64>() / k as f64;
            den[k] = ck;
            num[k] = cmb;
            mk = am;
            for i in 0..n {
                mk[i * n + i] += ck;
            }
        }
        // H = C adj B / det + D: numerator Σ_k cmb_k w^k + D det(w)
        for k in 1..=n {
            num[k] += self.d * den[k];
        }
        (num, den)
    }
}

/// Autoregressive disturbance model φ_{k+1} = Σ a_i φ_{k+1−i} + v_k, Var v = `noise_var`.
#[derive(Clone, Debug, PartialEq)]
pub struct ArModel {
    pub coefs: Vec<f64>,
    pub noise_var: f64,
}

impl ArModel {
    /// Yule–Walker fit of order 1 or 2 to a one-sided PSD sampled at `f_hz`, for a process
    /// sampled every `period_s`. Autocovariances are computed as r0 − r_k =
    /// 2 ∫ S sin²(πνkT) dν to avoid cancellation for slow disturbances (wind shake).
    pub fn fit(f_hz: &[f64], psd: &[f64], period_s: f64, order: usize) -> Result<Self> {
        crate::psd::check_psd("psd", f_hz, psd)?;
        positive("period_s", period_s)?;
        let r0 = crate::psd::integrate(f_hz, psd);
        if r0 <= 0.0 {
            return Err(Error::invalid(
                "psd",
                "zero",
                "the disturbance PSD must have some power",
            ));
        }
        let half_d = |k: f64| -> f64 {
            let w: Vec<f64> = f_hz
                .iter()
                .zip(psd)
                .map(|(&f, &p)| 2.0 * p * (PI * f * k * period_s).sin().powi(2))
                .collect();
            crate::psd::integrate(f_hz, &w)
        };
        let g1 = half_d(1.0); // r0 − r1
        let model = match order {
            1 => {
                let a = 1.0 - g1 / r0;
                ArModel {
                    coefs: vec![a],
                    noise_var: 0.0,
                }
            }
            2 => {
                let g2 = half_d(2.0); // r0 − r2
                let r1 = r0 - g1;
                let det = g1 * (r0 + r1); // r0² − r1²
                let a1 = r1 * g2 / det; // r1 (r0 − r2)/det
                let a2 = (r0 * (2.0 * g1 - g2) - g1 * g1) / det; // (r0 r2 − r1²)/det
                ArModel {
                    coefs: vec![a1, a2],
                    noise_var: 0.0,
                }
            }
            _ => return Err(Error::invalid("order", order, "AR models of order 1 or 2")),
        };
        // Innovation variance, computed stably as ∫ S |e^{iω} − Σ a_i e^{−iω(i−1)}|² dν.
        let w: Vec<f64> = f_hz
            .iter()
            .zip(psd)
            .map(|(&f, &p)| {
                let om = 2.0 * PI * f * period_s;
                let mut re = om.cos();
                let mut im = om.sin();
                for (i, a) in model.coefs.iter().enumerate() {
                    re -= a * (om * i as f64).cos();
                    im += a * (om * i as f64).sin();
                }
                p * (re * re + im * im)
            })
            .collect();
        let noise_var = crate::psd::integrate(f_hz, &w).max(1e-30 * r0);
        Ok(ArModel { noise_var, ..model })
    }
}

/// Controllers of the seed.
#[derive(Clone, Debug, PartialEq)]
pub enum Controller {
    /// u_k = (1 − leak) u_{k−1} + g e_k.
    Integrator { gain: f64, leak: f64 },
    /// Double integrator with lead filter [seed eq. 4]: C = g/(1 − z⁻¹)² · L, L the lead
    /// (1 + a T_l s)/(1 + T_l s), T_l = 1/(2π ν0 √a) (maximum phase lead asin((a−1)/(a+1)) at ν0),
    /// discretised by Tustin with pre-warping at ν0.
    DoubleIntegratorLead { gain: f64, nu0_hz: f64, a: f64 },
    /// Steady-state LQG for an AR disturbance and measurement-noise variance (both in the
    /// units of the loop signal), for the discrete loop with `delay_frames` (integer).
    Lqg { model: ArModel, noise_var: f64 },
    /// ESO double stage [seed §3.3, Fig. 5; Sedghi et al. 2016]: integrator CRT1 = g4/(1 − z⁻¹)
    /// drives M4 from the WFS; integrator CRT2 = g5/(1 − z⁻¹) drives M5 from M4's position
    /// sensor (off-load), so M5 takes over M4's low-frequency stroke. Needs mirror dynamics.
    DoubleStage { g4: f64, g5: f64 },
    /// Cascaded handover [seed §3.5, Fig. 9]: the instrument's LOWFS signal, filtered by
    /// `instrument` (a single-path controller), and the telescope's own tilt signal are mixed
    /// with weight γ and drive M4/M5 together with the telescope's integrators
    /// C4 = g4/(1 − z⁻¹) and C5 = g5/(1 − z⁻¹). Variants (signals s = measured residual):
    /// 1. u_inst = (1 − γ) C s through the low-pass split (M4 high-pass, M5 low-pass),
    ///    u4 = γ C4 s, u5 = C5 (γ s + p4), p4 the sampled M4 position;
    /// 2. s' = [γ + (1 − γ) C] s, u4 = C4 s', u5 = C5 (s' + p4);
    /// 3. as 2 with s' delayed by the (d − 1) frames of a second real-time computer.
    ///
    /// The seed prints "−γ" for the telescope term; with negative feedback that would make the
    /// γ = 1 limit (the telescope's own double stage) unstable, so the minus is its sign
    /// convention for the telescope signal and we use +γ (docs/controllers.md).
    Cascaded {
        variant: u8,
        gamma: f64,
        instrument: Box<Controller>,
        g4: f64,
        g5: f64,
    },
}

/// Structure of a Kalman predictor: ((A, M) for the AR state, K = C A^d).
fn ar_state(model: &ArModel) -> (usize, Vec<f64>) {
    let m = model.coefs.len();
    let mut a = vec![0.0; m * m];
    a[..m].copy_from_slice(&model.coefs);
    for i in 1..m {
        a[i * m + i - 1] = 1.0;
    }
    (m, a)
}

impl Controller {
    /// Discrete state-space realisation at `frame_rate_hz` for a loop delay of `delay_frames`.
    pub fn state_space(&self, frame_rate_hz: f64, delay_frames: f64) -> Result<StateSpace> {
        positive("frame_rate_hz", frame_rate_hz)?;
        let t = 1.0 / frame_rate_hz;
        match *self {
            Controller::Integrator { gain, leak } => {
                check_finite("gain", gain)?;
                if !(leak.is_finite() && (0.0..1.0).contains(&leak)) {
                    return Err(Error::invalid("leak", leak, "must be in [0, 1)"));
                }
                StateSpace::from_tf(&[gain], &[1.0, -(1.0 - leak)])
            }
            Controller::DoubleIntegratorLead { gain, nu0_hz, a } => {
                check_finite("gain", gain)?;
                positive("nu0_hz", nu0_hz)?;
                if nu0_hz >= 0.5 * frame_rate_hz {
                    return Err(Error::invalid(
                        "nu0_hz",
                        nu0_hz,
                        format!("must be below Nyquist ({} Hz)", 0.5 * frame_rate_hz),
                    ));
                }
                if !(a.is_finite() && a >= 1.0) {
                    return Err(Error::invalid("a", a, "lead ratio must be ≥ 1 (1: no lead)"));
                }
                let w0 = 2.0 * PI * nu0_hz;
                let tl = 1.0 / (w0 * a.sqrt());
                let k = w0 / (0.5 * w0 * t).tan();
                let al = tl * k;
                // L(z) = ((1 + a α) + (1 − a α) z⁻¹) / ((1 + α) + (1 − α) z⁻¹)
                let (n0, n1, d0, d1) = (1.0 + a * al, 1.0 - a * al, 1.0 + al, 1.0 - al);
                // (1 − z⁻¹)² (d0 + d1 z⁻¹) = d0 + (d1 − 2d0) z⁻¹ + (d0 − 2d1) z⁻² + d1 z⁻³
                let den = [d0, d1 - 2.0 * d0, d0 - 2.0 * d1, d1];
                StateSpace::from_tf(&[gain * n0, gain * n1], &den)
            }
            Controller::Lqg { ref model, noise_var } => {
                let d = integer_delay(delay_frames)?;
                lqg_state_space(model, noise_var, d)
            }
            Controller::DoubleStage { g4, .. } => {
                check_finite("g4", g4)?;
                StateSpace::from_tf(&[g4], &[1.0, -1.0])
            }
            Controller::Cascaded {
                variant,
                gamma,
                ref instrument,
                ..
            } => {
                if !(1..=3).contains(&variant) {
                    return Err(Error::invalid(
                        "variant",
                        variant,
                        "cascaded handover variants are 1, 2, 3",
                    ));
                }
                if !(gamma.is_finite() && (0.0..=1.0).contains(&gamma)) {
                    return Err(Error::invalid(
                        "gamma",
                        gamma,
                        "the handover weight must be in [0, 1]",
                    ));
                }
                if matches!(
                    **instrument,
                    Controller::DoubleStage { .. } | Controller::Cascaded { .. }
                ) {
                    return Err(Error::invalid(
                        "instrument",
                        instrument.name(),
                        "the instrument controller of a cascaded handover is a single-path controller \
                         (integrator, double integrator + lead, LQG)",
                    ));
                }
                instrument.state_space(frame_rate_hz, delay_frames)
            }
        }
    }

    /// The telescope's stage controllers besides [`Controller::state_space`]: [C5] for the
    /// double stage (M4 position → M5), [C4, C5] for a cascaded handover; empty otherwise.
    pub fn stage_state_spaces(&self) -> Result<Vec<StateSpace>> {
        let integ = |name: &str, g: f64| -> Result<StateSpace> {
            check_finite(name, g)?;
            StateSpace::from_tf(&[g], &[1.0, -1.0])
        };
        match *self {
            Controller::DoubleStage { g5, .. } => Ok(vec![integ("g5", g5)?]),
            Controller::Cascaded { g4, g5, .. } => Ok(vec![integ("g4", g4)?, integ("g5", g5)?]),
            _ => Ok(Vec::new()),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Controller::Integrator { .. } => "integrator",
            Controller::DoubleIntegratorLead { .. } => "double integrator + lead",
            Controller::Lqg { model, .. } => {
                if model.coefs.len() == 1 {
                    "LQG + AR1"
                } else {
                    "LQG + AR2"
                }
            }
            Controller::DoubleStage { .. } => "double stage",
            Controller::Cascaded { variant: 1, .. } => "cascaded handover 1",
            Controller::Cascaded { variant: 2, .. } => "cascaded handover 2",
            Controller::Cascaded { .. } => "cascaded handover 3",
        }
    }
}

fn check_finite(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::invalid(name, v, "must be finite"))
    }
}

fn integer_delay(delay_frames: f64) -> Result<usize> {
    let d = delay_frames.round();
    if !(delay_frames.is_finite() && delay_frames >= 1.0 && (delay_frames - d).abs() < 1e-9) {
        return Err(Error::invalid(
            "delay_frames",
            delay_frames,
            "this controller needs a whole number of frames ≥ 1",
        ));
    }
    Ok(d as usize)
}

/// LQG controller from e_k (measured residual) to u_k for the discrete loop with delay d.
/// Kalman filter on the AR state with the pseudo open-loop measurement z_k = e_k + u_{k−d};
/// u_k = C A^d x̂_{k|k} (the minimum-variance prediction of φ_{k+d}) [Kulcsár et al. 2006,
/// Opt. Express 14, 7464; Correia et al. 2010]. Steady-state gain from the filter DARE.
fn lqg_state_space(model: &ArModel, noise_var: f64, d: usize) -> Result<StateSpace> {
    if !(noise_var.is_finite() && noise_var > 0.0) {
        return Err(Error::invalid(
            "noise_var",
            noise_var,
            "measurement-noise variance must be finite and > 0",
        ));
    }
    if model.coefs.iter().any(|c| !c.is_finite()) || !(model.noise_var.is_finite() && model.noise_var > 0.0) {
        return Err(Error::invalid(
            "model",
            format!("{model:?}"),
            "AR coefficients finite, innovation variance > 0",
        ));
    }
    let (m, a) = ar_state(model);
    // Filter DARE: P = A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q, as the control DARE of (Aᵀ, Cᵀ).
    let mut q = vec![0.0; m * m];
    q[0] = model.noise_var;
    let cvec: Vec<f64> = (0..m).map(|i| if i == 0 { 1.0 } else { 0.0 }).collect();
    let p = solve_dare(&transpose(&a, m, m), &cvec, &q, &[noise_var], m, 1)?;
    // M = P Cᵀ / (C P Cᵀ + R)
    let s = p[0] + noise_var;
    let mgain: Vec<f64> = (0..m).map(|i| p[i * m] / s).collect();
    // K = C A^d
    let mut ad = (0..m * m)
        .map(|i| if i % (m + 1) == 0 { 1.0 } else { 0.0 })
        .collect::<Vec<f64>>();
    for _ in 0..d {
        ad = matmul(&ad, &a, m, m, m);
    }
    let kvec: Vec<f64> = (0..m).map(|j| ad[j]).collect();
    // I − M C
    let mut imc = vec![0.0; m * m];
    for i in 0..m {
        for j in 0..m {
            imc[i * m + j] = if i == j { 1.0 } else { 0.0 } - mgain[i] * cvec[j];
        }
    }
    let k_imc = matmul(&kvec, &imc, 1, m, m);
    let km: f64 = (0..m).map(|i| kvec[i] * mgain[i]).sum();
    let a_imc = matmul(&a, &imc, m, m, m);
    let am = matmul(&a, &mgain, m, m, 1);
    // State [x̂ (m), u_{k−1}, …, u_{k−d}] (m + d).
    let n = m + d;
    let mut ac = vec![0.0; n * n];
    let mut bc = vec![0.0; n];
    let mut cc = vec![0.0; n];
    for i in 0..m {
        for j in 0..m {
            ac[i * n + j] = a_imc[i * m + j];
        }
        ac[i * n + (n - 1)] = am[i];
        bc[i] = am[i];
    }
    cc[..m].copy_from_slice(&k_imc);
    cc[n - 1] = km;
    let dc = km;
    // u_k goes to slot m (u_{k−1} at the next step)
    for j in 0..n {
        ac[m * n + j] = cc[j];
    }
    bc[m] = dc;
    for i in m + 1..n {
        ac[i * n + i - 1] = 1.0;
    }
    Ok(StateSpace {
        n,
        a: ac,
        b: bc,
        c: cc,
        d: dc,
    })
}

/// ELT mirror dynamics and the M5/M4 split [seed eqs. 2–3].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirrors {
    pub low_pass_hz: f64,
    pub m4_hz: f64,
    pub m4_damping: f64,
    pub m5_hz: f64,
}

impl Mirrors {
    pub fn elt(low_pass_hz: f64) -> Self {
        Mirrors {
            low_pass_hz,
            m4_hz: 500.0,
            m4_damping: 0.35,
            m5_hz: 10.0,
        }
    }
    fn check(&self) -> Result<()> {
        positive("low_pass_hz", self.low_pass_hz)?;
        positive("m4_hz", self.m4_hz)?;
        positive("m5_hz", self.m5_hz)?;
        positive("m4_damping", self.m4_damping)?;
        Ok(())
    }
    fn m4(&self, s: c64) -> c64 {
        let w4 = 2.0 * PI * self.m4_hz;
        c64::new(w4 * w4, 0.0) / (s * s + s * (2.0 * self.m4_damping * w4) + w4 * w4)
    }
    fn m5(&self, s: c64) -> c64 {
        let w5 = 2.0 * PI * self.m5_hz;
        c64::new(w5, 0.0) / (s + w5)
    }
    /// Plant of the low-pass split: one command, states [low-pass, M5, M4, M4 rate].
    fn split_plant(&self) -> Plant {
        let (a, b, c) = self.continuous();
        Plant {
            np: 4,
            ni: 1,
            a: a.to_vec(),
            b: b.to_vec(),
            corr: c.to_vec(),
        }
    }
    /// Plant of the double stage: commands (u4, u5), states [M4, M4 rate, M5]; the off-load
    /// sensor reads the M4 position (state 0).
    fn double_stage_plant(&self) -> Plant {
        let w5 = 2.0 * PI * self.m5_hz;
        let w4 = 2.0 * PI * self.m4_hz;
        let xi = self.m4_damping;
        #[rustfmt::skip]
        let a = vec![
            0.0, 1.0, 0.0,
            -w4 * w4, -2.0 * xi * w4, 0.0,
            0.0, 0.0, -w5,
        ];
        #[rustfmt::skip]
        let b = vec![
            0.0, 0.0,
            w4 * w4, 0.0,
            0.0, w5,
        ];
        Plant {
            np: 3,
            ni: 2,
            a,
            b,
            corr: vec![1.0, 0.0, 1.0],
        }
    }
    /// Plant of cascaded handover 1: commands (u_inst through the low-pass split, u4 on M4,
    /// u5 on M5), states [low-pass, M5, M4, M4 rate]; the off-load sensor reads M4 (state 2).
    fn cascade_plant(&self) -> Plant {
        let (a, b, c) = self.continuous();
        let mut b3 = vec![0.0; 12];
        for i in 0..4 {
            b3[i * 3] = b[i];
        }
        b3[3 * 3 + 1] = b[3]; // u4 enters M4 as u_inst's high-pass part does
        b3[3 + 2] = 2.0 * PI * self.m5_hz; // u5 enters M5 as the low-pass state does
        Plant {
            np: 4,
            ni: 3,
            a: a.to_vec(),
            b: b3,
            corr: c.to_vec(),
        }
    }
    /// Continuous state-space (A 4×4, B, C) of G: states [low-pass, M5, M4, M4 rate].
    fn continuous(&self) -> ([f64; 16], [f64; 4], [f64; 4]) {
        let wl = 2.0 * PI * self.low_pass_hz;
        let w5 = 2.0 * PI * self.m5_hz;
        let w4 = 2.0 * PI * self.m4_hz;
        let xi = self.m4_damping;
        let a = [
            -wl,
            0.0,
            0.0,
            0.0, //
            w5,
            -w5,
            0.0,
            0.0, //
            0.0,
            0.0,
            0.0,
            1.0, //
            -w4 * w4,
            0.0,
            -w4 * w4,
            -2.0 * xi * w4,
        ];
        (a, [wl, 0.0, 0.0, w4 * w4], [0.0, 1.0, 1.0, 0.0])
    }
}

/// How the controller paths combine into the correction, for the frequency responses.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Topology {
    /// One path: discrete z^{−d} C, or C through the low-pass split of the mirrors.
    Single,
    /// ESO double stage: C4 drives M4, C5 off-loads M4's sampled position to M5.
    DoubleStage,
    /// Cascaded handover [seed §3.5]; `extra_frames` delays the mixed signal (variant 3).
    Cascaded {
        variant: u8,
        gamma: f64,
        extra_frames: usize,
    },
}

/// Controller-independent factors of the open loop at one frequency. Hybrid loop [seed eq. 1]:
/// `wfs` = h_wfs (zero-order hold of the integrating sensor), `hl` = h_dac h_lag, `m4`, `m5`
/// the mirror responses, `low` the continuous low-pass of the split. Discrete loop: `disc` =
/// z^{−d} and the open loop is z^{−d} C.
#[derive(Clone, Copy, Debug)]
struct PlantFactors {
    z: c64,
    wfs: c64,
    hl: c64,
    m4: c64,
    m5: c64,
    low: c64,
    disc: Option<c64>,
}

impl PlantFactors {
    fn at(f: f64, frame_rate_hz: f64, delay_frames: f64, mirrors: Option<Mirrors>) -> Self {
        let t = 1.0 / frame_rate_hz;
        let w = 2.0 * PI * f;
        let z = c64::new(0.0, w * t).exp();
        let one = c64::new(1.0, 0.0);
        match mirrors {
            None => PlantFactors {
                z,
                wfs: one,
                hl: one,
                m4: one,
                m5: one,
                low: one,
                disc: Some(c64::new(0.0, -w * t * delay_frames).exp()),
            },
            Some(m) => {
                let s = c64::new(0.0, w);
                let zoh = if f == 0.0 {
                    one
                } else {
                    (one - (-s * t).exp()) / (s * t)
                };
                let lag = (-s * ((delay_frames - 1.0) * t)).exp();
                PlantFactors {
                    z,
                    wfs: zoh,
                    hl: zoh * lag,
                    m4: m.m4(s),
                    m5: m.m5(s),
                    low: one / (one + s / (2.0 * PI * m.low_pass_hz)),
                    disc: None,
                }
            }
        }
    }

    /// h_ol for the main controller's response `c` and the stage controllers' `stages`
    /// (C5 for the double stage; C4, C5 for a cascaded handover).
    fn open_loop(&self, topo: Topology, c: c64, stages: &[c64]) -> c64 {
        if let Some(p) = self.disc {
            return p * c;
        }
        let one = c64::new(1.0, 0.0);
        let (hl, m4, m5, low) = (self.hl, self.m4, self.m5, self.low);
        // correction per unit measured residual, times the sensor's hold
        let corr = match topo {
            // G = h_low h_M5 + (1 − h_low) h_M4 [seed eq. 1]
            Topology::Single => hl * (low * m5 + (one - low) * m4) * c,
            // M4 ← C4 s; M5 ← C5 p4, p4 = hl M4 u4
            Topology::DoubleStage => hl * c * m4 * (one + hl * stages[0] * m5),
            Topology::Cascaded {
                variant: 1, gamma, ..
            } => {
                // M4 ← hl[(1 − h_low)(1 − γ)C + γC4] s, M5 ← hl[h_low (1 − γ)C s + C5(γ s + p4)]
                let (c4, c5) = (stages[0], stages[1]);
                let a = gamma * c4 + (1.0 - gamma) * c * (one - low);
                hl * (a * m4 * (one + hl * c5 * m5) + gamma * c5 * m5 + (1.0 - gamma) * c * low * m5)
            }
            Topology::Cascaded {
                gamma, extra_frames, ..
            } => {
                // s' = [γ + (1 − γ)C] z^{−extra} s; M4 ← C4 s', M5 ← C5 (s' + p4)
                let (c4, c5) = (stages[0], stages[1]);
                let mix = (gamma + (1.0 - gamma) * c) * self.z.powi(-(extra_frames as i32));
                hl * mix * (c4 * m4 + c5 * m5 + hl * c4 * m4 * c5 * m5)
            }
        };
        self.wfs * corr
    }
}

/// Stability margins of an open-loop response, the seed's Table 1 quantities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    /// Gain margin (dB) and the phase-crossover frequency (Hz); +∞ when the phase never
    /// crosses −180° below Nyquist.
    pub gain_db: f64,
    pub gain_hz: f64,
    /// Phase margin (degrees) and the gain-crossover frequency (Hz); +∞ if |h_ol| never crosses 1.
    pub phase_deg: f64,
    pub phase_hz: f64,
    /// Modulus margin min |1 + h_ol| and where it occurs.
    pub modulus: f64,
    pub modulus_hz: f64,
}

/// A closed tip/tilt loop: controller, frame rate, total delay, optional mirror dynamics.
#[derive(Clone, Debug)]
pub struct Loop {
    pub controller: Controller,
    /// Main path: WFS measurement → command (M4 for the double stage, the instrument's
    /// controller for a cascaded handover).
    pub ss: StateSpace,
    /// The telescope's stage integrators ([`Controller::stage_state_spaces`]).
    pub stages: Vec<StateSpace>,
    /// Transfer functions (in z⁻¹) of `ss` and `stages`, for fast frequency responses.
    tf: (Vec<f64>, Vec<f64>),
    stage_tf: Vec<(Vec<f64>, Vec<f64>)>,
    topology: Topology,
    pub frame_rate_hz: f64,
    pub delay_frames: f64,
    pub mirrors: Option<Mirrors>,
}

impl Loop {
    pub fn new(
        controller: Controller,
        frame_rate_hz: f64,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Result<Self> {
        positive("frame_rate_hz", frame_rate_hz)?;
        if !(delay_frames.is_finite() && delay_frames >= 0.0) {
            return Err(Error::invalid(
                "delay_frames",
                delay_frames,
                "must be finite and ≥ 0",
            ));
        }
        match mirrors {
            None => {
                integer_delay(delay_frames).map_err(|_| {
                    Error::invalid(
                        "delay_frames",
                        delay_frames,
                        "the discrete loop needs a whole number of frames ≥ 1",
                    )
                })?;
            }
            Some(m) => {
                m.check()?;
                if delay_frames < 1.0 {
                    return Err(Error::invalid(
                        "delay_frames",
                        delay_frames,
                        "the hybrid loop needs ≥ 1 frame (WFS integration + DAC hold make 1 frame)",
                    ));
                }
            }
        }
        let ss = controller.state_space(frame_rate_hz, delay_frames)?;
        let stages = controller.stage_state_spaces()?;
        if !stages.is_empty() && mirrors.is_none() {
            return Err(Error::invalid(
                "mirrors",
                "None",
                format!(
                    "the {} drives M4 and M5 separately: give mirror dynamics (EltM4M5)",
                    controller.name()
                ),
            ));
        }
        let topology = match controller {
            Controller::DoubleStage { .. } => Topology::DoubleStage,
            Controller::Cascaded { variant, gamma, .. } => {
                let extra_frames = if variant == 3 {
                    // the second real-time computer adds the loop's latency (d − 1 frames)
                    let x = delay_frames - 1.0;
                    if (x - x.round()).abs() > 1e-9 {
                        return Err(Error::invalid(
                            "delay_frames",
                            delay_frames,
                            "cascaded handover 3 repeats the latency (d − 1 frames) in the telescope's \
                             computer: d must be a whole number of frames",
                        ));
                    }
                    x.round() as usize
                } else {
                    0
                };
                Topology::Cascaded {
                    variant,
                    gamma,
                    extra_frames,
                }
            }
            _ => Topology::Single,
        };
        let tf = ss.to_tf();
        let stage_tf = stages.iter().map(|o| o.to_tf()).collect();
        Ok(Loop {
            controller,
            ss,
            stages,
            tf,
            stage_tf,
            topology,
            frame_rate_hz,
            delay_frames,
            mirrors,
        })
    }

    fn period(&self) -> f64 {
        1.0 / self.frame_rate_hz
    }

    /// (h_ol, h_wfs) at frequency f (Hz).
    fn responses(&self, f: f64) -> (c64, c64) {
        let fac = PlantFactors::at(f, self.frame_rate_hz, self.delay_frames, self.mirrors);
        (self.open_loop_at(&fac), fac.wfs)
    }

    /// h_ol from precomputed plant factors (Horner on the controllers' transfer functions).
    fn open_loop_at(&self, fac: &PlantFactors) -> c64 {
        let w = fac.z.inv();
        let mut st = [c64::new(0.0, 0.0); 2];
        for (v, tf) in st.iter_mut().zip(&self.stage_tf) {
            *v = horner_ratio(tf, w);
        }
        fac.open_loop(self.topology, horner_ratio(&self.tf, w), &st)
    }

    pub fn open_loop(&self, f: f64) -> c64 {
        self.responses(f).0
    }
    /// Rejection transfer function 1/(1 + h_ol) (complex).
    pub fn rtf(&self, f: f64) -> c64 {
        c64::new(1.0, 0.0) / (c64::new(1.0, 0.0) + self.open_loop(f))
    }
    /// Noise transfer function (h_ol/h_wfs)/(1 + h_ol) (complex).
    pub fn ntf(&self, f: f64) -> c64 {
        let (h, wfs) = self.responses(f);
        (h / wfs) / (c64::new(1.0, 0.0) + h)
    }

    /// 2T ∫_0^{1/2T} |NTF|² dν by 32-point Gauss–Legendre on 256 panels (the integrand is
    /// smooth for stable loops; accuracy ~1e-12 against the closed forms).
    pub fn noise_propagation(&self) -> Result<f64> {
        self.require_stable()?;
        let fs = self.frame_rate_hz;
        let (gx, gw) = crate::special::gauss_legendre(32);
        let panels = 256;
        let h = 0.5 * fs / panels as f64;
        let mut acc = 0.0;
        for p in 0..panels {
            let a = p as f64 * h;
            for (u, w) in gx.iter().zip(&gw) {
                let f = a + 0.5 * h * (u + 1.0);
                acc += 0.5 * h * w * self.ntf(f).norm_sqr();
            }
        }
        Ok(2.0 / fs * acc)
    }

    /// ∫ |RTF|² PSD dν over the PSD's grid (trapezoid).
    pub fn residual_variance(&self, f_hz: &[f64], psd: &[f64]) -> Result<f64> {
        crate::psd::check_psd("psd", f_hz, psd)?;
        self.require_stable()?;
        let w: Vec<f64> = f_hz
            .iter()
            .zip(psd)
            .map(|(&f, &p)| p * self.rtf(f).norm_sqr())
            .collect();
        Ok(crate::psd::integrate(f_hz, &w))
    }

    /// ∫ |1 − e^{i2πνΔ} T|² PSD dν, T = 1 − RTF, over the PSD's grid (trapezoid): the
    /// residual when the loop's input is the disturbance predicted Δ = `advance_frames` frames
    /// ahead (a feed-forward advance of the pseudo-open-loop signal; the loop itself — delay,
    /// controller, mirrors — is unchanged). Δ = 0 is [`Loop::residual_variance`]; Δ < 0 is a
    /// horizon in the past (a loop whose correction leads, e.g. a double integrator). Temporal
    /// prediction of the atmospheric tilt: docs/system.md §Temporal prediction.
    pub fn residual_variance_advanced(&self, f_hz: &[f64], psd: &[f64], advance_frames: f64) -> Result<f64> {
        if advance_frames == 0.0 {
            return self.residual_variance(f_hz, psd);
        }
        if !advance_frames.is_finite() {
            return Err(Error::invalid(
                "advance_frames",
                advance_frames,
                "a finite horizon in frames (negative for a loop that leads)",
            ));
        }
        crate::psd::check_psd("psd", f_hz, psd)?;
        self.require_stable()?;
        let t = self.correction(f_hz);
        let mut buf = vec![0.0; f_hz.len()];
        Ok(self.advanced_integral(f_hz, psd, &t, advance_frames, &mut buf))
    }

    /// T = 1 − RTF on `f_hz`.
    fn correction(&self, f_hz: &[f64]) -> Vec<c64> {
        f_hz.iter().map(|&f| c64::new(1.0, 0.0) - self.rtf(f)).collect()
    }

    /// ∫ |1 − e^{i2πντ}T|² PSD dν (τ in frames) from T on the PSD's grid; `buf` holds the
    /// integrand.
    fn advanced_integral(&self, f_hz: &[f64], psd: &[f64], t: &[c64], tau: f64, buf: &mut [f64]) -> f64 {
        let w = 2.0 * PI * tau / self.frame_rate_hz;
        for (b, ((&f, &p), &ti)) in buf.iter_mut().zip(f_hz.iter().zip(psd).zip(t)) {
            *b = p * (c64::new(1.0, 0.0) - c64::new(0.0, w * f).exp() * ti).norm_sqr();
        }
        crate::psd::integrate(f_hz, buf)
    }

    /// Low-frequency group delay of the correction, in frames: T = 1 − RTF ≈ e^{−i2πν τ_g}
    /// as ν → 0, τ_g = −arg T(ν₀)/(2πν₀T) at ν₀ = 10⁻⁵ f_s. An integrator of gain g has
    /// τ_g = 1/g frames whatever the delay (closed form in docs/controllers.md; tested); a type-2 loop
    /// (double integrator) has τ_g → 0. The budget assesses the tomography at this horizon
    /// (docs/system.md §Loop horizon), where the anisoplanatism–lag cross term vanishes to
    /// first order.
    pub fn lag_frames(&self) -> Result<f64> {
        self.require_stable()?;
        let f0 = 1e-5 * self.frame_rate_hz;
        let t = c64::new(1.0, 0.0) - self.rtf(f0);
        Ok(-t.im.atan2(t.re) / (2.0 * PI * 1e-5))
    }

    /// Loop horizon against a disturbance: the pure delay τ (frames, in [−cap, cap]) that best
    /// fits the correction, τ* = argmin_τ ∫|1 − e^{i2πντ}T|²·PSD dν (T = 1 − RTF), and that
    /// minimum. Booking the tomography at τ* and the temporal error as this minimum moves the
    /// delay-like part of the lag into the spatio-temporal covariance, where frozen flow makes
    /// it exact; the cross term the budget drops is at most 2√(residual × tomography)
    /// (Cauchy–Schwarz), so the smallest residual is the best horizon. For a type-1 loop τ* → τ_g
    /// ([`Loop::lag_frames`]; an integrator: 1/g). docs/system.md §Loop horizon.
    pub fn horizon_frames(&self, f_hz: &[f64], psd: &[f64], cap: f64) -> Result<(f64, f64)> {
        crate::psd::check_psd("psd", f_hz, psd)?;
        self.require_stable()?;
        if !(cap.is_finite() && cap >= 0.0) {
            return Err(Error::invalid("cap", cap, "a horizon bound ≥ 0 frames"));
        }
        let t = self.correction(f_hz);
        let mut buf = vec![0.0; f_hz.len()];
        let mut cost = |tau: f64| self.advanced_integral(f_hz, psd, &t, tau, &mut buf);
        // coarse scan (¼ frame), then golden-section refinement around the best node
        let n = (4.0 * 2.0 * cap).ceil().max(1.0) as usize;
        let grid: Vec<f64> = (0..=n).map(|i| -cap + 2.0 * cap * i as f64 / n as f64).collect();
        let (mut ib, mut cb) = (0, f64::INFINITY);
        for (i, &g) in grid.iter().enumerate() {
            let c = cost(g);
            if c < cb {
                (ib, cb) = (i, c);
            }
        }
        let (mut a, mut b) = (grid[ib.saturating_sub(1)], grid[(ib + 1).min(n)]);
        let r = 0.5 * (5f64.sqrt() - 1.0);
        let (mut x1, mut x2) = (b - r * (b - a), a + r * (b - a));
        let (mut f1, mut f2) = (cost(x1), cost(x2));
        for _ in 0..40 {
            if f1 < f2 {
                b = x2;
                (x2, f2) = (x1, f1);
                x1 = b - r * (b - a);
                f1 = cost(x1);
            } else {
                a = x1;
                (x1, f1) = (x2, f2);
                x2 = a + r * (b - a);
                f2 = cost(x2);
            }
        }
        let (x, fx) = if f1 < f2 { (x1, f1) } else { (x2, f2) };
        Ok(if fx < cb { (x, fx) } else { (grid[ib], cb) })
    }

    fn require_stable(&self) -> Result<()> {
        if self.is_stable()? {
            Ok(())
        } else {
            let worst = self
                .closed_loop_poles()?
                .iter()
                .map(|p| p.norm())
                .fold(0.0, f64::max);
            Err(Error::invalid(
                "loop",
                format!(
                    "{} at {} Hz, delay {} frames",
                    self.controller.name(),
                    self.frame_rate_hz,
                    self.delay_frames
                ),
                format!("the closed loop is unstable (largest pole modulus {worst:.6}); no residual exists"),
            ))
        }
    }

    /// Stable when every closed-loop pole is inside the unit circle, except neutral modes
    /// (see [`Loop::neutral_modes`]) which leave the residual bounded.
    pub fn is_stable(&self) -> Result<bool> {
        Ok(self.pole_census()?.0)
    }

    /// Number of closed-loop poles at z = 1 that the residual cannot see: two integrators
    /// driving the same actuator with no reference between them (cascaded handover 1: the
    /// instrument's low-pass path and C5 both integrate into M5). Their split drifts as a random
    /// walk under noise — a stroke and off-load concern, not a residual one.
    pub fn neutral_modes(&self) -> Result<usize> {
        Ok(self.pole_census()?.1)
    }

    /// (stable, neutral modes). Poles on or outside the unit circle away from z = 1 are
    /// unstable. Poles at z = 1 (within 1e-5: a Jordan block splits them by ~ε^{1/k}) are
    /// neutral when they are not poles of the residual's observable part (Kalman
    /// decomposition: A restricted to the Krylov space of (Aᵀ, corrᵀ)).
    fn pole_census(&self) -> Result<(bool, usize)> {
        let sys = self.closed_loop_matrix()?;
        let poles = sys.poles()?;
        let edge = |p: &c64| p.norm() >= 1.0 - 1e-12;
        let near_one = |p: &c64| (*p - 1.0).norm() < 1e-5;
        if !poles.iter().any(edge) {
            return Ok((true, 0));
        }
        if poles.iter().any(|p| edge(p) && !near_one(p)) {
            return Ok((false, 0));
        }
        let observable = sys.observable_poles()?;
        let stable = !observable.iter().any(edge);
        let at_one = |v: &[c64]| v.iter().filter(|p| near_one(p)).count();
        Ok((stable, at_one(&poles).saturating_sub(at_one(&observable))))
    }

    /// Closed-loop poles (z-plane) of the sampled loop.
    pub fn closed_loop_poles(&self) -> Result<Vec<c64>> {
        self.closed_loop_matrix()?.poles()
    }

    /// Closed-loop discrete system driven by (φ̄_k, η_k): state S, S' = A S + B_φ φ̄ + B_η η,
    /// residual r_k = φ̄_k − (correction averaged over frame k) = c_r·S + φ̄_k, u_k = c_u·S + d_u e_k.
    fn closed_loop_matrix(&self) -> Result<ClosedLoop> {
        let ss = &self.ss;
        let nc = ss.n;
        match self.mirrors {
            None => {
                let d = self.delay_frames.round() as usize;
                // State [xc (nc), u_{k−1} … u_{k−d} (d)]; e_k = φ_k + η_k − u_{k−d}.
                let n = nc + d;
                let mut a = vec![0.0; n * n];
                let mut b = vec![0.0; n];
                let last = n - 1;
                for i in 0..nc {
                    for j in 0..nc {
                        a[i * n + j] = ss.a[i * nc + j];
                    }
                    a[i * n + last] -= ss.b[i];
                    b[i] = ss.b[i];
                }
                // slot nc holds u_k = Cc xc + Dc e_k
                for j in 0..nc {
                    a[nc * n + j] = ss.c[j];
                }
                a[nc * n + last] -= ss.d;
                b[nc] = ss.d;
                for i in nc + 1..n {
                    a[i * n + i - 1] = 1.0;
                }
                let mut corr = vec![0.0; n];
                corr[last] = 1.0; // correction applied at k is u_{k−d}
                Ok(ClosedLoop {
                    n,
                    a,
                    b,
                    corr,
                    u_slot: nc,
                })
            }
            Some(mirrors) => self.hybrid_closed_loop(&mirrors),
        }
    }

    /// Exact sampled loop of the mirrors with the controller paths of the topology; the
    /// controller reads v = [measurement e, sensors…] (sensor rows over the plant states).
    fn hybrid_closed_loop(&self, mirrors: &Mirrors) -> Result<ClosedLoop> {
        let t = self.period();
        let tau = (self.delay_frames - 1.0) * t;
        let mut b = MimoBuilder::new(2);
        let e = b.input(0);
        let p4 = b.input(1);
        let (plant, outputs, sensors) = match self.topology {
            Topology::Single => {
                let u = b.siso(&self.ss, &e);
                (mirrors.split_plant(), vec![u], vec![])
            }
            Topology::DoubleStage => {
                let u4 = b.siso(&self.ss, &e);
                let u5 = b.siso(&self.stages[0], &p4);
                (
                    mirrors.double_stage_plant(),
                    vec![u4, u5],
                    vec![vec![1.0, 0.0, 0.0]],
                )
            }
            Topology::Cascaded {
                variant: 1, gamma, ..
            } => {
                // a path of zero weight gets no states (they would be pure modes at z = 1)
                let inst = if gamma < 1.0 {
                    b.siso(&self.ss, &e).scaled(1.0 - gamma)
                } else {
                    Sig::default()
                };
                let u4 = if gamma > 0.0 {
                    b.siso(&self.stages[0], &e.scaled(gamma))
                } else {
                    Sig::default()
                };
                let u5 = b.siso(&self.stages[1], &e.scaled(gamma).plus(&p4));
                (
                    mirrors.cascade_plant(),
                    vec![inst, u4, u5],
                    vec![vec![0.0, 0.0, 1.0, 0.0]],
                )
            }
            Topology::Cascaded {
                gamma, extra_frames, ..
            } => {
                let inst = if gamma < 1.0 {
                    b.siso(&self.ss, &e).scaled(1.0 - gamma)
                } else {
                    Sig::default()
                };
                let mix = b.delay(&e.scaled(gamma).plus(&inst), extra_frames);
                let u4 = b.siso(&self.stages[0], &mix);
                let u5 = b.siso(&self.stages[1], &mix.plus(&p4));
                (
                    mirrors.double_stage_plant(),
                    vec![u4, u5],
                    vec![vec![1.0, 0.0, 0.0]],
                )
            }
        };
        let nin = 1 + sensors.len();
        let ctrl = b.finish(&outputs, nin);
        sampled_closed_loop(&plant, &ctrl, &sensors, t, tau)
    }

    /// Time-domain simulation: `disturbance` are frame-averaged values φ̄_k, `noise` the
    /// measurement noise η_k (same length). Returns (residual r_k = φ̄_k − correction_k,
    /// command u_k). The loop starts at rest.
    pub fn simulate(&self, disturbance: &[f64], noise: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        if disturbance.len() != noise.len() {
            return Err(Error::invalid(
                "noise",
                format!("{} samples", noise.len()),
                format!("must match the disturbance ({} samples)", disturbance.len()),
            ));
        }
        for (name, v) in [("disturbance", disturbance), ("noise", noise)] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    format!("{name}[{i}]"),
                    v[i],
                    "samples must be finite",
                ));
            }
        }
        let cl = self.closed_loop_matrix()?;
        let n = cl.n;
        let mut s = vec![0.0; n];
        let mut next = vec![0.0; n];
        let mut res = Vec::with_capacity(disturbance.len());
        let mut cmd = Vec::with_capacity(disturbance.len());
        let uslot = cl.u_slot;
        for (&phi, &eta) in disturbance.iter().zip(noise) {
            let corr: f64 = cl.corr.iter().zip(&s).map(|(c, x)| c * x).sum();
            res.push(phi - corr);
            let e = phi + eta;
            for i in 0..n {
                let mut v = cl.b[i] * e;
                let row = &cl.a[i * n..(i + 1) * n];
                for j in 0..n {
                    v += row[j] * s[j];
                }
                next[i] = v;
            }
            std::mem::swap(&mut s, &mut next);
            cmd.push(s[uslot]);
        }
        Ok((res, cmd))
    }

    /// Gain, phase and modulus margins from the open-loop response on (0, f_s/2], located on a
    /// dense logarithmic grid and refined by bisection.
    pub fn margins(&self) -> Result<Margins> {
        self.margins_on(20000)
    }

    /// [`Loop::margins`] with `n` grid points (crossings are refined by bisection either way;
    /// a coarse grid can only miss crossings closer together than its spacing).
    pub fn margins_on(&self, n: usize) -> Result<Margins> {
        let grid = margin_grid(self.frame_rate_hz, n);
        let h: Vec<c64> = grid.iter().map(|&f| self.open_loop(f)).collect();
        self.margins_from(&grid, &h)
    }

    /// Margins from the open loop `h` sampled on the increasing `grid` (crossings refined by
    /// bisection on the exact response).
    fn margins_from(&self, grid: &[f64], h: &[c64]) -> Result<Margins> {
        self.margins_from_with(grid, h, true)
    }

    /// `refine`: locate crossings by bisection on the exact response; otherwise by linear
    /// interpolation in log f between grid points (error ~ (Δ ln f)², used in searches).
    fn margins_from_with(&self, grid: &[f64], h: &[c64], refine: bool) -> Result<Margins> {
        // unwrap phase
        let mut ph = vec![0.0; h.len()];
        ph[0] = h[0].arg();
        for i in 1..h.len() {
            let mut p = h[i].arg();
            while p - ph[i - 1] > PI {
                p -= 2.0 * PI;
            }
            while p - ph[i - 1] < -PI {
                p += 2.0 * PI;
            }
            ph[i] = p;
        }
        let mut gm = (f64::INFINITY, f64::NAN);
        let mut pm = (f64::INFINITY, f64::NAN);
        for i in 0..h.len() - 1 {
            // phase crossings of −180° (mod 360°)
            let k0 = ((ph[i] + PI) / (2.0 * PI)).floor();
            let k1 = ((ph[i + 1] + PI) / (2.0 * PI)).floor();
            if k0 != k1 {
                let target = -PI + 2.0 * PI * k0.max(k1);
                let (f, g) = if refine {
                    let f = bisect(grid[i], grid[i + 1], |f| {
                        self.unwrapped_phase_near(f, ph[i]) - target
                    });
                    (f, -20.0 * self.open_loop(f).norm().log10())
                } else {
                    let t = (target - ph[i]) / (ph[i + 1] - ph[i]);
                    let lf = grid[i].ln() + t * (grid[i + 1].ln() - grid[i].ln());
                    let lh = h[i].norm().ln() + t * (h[i + 1].norm().ln() - h[i].norm().ln());
                    (lf.exp(), -20.0 * lh / std::f64::consts::LN_10)
                };
                if g.abs() < gm.0.abs() || gm.0.is_infinite() {
                    gm = (g, f);
                }
            }
            let (m0, m1) = (h[i].norm_sqr() - 1.0, h[i + 1].norm_sqr() - 1.0);
            if m0 == 0.0 || m0 * m1 < 0.0 {
                let (f, p) = if refine {
                    let f = bisect(grid[i], grid[i + 1], |f| self.open_loop(f).norm() - 1.0);
                    (f, self.unwrapped_phase_near(f, ph[i]))
                } else {
                    let (l0, l1) = (h[i].norm().ln(), h[i + 1].norm().ln());
                    let t = l0 / (l0 - l1);
                    let lf = grid[i].ln() + t * (grid[i + 1].ln() - grid[i].ln());
                    (lf.exp(), ph[i] + t * (ph[i + 1] - ph[i]))
                };
                // margin = distance of the phase to the nearest −180° (mod 360°)
                let mut marg = (p + PI).rem_euclid(2.0 * PI);
                if marg > PI {
                    marg -= 2.0 * PI;
                }
                let deg = marg.to_degrees();
                if deg.abs() < pm.0.abs() || pm.0.is_infinite() {
                    pm = (deg, f);
                }
            }
        }
        let (mut mm, mut mf) = (f64::INFINITY, f64::NAN);
        for (i, hv) in h.iter().enumerate() {
            let d = (c64::new(1.0, 0.0) + hv).norm_sqr();
            if d < mm {
                mm = d;
                mf = grid[i];
            }
        }
        let mm = mm.sqrt();
        Ok(Margins {
            gain_db: gm.0,
            gain_hz: gm.1,
            phase_deg: pm.0,
            phase_hz: pm.1,
            modulus: mm,
            modulus_hz: mf,
        })
    }

    fn unwrapped_phase_near(&self, f: f64, reference: f64) -> f64 {
        let mut p = self.open_loop(f).arg();
        while p - reference > PI {
            p -= 2.0 * PI;
        }
        while p - reference < -PI {
            p += 2.0 * PI;
        }
        p
    }
}

/// num(w)/den(w) by Horner's rule.
fn horner_ratio(tf: &(Vec<f64>, Vec<f64>), w: c64) -> c64 {
    let ev = |c: &[f64]| c.iter().rev().fold(c64::new(0.0, 0.0), |acc, &v| acc * w + v);
    ev(&tf.0) / ev(&tf.1)
}

/// Merge weighted samples (f_i, w_i) into at most `n` log-spaced bins: (centroid, Σw) per bin.
fn compress_bins(f: &[f64], w: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    if f.len() <= n {
        return (f.to_vec(), w.to_vec());
    }
    let lo = f.iter().copied().find(|&x| x > 0.0).unwrap_or(1e-12).ln();
    let hi = f[f.len() - 1].max(1e-12).ln();
    let width = ((hi - lo) / n as f64).max(1e-300);
    let mut sw = vec![0.0; n];
    let mut swf = vec![0.0; n];
    for (&fi, &wi) in f.iter().zip(w) {
        let b = if fi > 0.0 {
            (((fi.ln() - lo) / width) as usize).min(n - 1)
        } else {
            0
        };
        sw[b] += wi;
        swf[b] += wi * fi;
    }
    let mut fo = Vec::with_capacity(n);
    let mut wo = Vec::with_capacity(n);
    for b in 0..n {
        if sw[b] > 0.0 {
            fo.push(swf[b] / sw[b]);
            wo.push(sw[b]);
        }
    }
    (fo, wo)
}

fn margin_grid(frame_rate_hz: f64, n: usize) -> Vec<f64> {
    let fmax = 0.5 * frame_rate_hz;
    let fmin = fmax * 1e-6;
    (0..=n)
        .map(|i| fmin * (fmax / fmin).powf(i as f64 / n as f64))
        .collect()
}

/// Precomputed plant factors on the three grids a tuning needs — the PSD grid compressed to
/// ≤ 300 bins (residual), a 384-point Gauss–Legendre grid on [0, f_s/2] (noise propagation)
/// and a 600-point log grid (margins, crossings interpolated in log f) — so that a candidate
/// costs one small complex solve per point. Used for the search only; the reported numbers come
/// from the exact methods.
pub struct Evaluator<'a> {
    problem: &'a TuneProblem<'a>,
    res: (Vec<PlantFactors>, Vec<f64>),
    npc: (Vec<PlantFactors>, Vec<f64>),
    marg: (Vec<PlantFactors>, Vec<f64>),
}

impl<'a> Evaluator<'a> {
    pub fn new(problem: &'a TuneProblem<'a>) -> Self {
        let fac = |f: f64| PlantFactors::at(f, problem.frame_rate_hz, problem.delay_frames, problem.mirrors);
        // Residual: the PSD's trapezoid weights, merged into ≤ 400 log-spaced bins, each
        // evaluated at its weight centroid (second-order accurate where |RTF|² varies little
        // across a bin; the search only needs the optimum's location).
        let fr = problem.f_hz;
        let nr = fr.len();
        let w_all: Vec<f64> = (0..nr)
            .map(|i| {
                let lo = if i > 0 { fr[i] - fr[i - 1] } else { 0.0 };
                let hi = if i + 1 < nr { fr[i + 1] - fr[i] } else { 0.0 };
                0.5 * (lo + hi) * problem.psd[i]
            })
            .collect();
        let (fres, wres) = compress_bins(fr, &w_all, 300);
        let fs = problem.frame_rate_hz;
        let (gx, gw) = crate::special::gauss_legendre(16);
        let panels = 24;
        let h = 0.5 * fs / panels as f64;
        let mut fn_ = Vec::with_capacity(panels * 16);
        let mut wn = Vec::with_capacity(panels * 16);
        for p in 0..panels {
            for (u, w) in gx.iter().zip(&gw) {
                fn_.push(p as f64 * h + 0.5 * h * (u + 1.0));
                wn.push(0.5 * h * w * 2.0 / fs);
            }
        }
        let fm = margin_grid(fs, 600);
        Evaluator {
            problem,
            res: (fres.iter().map(|&f| fac(f)).collect(), wres),
            npc: (fn_.iter().map(|&f| fac(f)).collect(), wn),
            marg: (fm.iter().map(|&f| fac(f)).collect(), fm),
        }
    }

    /// (total, residual, noise propagation, margins) of a candidate, or None if it is unstable
    /// or violates a margin.
    pub fn cost(&self, c: &Controller) -> Option<(f64, f64, f64, Margins)> {
        let p = self.problem;
        let lp = Loop::new(c.clone(), p.frame_rate_hz, p.delay_frames, p.mirrors).ok()?;
        if !lp.is_stable().ok()? {
            return None;
        }
        let h_of = |fac: &PlantFactors| lp.open_loop_at(fac);
        let hm: Vec<c64> = self.marg.0.iter().map(h_of).collect();
        let m = lp.margins_from_with(&self.marg.1, &hm, false).ok()?;
        // interpolated crossings: keep a small safety so that the exact check of the final
        // candidate (bisection on the exact response) cannot fall below the constraint
        if m.gain_db < p.min_gain_margin_db + 0.02 || m.phase_deg < p.min_phase_margin_deg + 0.1 {
            return None;
        }
        let one = c64::new(1.0, 0.0);
        let res: f64 = self
            .res
            .0
            .iter()
            .zip(&self.res.1)
            .map(|(fac, w)| w * (one / (one + h_of(fac))).norm_sqr())
            .sum();
        let npc: f64 = self
            .npc
            .0
            .iter()
            .zip(&self.npc.1)
            .map(|(fac, w)| {
                let h = h_of(fac);
                w * (h / fac.wfs / (one + h)).norm_sqr()
            })
            .sum();
        let total = res + p.noise_var * npc;
        total.is_finite().then_some((total, res, npc, m))
    }
}

/// Constraints and problem of a controller tuning.
#[derive(Clone, Debug)]
pub struct TuneProblem<'a> {
    /// One-sided disturbance PSD (signal units²/Hz) on a strictly increasing grid.
    pub f_hz: &'a [f64],
    pub psd: &'a [f64],
    /// Measurement-noise variance per frame (signal units²).
    pub noise_var: f64,
    pub frame_rate_hz: f64,
    pub delay_frames: f64,
    pub mirrors: Option<Mirrors>,
    pub min_gain_margin_db: f64,
    pub min_phase_margin_deg: f64,
}

/// Result of a tuning: the controller, its loop, and the budget it achieves.
#[derive(Clone, Debug)]
pub struct Tuned {
    pub controller: Controller,
    pub residual_var: f64,
    pub noise_propagation: f64,
    pub total_var: f64,
    pub margins: Margins,
}

impl TuneProblem<'_> {
    fn check(&self) -> Result<()> {
        crate::psd::check_psd("psd", self.f_hz, self.psd)?;
        if !(self.noise_var.is_finite() && self.noise_var >= 0.0) {
            return Err(Error::invalid(
                "noise_var",
                self.noise_var,
                "must be finite and ≥ 0",
            ));
        }
        for (name, v) in [
            ("min_gain_margin_db", self.min_gain_margin_db),
            ("min_phase_margin_deg", self.min_phase_margin_deg),
        ] {
            if !v.is_finite() {
                return Err(Error::invalid(name, v, "must be finite"));
            }
        }
        Ok(())
    }

    /// Total variance (residual + propagated noise) of a candidate, or None when it is
    /// unstable or violates a margin.
    pub fn evaluate(&self, c: &Controller) -> Option<Tuned> {
        let lp = Loop::new(c.clone(), self.frame_rate_hz, self.delay_frames, self.mirrors).ok()?;
        if !lp.is_stable().ok()? {
            return None;
        }
        let m = lp.margins_on(4000).ok()?;
        if m.gain_db < self.min_gain_margin_db || m.phase_deg < self.min_phase_margin_deg {
            return None;
        }
        let res = lp.residual_variance(self.f_hz, self.psd).ok()?;
        let npc = lp.noise_propagation().ok()?;
        let total = res + self.noise_var * npc;
        total.is_finite().then_some(Tuned {
            controller: c.clone(),
            residual_var: res,
            noise_propagation: npc,
            total_var: total,
            margins: m,
        })
    }
}

/// Minimise residual + propagated noise over the free parameters of `template`'s kind, subject
/// to stability and the margins: integrator gain (log scan, then golden section); double stage
/// (g4, g5) by Nelder–Mead from the best of a coarse scan; double
/// integrator + lead (g, ν0, a) by Nelder–Mead in log-parameters from the best of a coarse
/// scan; LQG by the scale κ of its measurement-noise variance (log scan then golden section;
/// κ = 1 is the unconstrained optimum when the AR model is exact, larger κ buys margin).
pub fn tune(template: &Controller, problem: &TuneProblem) -> Result<Tuned> {
    problem.check()?;
    let infeasible = || {
        Error::invalid(
            "controller",
            template.name(),
            format!(
                "no stable setting meets GM ≥ {} dB and PM ≥ {}° at {} Hz with {} frames of delay",
                problem.min_gain_margin_db,
                problem.min_phase_margin_deg,
                problem.frame_rate_hz,
                problem.delay_frames
            ),
        )
    };
    let ev = Evaluator::new(problem);
    let cost_of = |c: &Controller| ev.cost(c).map(|x| x.0).unwrap_or(f64::INFINITY);
    let best: Option<Controller> = match template {
        Controller::Integrator { leak, .. } => {
            let leak = *leak;
            let make = |lg: f64| Controller::Integrator { gain: lg.exp(), leak };
            scan_then_golden(|x| cost_of(&make(x)), (1e-3f64).ln(), (2.0f64).ln(), 40, 30).map(make)
        }
        Controller::Lqg { model, noise_var } => {
            let base = noise_var.max(1e-30);
            let make = |lk: f64| Controller::Lqg {
                model: model.clone(),
                noise_var: base * lk.exp(),
            };
            scan_then_golden(|x| cost_of(&make(x)), (1e-4f64).ln(), (1e8f64).ln(), 25, 24).map(make)
        }
        Controller::DoubleStage { .. } => {
            let make = |p: &[f64]| Controller::DoubleStage {
                g4: p[0].exp(),
                g5: p[1].exp(),
            };
            let cost = |p: &[f64]| cost_of(&make(p));
            let mut start: Option<(f64, [f64; 2])> = None;
            for &g4 in &[0.05, 0.1, 0.2, 0.3, 0.5, 0.7] {
                for &g5 in &[1e-3, 3e-3, 1e-2, 3e-2, 0.1] {
                    let p = [f64::ln(g4), f64::ln(g5)];
                    let c = cost(&p);
                    if c.is_finite() && start.is_none_or(|s| c < s.0) {
                        start = Some((c, p));
                    }
                }
            }
            start.map(|(_, p0)| make(&nelder_mead(&cost, &p0, 0.3, 200)))
        }
        Controller::DoubleIntegratorLead { .. } => {
            let fs = problem.frame_rate_hz;
            let make = |p: &[f64]| Controller::DoubleIntegratorLead {
                gain: p[0].exp(),
                nu0_hz: p[1].exp().min(0.45 * fs),
                a: 1.0 + p[2].exp(),
            };
            let cost = |p: &[f64]| cost_of(&make(p));
            // coarse scan for a feasible start
            let mut start: Option<(f64, [f64; 3])> = None;
            for &g in &[1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3] {
                for &nu in &[0.02 * fs, 0.05 * fs, 0.1 * fs] {
                    for &a in &[2.0, 5.0, 12.0] {
                        let p = [f64::ln(g), f64::ln(nu), f64::ln(a - 1.0)];
                        let c = cost(&p);
                        if c.is_finite() && start.is_none_or(|s| c < s.0) {
                            start = Some((c, p));
                        }
                    }
                }
            }
            start.map(|(_, p0)| make(&nelder_mead(&cost, &p0, 0.3, 300)))
        }
        Controller::Cascaded {
            variant,
            gamma,
            instrument,
            ..
        } => {
            let (variant, gamma) = (*variant, *gamma);
            if matches!(
                **instrument,
                Controller::DoubleStage { .. } | Controller::Cascaded { .. }
            ) {
                return Err(Error::invalid(
                    "instrument",
                    instrument.name(),
                    "the instrument controller of a cascaded handover is a single-path controller",
                ));
            }
            let fs = problem.frame_rate_hz;
            // the instrument's free parameters (logs), starting from its stand-alone tuning on
            // the split mirrors; then (ln g4, ln g5); γ is the user's weight [seed §3.5]
            let inst0 = tune(instrument, problem)
                .map(|t| t.controller)
                .unwrap_or_else(|_| (**instrument).clone());
            type Make = Box<dyn Fn(&[f64]) -> Controller>;
            let (p_inst, make_inst): (Vec<f64>, Make) = match inst0 {
                Controller::Integrator { gain, leak } => (
                    vec![gain.max(1e-6).ln()],
                    Box::new(move |p: &[f64]| Controller::Integrator {
                        gain: p[0].exp(),
                        leak,
                    }),
                ),
                Controller::DoubleIntegratorLead { gain, nu0_hz, a } => (
                    vec![gain.max(1e-9).ln(), nu0_hz.ln(), (a - 1.0).max(1e-6).ln()],
                    Box::new(move |p: &[f64]| Controller::DoubleIntegratorLead {
                        gain: p[0].exp(),
                        nu0_hz: p[1].exp().min(0.45 * fs),
                        a: 1.0 + p[2].exp(),
                    }),
                ),
                Controller::Lqg { model, noise_var } => {
                    let base = noise_var.max(1e-30);
                    (
                        vec![0.0],
                        Box::new(move |p: &[f64]| Controller::Lqg {
                            model: model.clone(),
                            noise_var: base * p[0].exp(),
                        }),
                    )
                }
                _ => unreachable!("checked above"),
            };
            let k = p_inst.len();
            let make = |p: &[f64]| Controller::Cascaded {
                variant,
                gamma,
                instrument: Box::new(make_inst(&p[..k])),
                g4: p[k].exp(),
                g5: p[k + 1].exp(),
            };
            let cost = |p: &[f64]| cost_of(&make(p));
            let mut start: Option<(f64, Vec<f64>)> = None;
            for &scale in &[1.0f64, 0.3, 0.1, 0.03] {
                for &g4 in &[0.05, 0.1, 0.2, 0.4] {
                    for &g5 in &[3e-3, 3e-2, 0.1] {
                        let mut p = p_inst.clone();
                        p[0] += scale.ln();
                        p.extend([f64::ln(g4), f64::ln(g5)]);
                        let c = cost(&p);
                        if c.is_finite() && start.as_ref().is_none_or(|s| c < s.0) {
                            start = Some((c, p));
                        }
                    }
                }
            }
            start.map(|(_, p0)| make(&nelder_mead(&cost, &p0, 0.3, 100 * (k + 2))))
        }
    };
    // Final numbers from the exact methods (20 000-point margins, 8192-point NPC).
    best.and_then(|c| problem.evaluate(&c)).ok_or_else(infeasible)
}

/// The M1-3 off-load transient [seed §3.1, Fig. 4]: the seed gives only its amplitude
/// (≈ 400 mas) and period (≈ 5 min). Shape adopted here (documented in docs/controllers.md):
/// a step of `amplitude` reached through a raised-cosine ramp of `rise_s`, repeated every
/// `period_s` with alternating sign (off-loads correct accumulated errors in both directions).
pub fn offload_transient(
    n: usize,
    frame_rate_hz: f64,
    amplitude: f64,
    rise_s: f64,
    period_s: f64,
    start_s: f64,
) -> Result<Vec<f64>> {
    positive("frame_rate_hz", frame_rate_hz)?;
    positive("rise_s", rise_s)?;
    positive("period_s", period_s)?;
    check_finite("amplitude", amplitude)?;
    if !(start_s.is_finite() && start_s >= 0.0) {
        return Err(Error::invalid("start_s", start_s, "must be finite and ≥ 0"));
    }
    if rise_s > period_s {
        return Err(Error::invalid(
            "rise_s",
            rise_s,
            format!("must not exceed period_s ({period_s})"),
        ));
    }
    let t_of = |k: usize| k as f64 / frame_rate_hz;
    Ok((0..n)
        .map(|k| {
            let t = t_of(k) - start_s;
            if t < 0.0 {
                return 0.0;
            }
            let cycle = (t / period_s).floor();
            let tc = t - cycle * period_s;
            // level before this cycle's off-load: alternating 0, A, 0, A, …
            let (from, to) = if (cycle as i64) % 2 == 0 {
                (0.0, amplitude)
            } else {
                (amplitude, 0.0)
            };
            let x = (tc / rise_s).min(1.0);
            from + (to - from) * 0.5 * (1.0 - (PI * x).cos())
        })
        .collect())
}

/// Prepared controller tables for the sky-coverage engine: for each candidate frame rate, the
/// tuned controller's residual and noise propagation over a log grid of measurement-noise
/// variances, so that a per-asterism look-up costs a few nanoseconds.
///
/// Built from one-parameter controller families (integrator gain; LQG with the AR model
/// identified at that frame rate and its noise variance R as the parameter): each family is
/// evaluated once per frame rate — residual r(θ), noise propagation p(θ), feasibility under the
/// margins — and for every noise level σ² the optimum of r(θ) + σ² p(θ) is located on the
/// family grid and refined by a parabola in log θ; the node then stores the exact residual and
/// noise propagation of that controller. A look-up at σ² takes the better of the two
/// neighbouring nodes' controllers evaluated at σ², so every returned budget is achieved by an
/// actual controller (an upper bound of the direct tuning, exact at the nodes; measured error
/// in docs/performance.md). Controllers with several free parameters (double integrator + lead,
/// double stage, cascaded handover) are tuned directly at every node with [`tune`] (in
/// parallel): slower to build (a few seconds), the same look-up.
#[derive(Clone, Debug)]
pub struct ControllerTable {
    pub frame_rates_hz: Vec<f64>,
    /// ln σ² of the nodes (uniform)
    ln_noise0: f64,
    d_ln_noise: f64,
    pub n_noise: usize,
    /// per (rate, node): residual variance, noise propagation, controller (None: infeasible)
    residual: Vec<f64>,
    npc: Vec<f64>,
    controllers: Vec<Option<Controller>>,
    /// Optional split of each node's residual over disturbance components (atmosphere, wind
    /// shake, vibrations…): components[node · n_components + c].
    components: Vec<f64>,
    pub n_components: usize,
    /// Per rate: the smallest residual over the feasible nodes (a lower bound of any budget
    /// at that rate, for pruning).
    min_residual: Vec<f64>,
    /// Per node: the loop horizon τ_g in frames (empty without
    /// [`ControllerTable::with_turbulence_horizon`]).
    horizon_frames: Vec<f64>,
}

/// Loop horizons are searched within ±10 frames (very sluggish loops at the noisiest nodes hit
/// the bound): the split of the residual into tomography at a horizon and the advanced
/// temporal term is an identity for any horizon; away from the best one only the cancellation
/// of the cross term the budget neglects weakens.
pub const HORIZON_CAP_FRAMES: f64 = 10.0;

/// Per rate: the smallest finite residual over its `n_noise` nodes (∞ if none).
fn min_per_rate(residual: &[f64], n_noise: usize) -> Vec<f64> {
    residual
        .chunks(n_noise)
        .map(|c| {
            c.iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// One frame rate's column of a table: residuals, noise propagations, controllers per node.
type RateColumn = (Vec<f64>, Vec<f64>, Vec<Option<Controller>>);

/// Family of a table: which parameter varies.
fn family_member(template: &Controller, model_at_rate: Option<&ArModel>, ln_theta: f64) -> Controller {
    match template {
        Controller::Integrator { leak, .. } => Controller::Integrator {
            gain: ln_theta.exp(),
            leak: *leak,
        },
        Controller::Lqg { model, .. } => Controller::Lqg {
            model: model_at_rate.unwrap_or(model).clone(),
            noise_var: ln_theta.exp(),
        },
        _ => unreachable!("checked by build"),
    }
}

impl ControllerTable {
    /// Build the table. `template` is an integrator or an LQG (its AR order is kept; the model
    /// is re-identified from the PSD at each frame rate). Noise variances are per frame, in
    /// the PSD's signal units², log-spaced over [noise_min, noise_max].
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        template: &Controller,
        f_hz: &[f64],
        psd: &[f64],
        frame_rates_hz: &[f64],
        delay_frames: f64,
        mirrors: Option<Mirrors>,
        min_gain_margin_db: f64,
        min_phase_margin_deg: f64,
        noise_min: f64,
        noise_max: f64,
        n_noise: usize,
    ) -> Result<Self> {
        crate::psd::check_psd("psd", f_hz, psd)?;
        // one-parameter families are scanned once per rate; other controllers are tuned at
        // every node (see `tuned_nodes`)
        let family = match template {
            Controller::Integrator { .. } => Some(((1e-3f64).ln(), (2.0f64).ln())),
            Controller::Lqg { .. } => Some(((noise_min * 1e-3).ln(), (noise_max * 1e3).ln())),
            _ => None,
        };
        if frame_rates_hz.is_empty() {
            return Err(Error::invalid(
                "frame_rates_hz",
                "[]",
                "at least one candidate frame rate",
            ));
        }
        for (i, &r) in frame_rates_hz.iter().enumerate() {
            positive(&format!("frame_rates_hz[{i}]"), r)?;
        }
        positive("noise_min", noise_min)?;
        positive("noise_max", noise_max)?;
        if noise_max <= noise_min || n_noise < 2 {
            return Err(Error::invalid(
                "noise_max",
                noise_max,
                format!("need noise_max > noise_min ({noise_min}) and n_noise ≥ 2 (got {n_noise})"),
            ));
        }
        let ln_noise0 = noise_min.ln();
        let d_ln_noise = (noise_max.ln() - ln_noise0) / (n_noise - 1) as f64;
        let Some((ln_lo, ln_hi)) = family else {
            // a template that cannot form a loop (e.g. a double stage without mirrors) is an
            // input error, not a table of infeasible nodes
            Loop::new(template.clone(), frame_rates_hz[0], delay_frames, mirrors)?;
            let nodes: Vec<(f64, f64, Option<Controller>)> = (0..frame_rates_hz.len() * n_noise)
                .into_par_iter()
                .map(|j| {
                    let problem = TuneProblem {
                        f_hz,
                        psd,
                        noise_var: (ln_noise0 + d_ln_noise * (j % n_noise) as f64).exp(),
                        frame_rate_hz: frame_rates_hz[j / n_noise],
                        delay_frames,
                        mirrors,
                        min_gain_margin_db,
                        min_phase_margin_deg,
                    };
                    match tune(template, &problem) {
                        Ok(t) => (t.residual_var, t.noise_propagation, Some(t.controller)),
                        Err(_) => (f64::NAN, f64::NAN, None),
                    }
                })
                .collect();
            if nodes.iter().all(|n| n.2.is_none()) {
                return Err(Error::invalid(
                    "controller",
                    template.name(),
                    format!(
                        "no setting meets GM ≥ {min_gain_margin_db} dB and PM ≥ {min_phase_margin_deg}° at any \
                         table node"
                    ),
                ));
            }
            let (mut residual, mut npc, mut controllers) = (Vec::new(), Vec::new(), Vec::new());
            for (r, p, c) in nodes {
                residual.push(r);
                npc.push(p);
                controllers.push(c);
            }
            return Ok(Self::from_nodes(
                frame_rates_hz,
                ln_noise0,
                d_ln_noise,
                n_noise,
                residual,
                npc,
                controllers,
            ));
        };
        let n_family = 64;
        let per_rate: Vec<Result<RateColumn>> = frame_rates_hz
            .par_iter()
            .map(|&rate| {
                let model = match template {
                    Controller::Lqg { model, .. } => {
                        Some(ArModel::fit(f_hz, psd, 1.0 / rate, model.coefs.len())?)
                    }
                    _ => None,
                };
                let problem = TuneProblem {
                    f_hz,
                    psd,
                    noise_var: 0.0,
                    frame_rate_hz: rate,
                    delay_frames,
                    mirrors,
                    min_gain_margin_db,
                    min_phase_margin_deg,
                };
                let ev = Evaluator::new(&problem);
                let xs: Vec<f64> = (0..n_family)
                    .map(|i| ln_lo + (ln_hi - ln_lo) * i as f64 / (n_family - 1) as f64)
                    .collect();
                let eval = |x: f64| {
                    ev.cost(&family_member(template, model.as_ref(), x))
                        .map(|c| (c.1, c.2))
                };
                let fam: Vec<Option<(f64, f64)>> = xs.iter().map(|&x| eval(x)).collect();
                // The margins cut the family into feasible intervals; the optimum often sits on a
                // cut, which is the same for every noise level: locate each cut by bisection
                // once and keep its feasible side as an extra member.
                let mut edges: Vec<(f64, (f64, f64))> = Vec::new();
                for j in 0..n_family - 1 {
                    if fam[j].is_some() != fam[j + 1].is_some() {
                        let (mut good, mut bad) = if fam[j].is_some() {
                            (xs[j], xs[j + 1])
                        } else {
                            (xs[j + 1], xs[j])
                        };
                        let mut val = fam[if fam[j].is_some() { j } else { j + 1 }].expect("feasible side");
                        for _ in 0..12 {
                            let mid = 0.5 * (good + bad);
                            match eval(mid) {
                                Some(v) => {
                                    good = mid;
                                    val = v;
                                }
                                None => bad = mid,
                            }
                        }
                        edges.push((good, val));
                    }
                }
                let mut res = vec![f64::NAN; n_noise];
                let mut npc = vec![f64::NAN; n_noise];
                let mut ctl = vec![None; n_noise];
                for k in 0..n_noise {
                    let s2 = (ln_noise0 + d_ln_noise * k as f64).exp();
                    let tot = |j: usize| fam[j].map(|(r, p)| r + s2 * p).unwrap_or(f64::INFINITY);
                    let jbest = match (0..n_family)
                        .filter(|&j| tot(j).is_finite())
                        .min_by(|&a, &b| tot(a).partial_cmp(&tot(b)).unwrap_or(std::cmp::Ordering::Equal))
                    {
                        Some(j) => j,
                        None => continue,
                    };
                    // parabola through the neighbours in ln θ, kept only if feasible and better
                    let mut best = (tot(jbest), fam[jbest].expect("feasible"), xs[jbest]);
                    if jbest > 0 && jbest + 1 < n_family {
                        let (y0, y1, y2) = (tot(jbest - 1), tot(jbest), tot(jbest + 1));
                        if y0.is_finite() && y2.is_finite() {
                            let den = y0 - 2.0 * y1 + y2;
                            if den > 0.0 {
                                let h = xs[1] - xs[0];
                                let x = xs[jbest] + 0.5 * h * (y0 - y2) / den;
                                if let Some(c) = ev.cost(&family_member(template, model.as_ref(), x)) {
                                    let t = c.1 + s2 * c.2;
                                    if t < best.0 {
                                        best = (t, (c.1, c.2), x);
                                    }
                                }
                            }
                        }
                    }
                    for &(x, (r, p)) in &edges {
                        let t = r + s2 * p;
                        if t < best.0 {
                            best = (t, (r, p), x);
                        }
                    }
                    // the table stores the exact budget of the chosen controller
                    let chosen = family_member(template, model.as_ref(), best.2);
                    let exact = Loop::new(chosen.clone(), rate, delay_frames, mirrors)
                        .and_then(|lp| Ok((lp.residual_variance(f_hz, psd)?, lp.noise_propagation()?)));
                    let (r, p) = exact.unwrap_or(best.1);
                    res[k] = r;
                    npc[k] = p;
                    ctl[k] = Some(chosen);
                }
                Ok((res, npc, ctl))
            })
            .collect();
        let mut residual = Vec::with_capacity(frame_rates_hz.len() * n_noise);
        let mut npcs = Vec::with_capacity(frame_rates_hz.len() * n_noise);
        let mut controllers = Vec::with_capacity(frame_rates_hz.len() * n_noise);
        for r in per_rate {
            let (a, b, c) = r?;
            residual.extend(a);
            npcs.extend(b);
            controllers.extend(c);
        }
        Ok(Self::from_nodes(
            frame_rates_hz,
            ln_noise0,
            d_ln_noise,
            n_noise,
            residual,
            npcs,
            controllers,
        ))
    }

    fn from_nodes(
        frame_rates_hz: &[f64],
        ln_noise0: f64,
        d_ln_noise: f64,
        n_noise: usize,
        residual: Vec<f64>,
        npcs: Vec<f64>,
        controllers: Vec<Option<Controller>>,
    ) -> Self {
        let min_residual = min_per_rate(&residual, n_noise);
        ControllerTable {
            frame_rates_hz: frame_rates_hz.to_vec(),
            ln_noise0,
            d_ln_noise,
            n_noise,
            residual,
            npc: npcs,
            controllers,
            components: Vec::new(),
            n_components: 0,
            min_residual,
            horizon_frames: Vec::new(),
        }
    }

    /// Split every node's residual over the disturbance `components` (PSDs on `f_hz`, summing
    /// to the table's PSD): ∫|RTF|²·PSD_c of the node's controller, for the budget's separate
    /// atmosphere / wind-shake / vibration terms.
    pub fn with_components(
        mut self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Result<Self> {
        let parts = self.split_components(f_hz, components, None, delay_frames, mirrors)?;
        self.n_components = components.len();
        self.components = parts.into_iter().flat_map(|p| p.1).collect();
        self.horizon_frames.clear();
        Ok(self)
    }

    /// [`ControllerTable::with_components`] where component `turbulence` is the frozen-flow
    /// atmosphere: every node gets its loop horizon τ* ([`Loop::horizon_frames`] on that
    /// component, within ±[`HORIZON_CAP_FRAMES`]) and that component's residual is the one
    /// left once the delay-like lag is booked in the tomography at τ*: ∫|1 − e^{i2πντ*}T|²·PSD.
    /// Each node's residual (which the node choice and the rate pruning use) becomes the sum
    /// of its components. docs/system.md §Loop horizon.
    pub fn with_turbulence_horizon(
        mut self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        turbulence: usize,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Result<Self> {
        if turbulence >= components.len() {
            return Err(Error::invalid(
                "turbulence",
                turbulence,
                format!(
                    "the index of the atmosphere among the {} components",
                    components.len()
                ),
            ));
        }
        let parts = self.split_components(f_hz, components, Some(turbulence), delay_frames, mirrors)?;
        for (node, (_, p)) in parts.iter().enumerate() {
            if self.controllers[node].is_some() {
                self.residual[node] = p.iter().sum();
            }
        }
        self.min_residual = min_per_rate(&self.residual, self.n_noise);
        self.horizon_frames = parts.iter().map(|p| p.0).collect();
        self.n_components = components.len();
        self.components = parts.into_iter().flat_map(|p| p.1).collect();
        Ok(self)
    }

    /// Per node: (horizon in frames, residual per component); the `turbulence` component (if
    /// any) at the node's horizon, the others through the plain RTF (NaN where infeasible).
    fn split_components(
        &self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        turbulence: Option<usize>,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Result<Vec<(f64, Vec<f64>)>> {
        for (i, c) in components.iter().enumerate() {
            crate::psd::check_psd(&format!("components[{i}]"), f_hz, c)?;
        }
        let n_noise = self.n_noise;
        let rates = &self.frame_rates_hz;
        Ok(self
            .controllers
            .par_iter()
            .enumerate()
            .map(|(node, ctl)| {
                let rate = rates[node / n_noise];
                let lp = ctl
                    .as_ref()
                    .and_then(|c| Loop::new(c.clone(), rate, delay_frames, mirrors).ok());
                let best = turbulence.and_then(|t| {
                    lp.as_ref()
                        .and_then(|l| l.horizon_frames(f_hz, &components[t], HORIZON_CAP_FRAMES).ok())
                });
                let comps = components
                    .iter()
                    .enumerate()
                    .map(|(c, psd)| match (Some(c) == turbulence, best) {
                        (true, Some(b)) => b.1,
                        (true, None) => f64::NAN,
                        (false, _) => lp
                            .as_ref()
                            .and_then(|l| l.residual_variance(f_hz, psd).ok())
                            .unwrap_or(f64::NAN),
                    })
                    .collect();
                (best.map_or(f64::NAN, |b| b.0), comps)
            })
            .collect())
    }

    /// Loop horizon τ_g of node `node` in frames (0 without
    /// [`ControllerTable::with_turbulence_horizon`], NaN when infeasible).
    #[inline]
    pub fn horizon_frames(&self, node: usize) -> f64 {
        self.horizon_frames.get(node).copied().unwrap_or(0.0)
    }

    /// Smallest and largest loop horizon over the feasible nodes, in seconds ((0, 0) without
    /// horizons).
    pub fn horizon_range_s(&self) -> (f64, f64) {
        let mut lo: f64 = 0.0;
        let mut hi: f64 = 0.0;
        for (node, &h) in self.horizon_frames.iter().enumerate() {
            if h.is_finite() {
                let s = h / self.frame_rates_hz[node / self.n_noise];
                lo = lo.min(s);
                hi = hi.max(s);
            }
        }
        (lo, hi)
    }

    /// Node chosen at (rate index, σ²): the better of the two neighbouring nodes' controllers
    /// evaluated at σ² (an index into the node arrays; its residual is NaN when infeasible).
    #[inline]
    pub fn select(&self, rate: usize, noise_var: f64) -> usize {
        let base = rate * self.n_noise;
        let u = ((noise_var.ln() - self.ln_noise0) / self.d_ln_noise).clamp(0.0, (self.n_noise - 1) as f64);
        let i = (u as usize).min(self.n_noise - 2);
        let t = |j: usize| self.residual[base + j] + noise_var * self.npc[base + j];
        // NaN (infeasible) compares false: prefer the finite one
        if t(i + 1) < t(i) || t(i).is_nan() {
            base + i + 1
        } else {
            base + i
        }
    }

    /// Smallest residual of any feasible controller at rate index `rate` (∞ if none).
    #[inline]
    pub fn min_residual(&self, rate: usize) -> f64 {
        self.min_residual[rate]
    }

    /// (residual, noise propagation) of node `node`.
    #[inline]
    pub fn node(&self, node: usize) -> (f64, f64) {
        (self.residual[node], self.npc[node])
    }

    /// Residual of node `node` on component `c` (NaN without [`ControllerTable::with_components`]).
    #[inline]
    pub fn component(&self, node: usize, c: usize) -> f64 {
        self.components
            .get(node * self.n_components + c)
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// (total, residual, noise propagation) at frame-rate index `rate` and per-frame noise
    /// variance σ² (the better of the two neighbouring nodes' controllers at σ²; beyond the
    /// grid, the end node's controller). NaN when no controller is feasible there.
    #[inline]
    pub fn lookup(&self, rate: usize, noise_var: f64) -> (f64, f64, f64) {
        let (r, p) = self.node(self.select(rate, noise_var));
        (r + noise_var * p, r, p)
    }

    /// The controller chosen at (rate, σ²) by [`ControllerTable::lookup`].
    pub fn controller(&self, rate: usize, noise_var: f64) -> Option<&Controller> {
        self.controllers[self.select(rate, noise_var)].as_ref()
    }

    /// The controller of node `node`.
    pub fn node_controller(&self, node: usize) -> Option<&Controller> {
        self.controllers[node].as_ref()
    }

    /// Noise variance of node k.
    pub fn noise_node(&self, k: usize) -> f64 {
        (self.ln_noise0 + self.d_ln_noise * k as f64).exp()
    }
}

struct ClosedLoop {
    n: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    /// correction averaged over the current frame = corr·S
    corr: Vec<f64>,
    /// index in S of the main path's latest command u_k (after a step)
    u_slot: usize,
}

impl ClosedLoop {
    fn poles(&self) -> Result<Vec<c64>> {
        let n = self.n;
        let m = faer::Mat::<f64>::from_fn(n, n, |i, j| self.a[i * n + j]);
        m.eigenvalues().map_err(|e| {
            Error::invalid(
                "loop",
                "closed-loop matrix",
                format!("eigenvalue computation failed: {e:?}"),
            )
        })
    }

    /// Poles of the part of the loop the residual sees: with Q an orthonormal basis of the
    /// observable subspace span{corrᵀ, Aᵀcorrᵀ, …} (Gram–Schmidt, twice, on the Krylov
    /// sequence; a direction is dependent below 1e-10 of its norm), the eigenvalues of QᵀAQ
    /// (the unobservable subspace is A-invariant, so QᵀAQ is the induced map on the quotient).
    fn observable_poles(&self) -> Result<Vec<c64>> {
        let n = self.n;
        let mut q: Vec<Vec<f64>> = Vec::new();
        let mut v = self.corr.clone();
        for _ in 0..n {
            let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm0 == 0.0 {
                break;
            }
            for _ in 0..2 {
                for b in &q {
                    let d: f64 = b.iter().zip(&v).map(|(x, y)| x * y).sum();
                    for (vi, bi) in v.iter_mut().zip(b) {
                        *vi -= d * bi;
                    }
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm < 1e-10 * norm0 {
                break;
            }
            v.iter_mut().for_each(|x| *x /= norm);
            // next Krylov direction Aᵀ q_k
            let next: Vec<f64> = (0..n)
                .map(|j| (0..n).map(|i| self.a[i * n + j] * v[i]).sum())
                .collect();
            q.push(v);
            v = next;
        }
        let r = q.len();
        let aq: Vec<Vec<f64>> = q
            .iter()
            .map(|b| {
                (0..n)
                    .map(|i| (0..n).map(|j| self.a[i * n + j] * b[j]).sum())
                    .collect()
            })
            .collect();
        let m = faer::Mat::<f64>::from_fn(r, r, |i, j| q[i].iter().zip(&aq[j]).map(|(x, y)| x * y).sum());
        m.eigenvalues().map_err(|e| {
            Error::invalid(
                "loop",
                "observable part of the closed loop",
                format!("eigenvalue computation failed: {e:?}"),
            )
        })
    }
}

/// Continuous actuator plant: x' = A x + B u (u: `ni` held commands), correction = corr·x.
struct Plant {
    np: usize,
    ni: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    corr: Vec<f64>,
}

/// Discrete MIMO controller x' = A x + B v, u = C x + D v (row-major), v = [measurement,
/// sensors…], u the plant commands.
struct Mimo {
    n: usize,
    nin: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
}

/// A signal of a controller under construction, linear in its states (`x`) and inputs (`v`).
#[derive(Clone, Debug, Default)]
struct Sig {
    x: Vec<f64>,
    v: Vec<f64>,
}

impl Sig {
    fn scaled(&self, k: f64) -> Sig {
        Sig {
            x: self.x.iter().map(|a| a * k).collect(),
            v: self.v.iter().map(|a| a * k).collect(),
        }
    }
    fn plus(&self, o: &Sig) -> Sig {
        let add = |a: &[f64], b: &[f64]| -> Vec<f64> {
            (0..a.len().max(b.len()))
                .map(|i| a.get(i).copied().unwrap_or(0.0) + b.get(i).copied().unwrap_or(0.0))
                .collect()
        };
        Sig {
            x: add(&self.x, &o.x),
            v: add(&self.v, &o.v),
        }
    }
    fn add_state(&mut self, i: usize, k: f64) {
        if self.x.len() <= i {
            self.x.resize(i + 1, 0.0);
        }
        self.x[i] += k;
    }
}

/// Builds one MIMO realisation from SISO blocks sharing their inputs, so that a controller
/// feeding several commands (the instrument's C in a cascaded handover) has one set of states
/// (duplicated integrators would add spurious neutral modes at z = 1).
struct MimoBuilder {
    nin: usize,
    /// next-state expression of each state
    next: Vec<Sig>,
}

impl MimoBuilder {
    fn new(nin: usize) -> Self {
        MimoBuilder {
            nin,
            next: Vec::new(),
        }
    }
    fn input(&self, k: usize) -> Sig {
        let mut v = vec![0.0; self.nin];
        v[k] = 1.0;
        Sig { x: Vec::new(), v }
    }
    /// Output of the SISO `ss` driven by `inp`.
    fn siso(&mut self, ss: &StateSpace, inp: &Sig) -> Sig {
        let base = self.next.len();
        for r in 0..ss.n {
            let mut row = inp.scaled(ss.b[r]);
            for k in 0..ss.n {
                row.add_state(base + k, ss.a[r * ss.n + k]);
            }
            self.next.push(row);
        }
        let mut out = inp.scaled(ss.d);
        for k in 0..ss.n {
            out.add_state(base + k, ss.c[k]);
        }
        out
    }
    /// `inp` delayed by `frames` frames.
    fn delay(&mut self, inp: &Sig, frames: usize) -> Sig {
        let mut cur = inp.clone();
        for _ in 0..frames {
            let i = self.next.len();
            self.next.push(cur);
            cur = Sig::default();
            cur.add_state(i, 1.0);
        }
        cur
    }
    fn finish(self, outputs: &[Sig], nin: usize) -> Mimo {
        let n = self.next.len();
        let get = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        let mut m = Mimo {
            n,
            nin,
            a: vec![0.0; n * n],
            b: vec![0.0; n * nin],
            c: vec![0.0; outputs.len() * n],
            d: vec![0.0; outputs.len() * nin],
        };
        for (i, row) in self.next.iter().enumerate() {
            for j in 0..n {
                m.a[i * n + j] = get(&row.x, j);
            }
            for k in 0..nin {
                m.b[i * nin + k] = get(&row.v, k);
            }
        }
        for (o, sig) in outputs.iter().enumerate() {
            for j in 0..n {
                m.c[o * n + j] = get(&sig.x, j);
            }
            for k in 0..nin {
                m.d[o * nin + k] = get(&sig.v, k);
            }
        }
        m
    }
}

/// Exact sampled closed loop of a continuous plant driven by a discrete MIMO controller through
/// zero-order holds delayed by τ, seen by a sensor integrating the correction over each frame.
/// With τ = n_d T + τ_f, the command of frame k is held from kT + τ: over [kT, kT + τ_f) the plant
/// sees u_{k−n_d−1}, then u_{k−n_d}. Sub-interval maps come from the exponential of the
/// augmented matrix [[A, B, 0], [0, 0, 0], [corr, 0, 0]] [Van Loan 1978]. State
/// S = [x (np), z (∫ correction over the last frame), controller state, per command: history
/// u_{k−1} … u_{k−n_d−1}]; the controller reads v = [e, sensor rows · x sampled at frame times],
/// and the exogenous input w = φ̄ + η enters through e = w − z/T.
fn sampled_closed_loop(
    plant: &Plant,
    ctrl: &Mimo,
    sensors: &[Vec<f64>],
    t: f64,
    tau: f64,
) -> Result<ClosedLoop> {
    let (np, ni) = (plant.np, plant.ni);
    debug_assert_eq!(ctrl.c.len(), ni * ctrl.n);
    debug_assert_eq!(ctrl.nin, 1 + sensors.len());
    let nd = (tau / t + 1e-12).floor() as usize;
    let tf = (tau - nd as f64 * t).max(0.0);
    let na = np + ni + 1;
    let seg = |h: f64| -> Vec<f64> {
        let mut m = vec![0.0; na * na];
        for i in 0..np {
            for j in 0..np {
                m[i * na + j] = plant.a[i * np + j] * h;
            }
            for j in 0..ni {
                m[i * na + np + j] = plant.b[i * ni + j] * h;
            }
            m[(na - 1) * na + i] = plant.corr[i] * h;
        }
        expm(&m, na)
    };
    let (ea, eb) = (seg(tf), seg(t - tf));
    // blocks of an augmented exponential: Φ = E[0..np, 0..np], Γ = E[0..np, np..np+ni],
    // Ψ = E[last, 0..np], Λ = E[last, np..np+ni]
    let phi_of = |e: &[f64], i: usize, j: usize| e[i * na + j];
    let gam_of = |e: &[f64], i: usize, j: usize| e[i * na + np + j];
    let psi_of = |e: &[f64], j: usize| e[(na - 1) * na + j];
    let lam_of = |e: &[f64], j: usize| e[(na - 1) * na + np + j];
    // frame map: Φ = Φb Φa, Γ_old = Φb Γa, Γ_new = Γb, Ψ = Ψa + Ψb Φa, Λ_old = Λa + Ψb Γa, Λ_new = Λb
    let mut phi = vec![0.0; np * np];
    let mut g_old = vec![0.0; np * ni];
    let mut psi = vec![0.0; np];
    let mut l_old = vec![0.0; ni];
    for i in 0..np {
        for j in 0..np {
            phi[i * np + j] = (0..np).map(|k| phi_of(&eb, i, k) * phi_of(&ea, k, j)).sum();
        }
        for j in 0..ni {
            g_old[i * ni + j] = (0..np).map(|k| phi_of(&eb, i, k) * gam_of(&ea, k, j)).sum();
        }
        psi[i] = psi_of(&ea, i) + (0..np).map(|k| psi_of(&eb, k) * phi_of(&ea, k, i)).sum::<f64>();
    }
    for j in 0..ni {
        l_old[j] = lam_of(&ea, j) + (0..np).map(|k| psi_of(&eb, k) * gam_of(&ea, k, j)).sum::<f64>();
    }
    let nh = nd + 1;
    let iz = np;
    let ic = np + 1;
    let nc = ctrl.n;
    let hist = |j: usize| ic + nc + j * nh;
    let n = ic + nc + ni * nh;
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n];
    // controller inputs as rows over S with their w-coefficients: e = w − z/T, sensors = row·x
    let mut vrows: Vec<(Vec<f64>, f64)> = Vec::with_capacity(ctrl.nin);
    let mut erow = vec![0.0; n];
    erow[iz] = -1.0 / t;
    vrows.push((erow, 1.0));
    for srow in sensors {
        let mut r = vec![0.0; n];
        r[..np].copy_from_slice(srow);
        vrows.push((r, 0.0));
    }
    // controller state update: x' = Ac x + Bc v
    for r in 0..nc {
        for k in 0..nc {
            a[(ic + r) * n + ic + k] += ctrl.a[r * nc + k];
        }
        for (q, (vr, vd)) in vrows.iter().enumerate() {
            let bq = ctrl.b[r * ctrl.nin + q];
            for k in 0..n {
                a[(ic + r) * n + k] += bq * vr[k];
            }
            b[ic + r] += bq * vd;
        }
    }
    // commands u_j = Cc x + Dc v, their history, and the (old, new) rows the plant sees
    let mut new_rows = Vec::with_capacity(ni);
    let mut old_rows = Vec::with_capacity(ni);
    for j in 0..ni {
        let ih = hist(j);
        let mut urow = vec![0.0; n];
        for k in 0..nc {
            urow[ic + k] += ctrl.c[j * nc + k];
        }
        let mut ud = 0.0;
        for (q, (vr, vd)) in vrows.iter().enumerate() {
            let dq = ctrl.d[j * ctrl.nin + q];
            for k in 0..n {
                urow[k] += dq * vr[k];
            }
            ud += dq * vd;
        }
        // history shift: H'[0] = u_k, H'[i] = H[i−1]
        for k in 0..n {
            a[ih * n + k] += urow[k];
        }
        b[ih] += ud;
        for i in 1..nh {
            a[(ih + i) * n + ih + i - 1] = 1.0;
        }
        let (new_row, new_d) = if nd == 0 {
            (urow, ud)
        } else {
            let mut r = vec![0.0; n];
            r[ih + nd - 1] = 1.0;
            (r, 0.0)
        };
        let mut old_row = vec![0.0; n];
        old_row[ih + nd] = 1.0;
        new_rows.push((new_row, new_d));
        old_rows.push(old_row);
    }
    // plant and integrated correction
    for i in 0..np {
        for k in 0..np {
            a[i * n + k] += phi[i * np + k];
        }
        for j in 0..ni {
            let gn = gam_of(&eb, i, j);
            for k in 0..n {
                a[i * n + k] += g_old[i * ni + j] * old_rows[j][k] + gn * new_rows[j].0[k];
            }
            b[i] += gn * new_rows[j].1;
        }
    }
    for k in 0..np {
        a[iz * n + k] += psi[k];
    }
    for j in 0..ni {
        let ln = lam_of(&eb, j);
        for k in 0..n {
            a[iz * n + k] += l_old[j] * old_rows[j][k] + ln * new_rows[j].0[k];
        }
        b[iz] += ln * new_rows[j].1;
    }
    let mut corr = vec![0.0; n];
    corr[iz] = 1.0 / t;
    Ok(ClosedLoop {
        n,
        a,
        b,
        corr,
        u_slot: hist(0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn integrator(g: f64, d: f64) -> Loop {
        Loop::new(Controller::Integrator { gain: g, leak: 0.0 }, 500.0, d, None).unwrap()
    }

    #[test]
    fn integrator_noise_propagation_closed_forms() {
        for g in [0.1, 0.3, 0.5, 0.8] {
            let npc = integrator(g, 2.0).noise_propagation().unwrap();
            let expect = g * (1.0 + g) / ((1.0 - g) * (2.0 + g));
            assert!((npc / expect - 1.0).abs() < 1e-9, "g={g}: {npc} vs {expect}");
        }
        for g in [0.2, 0.9, 1.5] {
            let npc = integrator(g, 1.0).noise_propagation().unwrap();
            assert!((npc / (g / (2.0 - g)) - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn integrator_lag_is_one_over_gain() {
        // Closed form: T = g z^{-d}/(1 − z^{-1} + g z^{-d}) has phase −ω/g + O(ω³) whatever d
        // (expand z = e^{iω}); 1e-6 covers the O(ω²) of the numerical derivative at 1e-5 f_s.
        for (g, d) in [(0.5, 2.0), (0.2, 2.0), (0.9, 1.0), (0.3, 3.0)] {
            let tau = integrator(g, d).lag_frames().unwrap();
            assert!((tau * g - 1.0).abs() < 1e-6, "g={g} d={d}: τ = {tau}");
        }
    }

    #[test]
    fn advanced_residual_limits() {
        // Δ = 0 is the plain residual (identical code path up to the phase factor: 1e-12);
        // g = 1, d = 1 gives T = z^{-1}, so advancing the input by one frame corrects it
        // exactly: the advanced residual vanishes (to rounding, 1e-20 of the PSD's variance).
        let f: Vec<f64> = (1..2000).map(|i| i as f64 * 0.1).collect();
        // a tilt-like spectrum: flat below 1 Hz, f^{-17/3} above (Conan et al. 1995)
        let psd: Vec<f64> = f.iter().map(|&x| (1.0 + x * x).powf(-17.0 / 6.0)).collect();
        let lp = integrator(0.4, 2.0);
        let a = lp.residual_variance(&f, &psd).unwrap();
        let b = lp.residual_variance_advanced(&f, &psd, 0.0).unwrap();
        assert!((a - b).abs() <= 1e-12 * a);
        let c = lp.residual_variance_advanced(&f, &psd, 1e-9).unwrap();
        assert!((a - c).abs() <= 1e-6 * a, "{a} vs {c}");
        let var = crate::psd::integrate(&f, &psd);
        let exact = integrator(1.0, 1.0)
            .residual_variance_advanced(&f, &psd, 1.0)
            .unwrap();
        assert!(exact.abs() < 1e-20 * var, "{exact}");
        // the best-fitting horizon of an integrator is its lag 1/g (first order in ν/f_s: 1 %
        // for a spectrum concentrated below a few Hz), its residual is the advanced residual there and
        // is below the residual at horizons a frame either side
        let (tau, best) = lp.horizon_frames(&f, &psd, 10.0).unwrap();
        assert!((tau * 0.4 - 1.0).abs() < 1e-2, "τ* = {tau}");
        let at = |k: f64| lp.residual_variance_advanced(&f, &psd, k).unwrap();
        assert!((best - at(tau)).abs() <= 1e-12 * best);
        assert!(best < at(tau - 1.0) && best < at(tau + 1.0) && best < a);
        assert!(lp.residual_variance_advanced(&f, &psd, f64::NAN).is_err());
    }

    #[test]
    fn integrator_stability_limits() {
        assert!(integrator(0.99, 2.0).is_stable().unwrap());
        assert!(!integrator(1.01, 2.0).is_stable().unwrap());
        assert!(integrator(1.99, 1.0).is_stable().unwrap());
        assert!(!integrator(2.01, 1.0).is_stable().unwrap());
        assert!(integrator(1.5, 2.0).noise_propagation().is_err());
    }

    #[test]
    fn integrator_gain_margin_is_one_over_g() {
        for g in [0.2, 0.5] {
            let m = integrator(g, 2.0).margins().unwrap();
            assert!((m.gain_db - 20.0 * (1.0 / g).log10()).abs() < 1e-6, "{m:?}");
        }
    }

    #[test]
    fn transfer_function_equals_state_space_response() {
        // LQG-AR2 (n = 4), DI + lead (n = 3): Faddeev–LeVerrier TF vs the direct solve
        let model = ArModel {
            coefs: vec![1.95, -0.96],
            noise_var: 1.0,
        };
        for c in [
            Controller::Lqg {
                model,
                noise_var: 3.0,
            },
            Controller::DoubleIntegratorLead {
                gain: 0.05,
                nu0_hz: 40.0,
                a: 8.0,
            },
        ] {
            let ss = c.state_space(500.0, 2.0).unwrap();
            let tf = ss.to_tf();
            for f in [0.1, 3.0, 47.0, 249.0] {
                let z = c64::new(0.0, 2.0 * PI * f / 500.0).exp();
                let (a, b) = (ss.freq(z), horner_ratio(&tf, z.inv()));
                assert!((a - b).norm() < 1e-9 * a.norm().max(1.0), "{f}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn cascaded_neutral_mode_is_seen_only_where_it_exists() {
        // variant 1: instrument low-pass path and C5 both integrate into M5 → one neutral pole
        let casc = |variant: u8, g: f64, g4: f64, g5: f64| {
            Loop::new(
                Controller::Cascaded {
                    variant,
                    gamma: 0.5,
                    instrument: Box::new(Controller::Integrator { gain: g, leak: 0.0 }),
                    g4,
                    g5,
                },
                500.0,
                2.0,
                Some(Mirrors::elt(10.0)),
            )
            .unwrap()
        };
        let v1 = casc(1, 0.3, 0.2, 0.03);
        assert!(v1.is_stable().unwrap());
        assert_eq!(v1.neutral_modes().unwrap(), 1);
        let v2 = casc(2, 0.033, 0.53, 0.062);
        assert!(v2.is_stable().unwrap());
        assert_eq!(v2.neutral_modes().unwrap(), 0);
        // an unstable cascade stays unstable
        assert!(!casc(2, 3.0, 0.5, 0.1).is_stable().unwrap());
    }
}
