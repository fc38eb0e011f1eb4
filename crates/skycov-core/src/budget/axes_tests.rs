//! The per-axis (radial, tangential) slope noise of a star in the budget (budget/star.rs):
//! the rotation to x/y against the matrix product written here, and the noise term of one
//! anisotropic star against the closed form of its two axes and the loop's noise factor.

use super::fixture::{self, star, RATES_HZ, READ_NOISE_E};
use super::star::StarNoise;
use super::{PreparedSystem, Scratch, Star};
use crate::control::Controller;
use crate::noise::WindowResponse;
use crate::tomography::Reconstructor;
use std::f64::consts::PI;

/// mas per rad, written out (not the crate's constant).
const MAS_PER_RAD: f64 = 180.0 * 3600.0 * 1e3 / PI;

/// A measured quad-cell response with a radially elongated spot: the radial axis has the lower
/// gain (the LTAO halo at 30″, docs/validation.md), the moments and floors differ per axis.
const ANISO: WindowResponse = WindowResponse {
    in_window: 0.6,
    gain: [2.0e5, 3.2e5],
    moment: [0.6, 0.6],
    pixel_moment: [4.0, 4.0],
    floor: [4.0e-16, 1.5e-16],
};

/// R(φ) diag(σ_r², σ_t²) R(φ)ᵀ by the explicit 2×2 product.
fn rotated_block(vr: f64, vt: f64, phi: f64) -> [f64; 4] {
    let (s, c) = phi.sin_cos();
    let r = [c, -s, s, c];
    let d = [vr, 0.0, 0.0, vt];
    let mut rd = [0.0; 4];
    let mut out = [0.0; 4];
    for i in 0..2 {
        for j in 0..2 {
            rd[2 * i + j] = (0..2).map(|k| r[2 * i + k] * d[2 * k + j]).sum();
        }
    }
    for i in 0..2 {
        for j in 0..2 {
            out[2 * i + j] = (0..2).map(|k| rd[2 * i + k] * r[2 * j + k]).sum();
        }
    }
    out
}

#[test]
fn rotation_matches_the_matrix_product() {
    // (d, 0): diag(σ_r², σ_t²); (0, d): the transposed roles diag(σ_t², σ_r²); 45°: both
    // diagonals the mean, the off-diagonal ½(σ_r² − σ_t²); any angle: R diag Rᵀ. 1e-15
    // relative to σ_r²: the two forms differ by the rounding of cos 2φ vs cos²φ − sin²φ.
    let (vr, vt) = (3.0, 1.2);
    let b = StarNoise::rotated([vr, vt], 5.0, 1e-4, 0.0).block();
    assert_eq!(b, [vr, 0.0, 0.0, vt]);
    let b = StarNoise::rotated([vr, vt], 5.0, 0.0, 1e-4).block();
    assert_eq!(b, [vt, 0.0, 0.0, vr]);
    let b = StarNoise::rotated([vr, vt], 5.0, 1e-4, 1e-4).block();
    assert!((b[0] - 2.1).abs() < 1e-15 && (b[3] - 2.1).abs() < 1e-15, "{b:?}");
    assert!((b[1] - 0.5 * (vr - vt)).abs() < 1e-15 && b[1] == b[2], "{b:?}");
    for phi in [0.3f64, 1.1, 2.0, -2.7] {
        let (y, x) = phi.sin_cos();
        let got = StarNoise::rotated([vr, vt], 5.0, 2e-4 * x, 2e-4 * y).block();
        let want = rotated_block(vr, vt, phi);
        for k in 0..4 {
            assert!(
                (got[k] - want[k]).abs() < 1e-15 * vr,
                "φ {phi}: {got:?} vs {want:?}"
            );
        }
    }
    // isotropic (the analytic spot): m I exactly, whatever the angle
    let b = StarNoise::rotated([1.7, 1.7], 5.0, 1e-4, 3e-4);
    assert_eq!((b.mean, b.diff, b.cross), (1.7, 0.0, 0.0));
}

/// Quad-cell σ² of one axis of `w` (no background, F = 1, σ_r = READ_NOISE_E) at `n`
/// photons, written out from noise.rs's model: (V N + 4 σ_r²)/(g N)² times the normalising
/// factor 1 + 3c² + 15c⁴, c² = (W N + 4 σ_r²)/(W N)², clamped to (W/g)²/3, plus the floor.
fn axis_var(w: &WindowResponse, a: usize, n: f64) -> f64 {
    let pv = READ_NOISE_E * READ_NOISE_E;
    let k = w.gain[a] * n;
    let m = w.in_window * n;
    let c2 = (m + 4.0 * pv) / (m * m);
    let raw = (w.moment[a] * n + pv * w.pixel_moment[a]) / (k * k) * (1.0 + 3.0 * c2 + 15.0 * c2 * c2);
    let range = w.in_window / w.gain[a];
    let max = range * range / 3.0;
    raw * max / (raw + max) + w.floor[a]
}

fn measured(x: f64, y: f64, flux: f64) -> Star {
    Star {
        window: Some(ANISO),
        ..star(x, y, flux, 0.5)
    }
}

fn npc(sys: &PreparedSystem, node: usize, a: usize) -> f64 {
    let Some(Controller::Integrator { gain, .. }) = sys.tables[a].node_controller(node) else {
        panic!("integrator table")
    };
    gain / (2.0 - gain)
}

#[test]
fn noise_term_of_one_anisotropic_star_per_axis() {
    // GLAO estimate of one star (R = the star's own tilt): the noise term of axis a is
    // NPC_a σ²_a (mas²), σ²_a the star's x/y block's diagonal (the fixture's D_u = 2I and 4a/D
    // make the tilt noise σ² in rad², budget/tests.rs), NPC of the integrator g/(2 − g). At
    // (30″, 0): σ_x² = σ_r², σ_y² = σ_t²; at (0, 30″) the roles swap; 1e-9 relative (the
    // association of the arithmetic, NPC by quadrature to 1e-12). The sum of the axes' σ² is
    // the trace σ_r² + σ_t² at every angle (here at 40°, 1e-9).
    let sys = fixture::system(Reconstructor::GlaoAverage, false);
    let flux = 6e4;
    let mut sc = Scratch::default();
    for (x, y, axes) in [(30.0, 0.0, [0usize, 1]), (0.0, 30.0, [1, 0])] {
        let b = sys
            .evaluate(&[measured(x, y, flux)], (0.0, 0.0), &mut sc, None)
            .unwrap();
        assert!(b.valid && b.n_used == 1, "{b:?}");
        let n_ph = flux / RATES_HZ[b.rate];
        for a in 0..2 {
            let want = npc(&sys, b.nodes[a], a) * axis_var(&ANISO, axes[a], n_ph) * MAS_PER_RAD * MAS_PER_RAD;
            assert!(
                (b.noise[a] - want).abs() <= 1e-9 * want,
                "({x}, {y}) axis {a}: {} vs {want}",
                b.noise[a]
            );
        }
    }
    let phi: f64 = 40f64.to_radians();
    let b = sys
        .evaluate(
            &[measured(30.0 * phi.cos(), 30.0 * phi.sin(), flux)],
            (0.0, 0.0),
            &mut sc,
            None,
        )
        .unwrap();
    let n_ph = flux / RATES_HZ[b.rate];
    let trace = axis_var(&ANISO, 0, n_ph) + axis_var(&ANISO, 1, n_ph);
    let got = b.noise[0] / npc(&sys, b.nodes[0], 0) + b.noise[1] / npc(&sys, b.nodes[1], 1);
    let want = trace * MAS_PER_RAD * MAS_PER_RAD;
    assert!((got - want).abs() <= 1e-9 * want, "{got} vs {want}");
}

#[test]
fn mmse_budget_of_a_star_at_0_d_is_the_transpose_of_d_0() {
    // The fixture's turbulence has no preferred direction without the loop horizon and both
    // axes share the disturbance and controller template, so one star at (0, d) must book the
    // per-axis budget of (d, 0) with x and y swapped: the anisotropic block is rotated with
    // the star, through the MMSE's dense noise matrix. 1e-10 relative (rounding of the
    // covariances under the swap).
    let sys = fixture::system(Reconstructor::Mmse, false);
    let mut sc = Scratch::default();
    let a = sys
        .evaluate(&[measured(25.0, 0.0, 2e4)], (0.0, 0.0), &mut sc, None)
        .unwrap();
    let b = sys
        .evaluate(&[measured(0.0, 25.0, 2e4)], (0.0, 0.0), &mut sc, None)
        .unwrap();
    assert!(a.valid && b.valid);
    for (u, v) in [(a.noise, b.noise), (a.tomography, b.tomography)] {
        assert!(
            (u[0] - v[1]).abs() <= 1e-10 * u[0] && (u[1] - v[0]).abs() <= 1e-10 * u[1],
            "{u:?} {v:?}"
        );
    }
    // and the anisotropy is real: the radial (x) axis, the noisier, has the larger error
    // (tomography + noise: the MMSE trades the noise term for tomography on that axis)
    let e = |b: &super::Budget, k: usize| b.noise[k] + b.tomography[k];
    assert!(e(&a, 0) > 1.05 * e(&a, 1), "{a:?}");
}
