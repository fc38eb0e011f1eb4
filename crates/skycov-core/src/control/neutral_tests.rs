//! The noise propagation of a loop with neutral modes (cascaded handover 1: the instrument's
//! low-pass path and C5 both integrate into M5) against an independent frequency-domain
//! evaluation, on the smallest case that reached Python as a negative variance
//! (docs/validation.md, cascaded_1 faint on axis).

use super::closed_loop::ClosedLoop;
use super::intersample::Window;
use super::mirrors::PlantFactors;
use super::state_space::horner_ratio;
use super::{Controller, Loop, Mirrors};
use crate::math::linalg::{invert, matmul};
use faer::c64;

/// The node of the HARMONI preset's tip table (50 Hz, noise variance 1e-4 mas², 4-node grid)
/// that the tuning chose when the noise gain came out at −7116: DI + lead instrument,
/// γ = ½, g4 ≈ 0.197, g5 ≈ 0.109, on the ELT mirrors with 2 frames of delay.
fn failing_node() -> Loop {
    let c = Controller::Cascaded {
        variant: 1,
        gamma: 0.5,
        instrument: Box::new(Controller::DoubleIntegratorLead {
            gain: 0.053644290424845906,
            nu0_hz: 5.125644182988245,
            a: 64.80636866192503,
        }),
        g4: 0.1969401180923481,
        g5: 0.10853747571234501,
    };
    Loop::new(c, 50.0, 2.0, Some(Mirrors::elt(10.0))).unwrap()
}

/// NPC = T ∫_{−f_s/2}^{f_s/2} Σ_m |A_m(f)|² / |h_wfs(f)|² df, written here image by image from
/// the sampled-data response of the loop (Åström & Wittenmark §7.5): a unit sample sequence
/// e^{i2πfkT} of measurement noise gives the continuous correction Σ_m A_m e^{i2πf_m t}/h_wfs(f)
/// with A_m = h_wfs(f) h_sys(f_m)/(1 + L_d), L_d = Σ_m h_wfs(f_m) h_sys(f_m), the off-load sensor
/// reading M4 at the frame instants (Σ_m of its response), |m| ≤ `images`; white noise of
/// variance σ² per frame has the two-sided density σ² T on the Nyquist band. Gauss–Legendre
/// (32 points) on `panels` log-spaced panels over [1e-6, f_s/2] (the integrand is even in f).
/// The loop's own `tone_response` folds 32 images each side: at 50 Hz its tail (∝ M⁻³) is
/// 2.2e-4 of this NPC — the budget's rejection keeps 32 (docs/controllers.md).
fn image_sum_npc(lp: &Loop, panels: usize, images: i64) -> f64 {
    let fs = lp.frame_rate_hz;
    let integrand = |f: f64| -> f64 {
        let fac: Vec<PlantFactors> = (-images..=images)
            .map(|m| PlantFactors::at(f + m as f64 * fs, fs, lp.delay_frames, lp.mirrors))
            .collect();
        let at = fac[images as usize];
        let w = at.z.inv();
        let st: Vec<c64> = lp.stage_tf.iter().map(|tf| horner_ratio(tf, w)).collect();
        let c = horner_ratio(&lp.tf, w);
        let p4 = fac.iter().fold([c64::new(0.0, 0.0); 2], |[a, b], f| {
            let [x, y] = f.m4_sample();
            [a + x, b + y]
        });
        let sys: Vec<c64> = fac
            .iter()
            .map(|f| f.command_response(lp.topology, c, &st, Some(p4)))
            .collect();
        let l_d: c64 = fac.iter().zip(&sys).map(|(f, s)| f.wfs * s).sum();
        let k = c64::new(1.0, 0.0) / (c64::new(1.0, 0.0) + l_d);
        sys.iter().map(|s| (k * s).norm_sqr()).sum()
    };
    let (x, w) = crate::special::gauss_legendre(32);
    let (lo, hi): (f64, f64) = (1e-6, 0.5 * fs);
    let mut acc = 0.0;
    for p in 0..panels {
        let a = lo * (hi / lo).powf(p as f64 / panels as f64);
        let b = lo * (hi / lo).powf((p + 1) as f64 / panels as f64);
        for (u, wu) in x.iter().zip(&w) {
            acc += 0.5 * (b - a) * wu * integrand(0.5 * (a + b) + 0.5 * (b - a) * u);
        }
    }
    2.0 * acc / fs
}

/// The frame average of the pointwise variances Var c(θT) (forms from e^{Mh} of the mirrors'
/// generator alone, no Gramian): composite Gauss–Legendre, 64 panels × 8 points over the frame
/// (M4 rings ten periods per 50 Hz frame).
fn pointwise_mean(lp: &Loop) -> f64 {
    let (x, w) = crate::special::gauss_legendre(8);
    let panels = 64;
    let th: Vec<f64> = (0..panels)
        .flat_map(|p| {
            x.iter()
                .map(move |u| (p as f64 + 0.5 * (u + 1.0)) / panels as f64)
        })
        .collect();
    let wt: Vec<f64> = (0..panels)
        .flat_map(|_| w.iter().map(|v| 0.5 * v / panels as f64))
        .collect();
    let v = lp.noise_variance_at(&th).unwrap();
    v.iter().zip(&wt).map(|(a, b)| a * b).sum()
}

#[test]
fn a_neutral_jordan_block_does_not_make_the_noise_gain_negative() {
    // The closed-loop matrix of this node has a neutral double pole at z = 1 that rounding
    // splits to 1 ± 2.7e-8 i (modulus 1 − 2.3e-12): before, the census took the pair for a
    // strictly stable mode and the sum returned −7116 (the tuning then chose this node for its
    // "negative noise" and the budget reached Python below zero). Three routes to its NPC:
    // (1) the code's, the time-domain Gramian on the invariant complement of the poles at
    // z = 1; (2) the image sum above, 400 images each side (its tail ∝ M⁻³: 1.5e-6 at 200
    // images; 128 panels, converged to < 1e-9); (3) the frame
    // mean of the pointwise variances (no Gramian). Until 2026-12-22 (1) gave 0.5643955 and
    // the test's image sum, on `tone_response`'s 32 images, 0.5645496 — the "2.7e-4 gap" was
    // the Gramian's rounding on the 50 Hz frame (+6.9e-5; `MirrorWindow::gramian`) and the
    // 32-image truncation (+2.2e-4). Now (1) is 0.5643262, (2) within 5e-7 relative (measured
    // 1.25e-7: the tail left at 400 images) and (3) within 1e-8 (measured 1.1e-11).
    let lp = failing_node();
    assert_eq!(lp.neutral_modes().unwrap(), 2, "the handover's neutral pair");
    let npc = lp.noise_propagation().unwrap();
    let truth = image_sum_npc(&lp, 128, 400);
    let mean = pointwise_mean(&lp);
    eprintln!(
        "NPC {npc:.9} image sum {truth:.9} ({:+.2e}) pointwise mean {mean:.9} ({:+.2e})",
        npc / truth - 1.0,
        mean / npc - 1.0
    );
    assert!((npc / truth - 1.0).abs() < 5e-7, "{npc} vs {truth}");
    assert!((mean / npc - 1.0).abs() < 1e-8, "{mean} vs {npc}");
    assert!((npc - 0.5643262).abs() < 1e-6, "{npc}");
}

#[test]
fn a_held_state_has_the_energy_of_its_square() {
    // Closed form: once the loop has settled under a constant input (the integrators null the
    // measured residual, so the frame-averaged correction is the input) every state is constant
    // and the continuous correction inside the frame equals its frame average — the Gramian's
    // (1/T)∫c² must be c̄² (exactly, up to rounding: 1e-12). Before the Gramian's doublings it
    // read 1.000126 c̄² on this 50 Hz node (e^{−Mᵀh} of the whole frame in the Van Loan block).
    // The 50 Hz integrator on the split mirrors as well.
    let integ = Loop::new(
        Controller::Integrator { gain: 0.3, leak: 0.0 },
        50.0,
        2.0,
        Some(Mirrors::elt(10.0)),
    )
    .unwrap();
    for lp in [failing_node(), integ] {
        let mut st = lp.stepper_with_instants(4).unwrap();
        for _ in 0..3000 {
            st.step(1.0);
        }
        let (c, ms) = (st.correction(), st.mean_square_correction());
        eprintln!("{}: c̄ {c:.15} (1/T)∫c² {ms:.15}", lp.controller.name());
        assert!((c - 1.0).abs() < 1e-9, "{c}");
        assert!((ms / (c * c) - 1.0).abs() < 1e-12, "{ms} vs {c}²");
    }
}

#[test]
fn the_image_sum_is_the_integrators_noise_gain() {
    // The same quadrature on a loop without neutral modes (the end-to-end matrix's 800 Hz
    // integrator on the mirrors, whose NPC intersample.rs checks against its own image sum to
    // 5e-8): 0.530526, within 1e-8 with 200 images (measured 2e-9; with 32 images, 9e-8).
    let lp = Loop::new(
        Controller::Integrator {
            gain: 0.49,
            leak: 0.0,
        },
        800.0,
        2.0,
        Some(Mirrors::elt(10.0)),
    )
    .unwrap();
    let npc = lp.noise_propagation().unwrap();
    let truth = image_sum_npc(&lp, 128, 200);
    eprintln!(
        "integrator NPC {npc:.10} image sum {truth:.10} ({:+.2e})",
        npc / truth - 1.0
    );
    assert!((npc / truth - 1.0).abs() < 1e-8, "{npc} vs {truth}");
    assert!((npc - 0.530526).abs() < 1e-6, "{npc}");
}

/// A discrete closed loop (held correction) in modal coordinates mixed by a random similarity
/// T (seed 11): a neutral Jordan block at z = 1 that the noise reaches and the correction does
/// not see, a stable slow mode at 1 − `delta` that both see, two fast modes.
fn slow_beside_neutral(delta: f64) -> (ClosedLoop, f64) {
    let n = 5;
    let lam = [1.0 - delta, 0.5, -0.3];
    let (bm, cm) = ([0.7, -0.4, 1.0, 0.8, -0.6], [0.0, 0.0, 1e-3, 1.0, 0.5]);
    let mut am = vec![0.0; n * n];
    am[0] = 1.0;
    am[1] = 1.0;
    am[n + 1] = 1.0;
    for (j, l) in lam.iter().enumerate() {
        am[(j + 2) * (n + 1)] = *l;
    }
    let mut rng = crate::math::rng::SplitMix64::new(11);
    let t: Vec<f64> = (0..n * n)
        .map(|i| f64::from(u8::from(i % (n + 1) == 0)) + 0.3 * (rng.uniform() - 0.5))
        .collect();
    let ti = invert(&t, n).unwrap();
    let a = matmul(&matmul(&t, &am, n, n, n), &ti, n, n, n);
    let b = matmul(&t, &bm, n, n, 1);
    let corr = matmul(&cm, &ti, 1, n, n);
    let held: Vec<f64> = (0..n)
        .map(|j| (0..n).map(|i| corr[i] * a[i * n + j]).sum())
        .chain([corr.iter().zip(&b).map(|(c, v)| c * v).sum()])
        .collect();
    // closed form of (corr·B)² + Σ_{i≥0} (corr A^{i+1} B)² on the modes the correction sees
    let r: Vec<(f64, f64)> = (0..3).map(|j| (cm[j + 2] * bm[j + 2], lam[j])).collect();
    let direct: f64 = r.iter().map(|x| x.0).sum();
    let mut gain = direct * direct;
    for (rj, lj) in &r {
        for (rl, ll) in &r {
            gain += rj * rl * lj * ll / (1.0 - lj * ll);
        }
    }
    let cl = ClosedLoop {
        n,
        a,
        b,
        corr,
        u_slot: 0,
        window: Window::Held(held),
        neutral: 0,
        slowest_seen: f64::INFINITY,
    };
    (cl, gain)
}

#[test]
fn a_stable_slow_mode_beside_a_neutral_one_is_kept() {
    // Before, every pole within 1e-5 of z = 1 went out of the noise gain with the neutral ones:
    // a stable slow mode at 1 − 5e-6 (time constant 2·10⁵ frames) that the correction sees was
    // dropped silently. The neutral block is now the census's count of the *unobservable* poles
    // at z = 1 and the loop is deflated of it (`ClosedLoop::spectral_gain`), so the slow mode
    // stays. Truth: the closed form of the modal sum (Σ_j r_j)² + Σ_jl r_j r_l λ_j λ_l/(1 − λ_j λ_l),
    // r_j = c_j b_j over the modes the correction sees (the slow mode's share 0.1 at 1 − 5e-6,
    // 1e-3 at 1 − 5e-4). Tolerance 1e-8 relative down to δ = 5e-6 (measured ≤ 5.1e-9: the
    // separation's rounding ∝ ε/δ², squared by the deflation), 5e-7 at 2e-6 (measured 1.4e-7);
    // closer than 1.5e-6 the share cannot be separated (1e-6: 1e-4 off, 5e-8: the mode lost) and
    // the gain is refused, naming the pole's distance.
    for (delta, tol) in [
        (5e-4, 1e-8),
        (5e-5, 1e-8),
        (1e-5, 1e-8),
        (5e-6, 1e-8),
        (2e-6, 5e-7),
    ] {
        let (mut cl, want) = slow_beside_neutral(delta);
        assert!(cl.classify().unwrap(), "stable");
        assert_eq!(cl.neutral, 2, "the Jordan block, not the slow mode");
        let Window::Held(f) = &cl.window else {
            unreachable!()
        };
        let m = f.len();
        let q: Vec<f64> = (0..m * m).map(|i| f[i / m] * f[i % m]).collect();
        let got = cl.white_gain(&q).unwrap();
        eprintln!(
            "slow mode at 1 − {delta:e}: gain {got:.12} closed form {want:.12} ({:+.2e})",
            got / want - 1.0
        );
        assert!((got / want - 1.0).abs() < tol, "{delta}: {got} vs {want}");
    }
    for delta in [1e-6, 5e-8] {
        let (mut cl, _) = slow_beside_neutral(delta);
        assert!(cl.classify().unwrap());
        let Window::Held(f) = &cl.window else {
            unreachable!()
        };
        let m = f.len();
        let q: Vec<f64> = (0..m * m).map(|i| f[i / m] * f[i % m]).collect();
        let e = cl.white_gain(&q).unwrap_err().to_string();
        assert!(e.contains("from z = 1") && e.contains("neutral"), "{e}");
    }
}
