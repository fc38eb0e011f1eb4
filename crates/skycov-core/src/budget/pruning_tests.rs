//! The batch kernel's rate pruning (budget/evaluate.rs): every candidate rate evaluated
//! directly here, without pruning, against the kernel's choice; and the rate floor of
//! budget/common_mode.rs against the looser bound it replaced, written out here.

use super::covariances::AsterismCovariances;
use super::fixture::{self, star, RATES_HZ};
use super::rate::{booked_tomography, RateBuffers, ANISO_ROUNDING};
use super::{Budget, PreparedSystem, Scratch, Star};
use crate::control::Mirrors;
use crate::math::rng::SplitMix64;
use crate::noise::WindowResponse;
use crate::tomography::{Reconstructor, Workspace};

/// The budget at every candidate rate (None where invalid), each evaluated as the kernel does
/// one rate (pass 1, pass 2, the common-mode booking), with no rate skipped.
fn every_rate(sys: &PreparedSystem, stars: &[Star]) -> Vec<Option<Budget>> {
    let mut ac = AsterismCovariances::default();
    let mut buf = RateBuffers::default();
    let mut ws = Workspace::default();
    let mut r = Vec::new();
    let mut responses = Vec::new();
    sys.asterism_covariances(stars, (0.0, 0.0), &mut ac, true, false)
        .unwrap();
    sys.star_responses(stars, &mut responses);

    (0..RATES_HZ.len())
        .map(|ri| {
            // the used stars' covariances copied afresh at every rate (the kernel reuses them
            // while the used stars do not change)
            buf.new_asterism();
            sys.evaluate_rate(
                ri,
                f64::INFINITY,
                stars,
                &responses,
                (0.0, 0.0),
                ac.horizon_columns(),
                &ac,
                &mut buf,
                &mut ws,
                &mut r,
            )
            .unwrap()
            .map(|b| sys.book_common_mode(b, &r))
        })
        .collect()
}

/// Random asterisms of 1–3 stars within 25″ of the axis (seed `seed`; the fixture's table
/// covers separations to 60″), fluxes log-uniform over 10²…10⁶
/// e⁻/s (from unusable at 500 Hz to bright), half of the stars with an anisotropic measured
/// window response.
fn asterisms(seed: u64, n: usize) -> Vec<Vec<Star>> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let k = 1 + (3.0 * rng.uniform()) as usize;
            (0..k)
                .map(|_| {
                    let (rho, th) = (
                        25.0 * rng.uniform().sqrt(),
                        2.0 * std::f64::consts::PI * rng.uniform(),
                    );
                    let (x, y) = (rho * th.cos(), rho * th.sin());
                    let mut s = star(x, y, 10f64.powf(2.0 + 4.0 * rng.uniform()), 0.4);
                    if rng.uniform() < 0.5 {
                        let g = 2.0e5 * (1.0 + rng.uniform());
                        s.window = Some(WindowResponse {
                            in_window: 0.6,
                            gain: [g, 3.2e5],
                            moment: [0.6, 0.6],
                            pixel_moment: [4.0, 4.0],
                            floor: [4.0e-16, 1.5e-16],
                        });
                    }
                    s
                })
                .collect()
        })
        .collect()
}

/// The bound the rate floor replaced: the tables' smallest residual plus the largest
/// common-mode reduction of any node, per axis (two minima over the nodes taken apart), and
/// the jitter after the loop.
fn separate_minima_bound(sys: &PreparedSystem, ri: usize) -> f64 {
    let mut lb = sys.telescope_jitter.residual[0] + sys.telescope_jitter.residual[1];
    for (a, t) in sys.tables.iter().enumerate() {
        let mut shift: f64 = 0.0;
        for node in ri * t.n_noise..(ri + 1) * t.n_noise {
            if t.node_controller(node).is_none() {
                continue;
            }
            let l = &sys.common.leak[a][node];
            let jit = sys.telescope_jitter.filtered[a].get(node).copied().unwrap_or(0.0);
            let comp = [t.component(node, 1), t.component(node, 2), jit];
            // min over g of (1 − g)² v + 2g(1 − g) e + g² r, written out: at g* = (v − e)/b
            let d: f64 = (0..3)
                .map(|k| {
                    let (v, e, r) = (l[k].v, l[k].e, comp[k]);
                    let b = v - 2.0 * e + r;
                    let m = if b > 0.0 {
                        (v - (v - e).powi(2) / b).min(r)
                    } else {
                        r
                    };
                    m - r
                })
                .sum();
            shift = shift.min(d);
        }
        lb += t.min_residual(ri) + shift;
    }
    lb
}

#[test]
fn the_pruned_kernel_chooses_what_every_rate_evaluated_chooses() {
    // Old path vs new path: every rate evaluated here without pruning; the kernel (rates in
    // the order of their floor, skipping those whose floor reaches the best so far) must return
    // the budget of least σ²_x + σ²_y bit for bit (the same arithmetic per rate), and each rate's
    // floor must lie below its own budget (an exact lower bound: no tolerance). MMSE with the
    // common-mode prior (the booking's gains differ from 1), with and without a telescope jitter
    // through the loop, 300 random asterisms (seed 11); with the best total as the bound
    // (`evaluate_bounded`: nothing strictly below it) no budget is returned. Pinned: more than
    // half of the 600 evaluations valid.
    let (f, comps) = fixture::spectra();
    let jitter_psd: Vec<f64> = comps[1].iter().map(|s| 0.3 * s).collect();
    let plain = fixture::system(Reconstructor::Mmse, true);
    let jittered = fixture::system(Reconstructor::Mmse, true)
        .with_telescope_jitter(
            [0.2, 0.3],
            [3.0, 3.0],
            Some(super::system::JitterPsd {
                f_hz: &f,
                psd: [&jitter_psd, &jitter_psd],
                delay_frames: fixture::DELAY_FRAMES,
                mirrors: None::<Mirrors>,
            }),
            &crate::cancel::never,
        )
        .unwrap();
    let mut valid = 0;
    for sys in [&plain, &jittered] {
        let mut sc = Scratch::default();
        for stars in asterisms(11, 300) {
            let all = every_rate(sys, &stars);
            let mut want: Option<Budget> = None;
            for (ri, b) in all.iter().enumerate() {
                let Some(b) = b else { continue };
                let lb = sys.rate_lower_bound(ri);
                assert!(
                    lb <= b.total_xy(),
                    "rate {ri}: floor {lb} above its budget {}",
                    b.total_xy()
                );
                if want.is_none_or(|w| b.total_xy() < w.total_xy()) {
                    want = Some(*b);
                }
            }
            let got = sys.evaluate(&stars, (0.0, 0.0), &mut sc, None).unwrap();
            match want {
                Some(w) => {
                    assert_eq!(got, w, "{stars:?}");
                    let none = sys
                        .evaluate_bounded(&stars, (0.0, 0.0), &mut sc, w.total_xy())
                        .unwrap();
                    assert!(none.is_none(), "{stars:?}");
                    valid += 1;
                }
                None => assert!(!got.valid),
            }
        }
    }
    assert!(valid > 300, "{valid} valid asterisms of 600");
}

#[test]
fn the_rate_floor_is_at_least_the_separate_minima_bound() {
    // The floor takes the minimum over a rate's nodes of (residual + common-mode reduction) per
    // axis; the bound before it took the two minima apart (written out above), which is never
    // larger: floor ≥ that bound at every rate (relative 1e-12: rounding of the sums), and on the
    // fixture strictly larger where the reduction comes from a noisy node (pinned below: at
    // least one rate).
    let sys = fixture::system(Reconstructor::Mmse, true);
    let mut larger = 0;
    for ri in 0..RATES_HZ.len() {
        let (floor, old) = (sys.rate_lower_bound(ri), separate_minima_bound(&sys, ri));
        assert!(floor >= old - 1e-12 * old.abs(), "rate {ri}: {floor} < {old}");
        if floor > old + 1e-9 * old.abs() {
            larger += 1;
        }
    }
    assert!(larger >= 1, "the floor is nowhere tighter");
}

#[test]
fn the_nodes_bound_of_the_early_exit_is_below_every_budget_at_its_nodes() {
    // The early exit of budget/rate.rs (once pass 2 has chosen the nodes): temporal +
    // Σ_k min_g Q_k at each axis's node, plus the budget's own noise term and the jitter after
    // the loop, is ≤ the budget's total (the tomography booked is ≥ 0; Q_k(G) ≥ min_g Q_k):
    // checked at every rate of 300 random asterisms (seed 23), every rate evaluated, with a
    // relative 1e-12 for the two sums' order (the kernel's exit keeps that margin). Pinned:
    // the bound reaches the asterism's best total at 3 rates or more (5 of 576 here; on HARMONI
    // 1.5 of 3.7 rates per bright asterism), and the kernel's choice is unchanged (test above).
    let sys = fixture::system(Reconstructor::Mmse, true);
    let m2 = sys.mas2_per_m2();
    let (mut checked, mut would_exit) = (0, 0);
    for stars in asterisms(23, 300) {
        let all = every_rate(&sys, &stars);
        let best = all
            .iter()
            .flatten()
            .map(Budget::total_xy)
            .fold(f64::INFINITY, f64::min);
        for b in all.iter().flatten() {
            // pass 2's noise terms (m²) back from the booked NPC·σ²_n
            let noise = [0, 1].map(|a| b.noise[a] / (sys.tables[a].node(b.nodes[a]).1 * m2));
            let lb = sys.nodes_lower_bound(b.nodes, noise, m2);
            let total = b.total_xy();
            assert!(
                lb <= total * (1.0 + 1e-12),
                "bound {lb} above the budget {total}: {b:?}"
            );
            assert!(
                lb >= sys.rate_lower_bound(b.rate) - 1e-12 * total,
                "{lb} below the rate floor"
            );
            checked += 1;
            if lb * (1.0 - 1e-12) >= best {
                would_exit += 1;
            }
        }
    }
    assert!(checked > 300, "{checked} budgets");
    assert!(
        would_exit >= 3,
        "the bound reaches the best total at {would_exit} of {checked}"
    );
}

#[test]
fn a_negative_anisoplanatic_error_is_rounding_or_an_error() {
    // The tomography clamp (budget/rate.rs): Σ_yy = 2·10⁻¹³ m² (HARMONI's order); within
    // ANISO_ROUNDING of it below 0 the term is booked 0 (a star on axis gives −8·10⁻⁸ Σ_yy with
    // the f32 horizon table), further below it is the named error with the value and the
    // bound; ≥ 0 and NaN pass unchanged (NaN makes the budget at that node invalid).
    let scale = [2e-13, 1e-13];
    let within = -0.5 * ANISO_ROUNDING * scale[0];
    assert_eq!(booked_tomography([within, 3e-15], scale).unwrap(), [0.0, 3e-15]);
    assert_eq!(
        booked_tomography([-0.0, 0.0], scale).unwrap()[0].to_bits(),
        0.0f64.to_bits()
    );
    let t = booked_tomography([f64::NAN, 1e-16], scale).unwrap();
    assert!(t[0].is_nan() && t[1] == 1e-16);
    let below = -2.0 * ANISO_ROUNDING * scale[1];
    let e = booked_tomography([1e-15, below], scale).unwrap_err().to_string();
    assert!(
        e.contains("tomography[1]") && e.contains(&format!("{below}")),
        "{e}"
    );
    assert!(e.contains(&format!("{:e}", -ANISO_ROUNDING * scale[1])), "{e}");
}
