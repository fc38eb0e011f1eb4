//! The noise propagation of a loop with neutral modes (cascaded handover 1: the instrument's
//! low-pass path and C5 both integrate into M5) against an independent frequency-domain
//! evaluation, on the smallest case that reached Python as a negative variance
//! (docs/validation.md, cascaded_1 faint on axis).

use super::{Controller, Loop, Mirrors};
use std::f64::consts::PI;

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

/// NPC = T ∫_{−f_s/2}^{f_s/2} Σ_m |N_m(f)|² df, written here from the sampled-data response of
/// the loop (Åström & Wittenmark §7.5): a unit sample sequence e^{i2πfkT} of measurement noise
/// gives the continuous correction Σ_m A_m e^{i2πf_m t}/h_wfs(f) (A_m the tone response, whose
/// measurement is the tone's frame average h_wfs(f) = sinc(fT)), and white noise of variance
/// σ² per frame has the two-sided density σ² T on the Nyquist band. Gauss–Legendre (32 points)
/// on `panels` log-spaced panels over [1e-6, f_s/2] (the integrand is even in f).
fn image_sum_npc(lp: &Loop, panels: usize) -> f64 {
    let fs = lp.frame_rate_hz;
    let (x, w) = crate::special::gauss_legendre(32);
    let (lo, hi): (f64, f64) = (1e-6, 0.5 * fs);
    let mut acc = 0.0;
    for p in 0..panels {
        let a = lo * (hi / lo).powf(p as f64 / panels as f64);
        let b = lo * (hi / lo).powf((p + 1) as f64 / panels as f64);
        for (u, wu) in x.iter().zip(&w) {
            let f = 0.5 * (a + b) + 0.5 * (b - a) * u;
            let t = lp.tone_response(f);
            let hw = (PI * f / fs).sin() / (PI * f / fs);
            acc += 0.5 * (b - a) * wu * (t.correction.norm_sqr() + t.ripple) / (hw * hw);
        }
    }
    2.0 * acc / fs
}

#[test]
fn a_neutral_jordan_block_does_not_make_the_noise_gain_negative() {
    // The closed-loop matrix of this node has a neutral double pole at z = 1 that rounding
    // splits to 1 ± 2.7e-8 i (modulus 1 − 2.3e-12), and two more poles at z = 1 that the
    // noise cannot reach: before, the census took the pair for a strictly stable mode and the
    // sum returned −7116 (the tuning then chose this node for its "negative noise" and the
    // budget reached Python below zero). Truth: the image sum above, 0.5645496 on 256 and 1024
    // panels alike (the quadrature has converged to < 1e-9). The noise gain, now on the
    // invariant complement of the poles at z = 1, is 0.5643955: 2.7e-4 below (a Krylov-basis
    // reduction gave the same value here); the two routes (time-domain Gramian, tone responses)
    // differ by 1e-4 … 3e-4 on this topology (every node of tests/test_control_neutral.py) and
    // by 1e-7 on the integrator below. Tolerance 5e-4 relative, against a sign error of 10⁴.
    let lp = failing_node();
    assert_eq!(lp.neutral_modes().unwrap(), 2, "the handover's neutral pair");
    let npc = lp.noise_propagation().unwrap();
    let truth = image_sum_npc(&lp, 256);
    let finer = image_sum_npc(&lp, 1024);
    eprintln!("NPC {npc:.9} vs image sum {truth:.9} (1024 panels {finer:.9})");
    assert!((truth - finer).abs() < 1e-9 * truth, "{truth} vs {finer}");
    assert!((npc / truth - 1.0).abs() < 5e-4, "{npc} vs {truth}");
    assert!((npc - 0.5643955).abs() < 1e-6, "{npc}");
    // the frame's pointwise variances average to it too (the same projection): 64 GL points
    // over M4's ten periods per 50 Hz frame leave 1.2e-4 (16 points: 1.3e-3); tolerance 3e-4
    let (tx, tw) = crate::special::gauss_legendre(64);
    let th: Vec<f64> = tx.iter().map(|x| 0.5 * (x + 1.0)).collect();
    let v = lp.noise_variance_at(&th).unwrap();
    let mean: f64 = v.iter().zip(&tw).map(|(a, w)| 0.5 * w * a).sum();
    assert!((mean / npc - 1.0).abs() < 3e-4, "{mean} vs {npc}");
}

#[test]
fn the_image_sum_is_the_integrators_noise_gain() {
    // The same quadrature on a loop without neutral modes (the end-to-end matrix's 800 Hz
    // integrator on the mirrors, whose NPC intersample.rs checks against its own image sum to
    // 5e-8): 0.530526, within 1e-6 — so the cascaded truth above is the same quantity.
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
    let truth = image_sum_npc(&lp, 256);
    assert!((npc / truth - 1.0).abs() < 1e-6, "{npc} vs {truth}");
    assert!((npc - 0.530526).abs() < 1e-6, "{npc}");
}
