//! Small dense Cholesky factorisation and solves (row-major, in place).
//!
//! Kept hand-written: it is the hot path of the batch kernel (a 2K × 2K solve per asterism
//! and frame rate, K ≤ 4 stars), run from per-thread buffers without allocation. Measured
//! against faer 0.24's allocation-free `cholesky_in_place` + `solve_in_place` (factor and two
//! right-hand sides, fat LTO): 1.25–2.5× faster for n = 2…8 (n = 6: 172 vs 321 ns). It
//! should later join the crate's shared linear algebra (`math::linalg`) once that exists.

/// In-place Cholesky A = L Lᵀ (lower triangle, row-major n × n). False if not positive definite.
/// The kernel's sizes (2, 4, 6: one to three stars' tip/tilt) call the loops with n a constant,
/// which the compiler unrolls (the same operations in the same order, so the same bits: tested):
/// docs/performance.md "Batch kernel, 2026-12-22 (third pass)".
#[inline]
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    match n {
        2 => cholesky_loops(a, 2),
        4 => cholesky_loops(a, 4),
        6 => cholesky_loops(a, 6),
        _ => cholesky_loops(a, n),
    }
}

/// The factorisation's loops; inlined into each arm of [`cholesky`], so a constant n there
/// gives its unrolled copy.
#[inline(always)]
fn cholesky_loops(a: &mut [f64], n: usize) -> bool {
    let a = &mut a[..n * n];
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solve L Lᵀ X = B in place, B n × nrhs row-major. The right-hand sides are solved side by
/// side, each with its own sums in the order of a column-by-column solve.
#[inline]
pub fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64], nrhs: usize) {
    if nrhs == 2 {
        // the kernel's case (the two science axes), n a constant at its sizes (as in `cholesky`)
        match n {
            2 => solve2_loops(l, b, 2),
            4 => solve2_loops(l, b, 4),
            6 => solve2_loops(l, b, 6),
            _ => solve2_loops(l, b, n),
        }
        return;
    }
    for c in 0..nrhs {
        for i in 0..n {
            let mut s = b[i * nrhs + c];
            for k in 0..i {
                s -= l[i * n + k] * b[k * nrhs + c];
            }
            b[i * nrhs + c] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i * nrhs + c];
            for k in i + 1..n {
                s -= l[k * n + i] * b[k * nrhs + c];
            }
            b[i * nrhs + c] = s / l[i * n + i];
        }
    }
}

/// [`cholesky_solve`]'s loops for two right-hand sides, the pairs in registers; inlined into
/// each arm there (a constant n gives its unrolled copy).
#[inline(always)]
fn solve2_loops(l: &[f64], b: &mut [f64], n: usize) {
    let l = &l[..n * n];
    let b = &mut b[..2 * n];
    for i in 0..n {
        let (mut s0, mut s1) = (b[2 * i], b[2 * i + 1]);
        for k in 0..i {
            let lik = l[i * n + k];
            s0 -= lik * b[2 * k];
            s1 -= lik * b[2 * k + 1];
        }
        let d = l[i * n + i];
        b[2 * i] = s0 / d;
        b[2 * i + 1] = s1 / d;
    }
    for i in (0..n).rev() {
        let (mut s0, mut s1) = (b[2 * i], b[2 * i + 1]);
        for k in i + 1..n {
            let lki = l[k * n + i];
            s0 -= lki * b[2 * k];
            s1 -= lki * b[2 * k + 1];
        }
        let d = l[i * n + i];
        b[2 * i] = s0 / d;
        b[2 * i + 1] = s1 / d;
    }
}

/// Inverse of the symmetric positive-definite `g` (n × n, row-major), or None when it is
/// not positive definite or some pivot is below `rel_tol` of the largest diagonal entry
/// (squared pivots are compared: L_ii² < rel_tol · max_i g_ii).
pub fn spd_inverse(g: &[f64], n: usize, rel_tol: f64) -> Option<Vec<f64>> {
    let mut l = g.to_vec();
    let scale = (0..n).map(|i| g[i * n + i]).fold(0.0, f64::max);
    if !cholesky(&mut l, n) || (0..n).any(|i| l[i * n + i].powi(2) < rel_tol * scale) {
        return None;
    }
    let mut inv = vec![0.0; n * n];
    for i in 0..n {
        inv[i * n + i] = 1.0;
    }
    cholesky_solve(&l, n, &mut inv, n);
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        let a0 = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let mut l = a0;
        assert!(cholesky(&mut l, 3));
        let x = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a0[i * 3 + j] * x[j]).sum())
            .collect();
        cholesky_solve(&l, 3, &mut b, 1);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn two_right_hand_sides_solve_as_two_single_ones() {
        // The side-by-side path for nrhs = 2 (the kernel's) against the column-by-column one
        // (nrhs = 1 on each column): the same sums in the same order, so bit for bit; n = 1…8
        // on a diagonally dominant matrix with arbitrary off-diagonals.
        for n in 1..=8 {
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] = if i == j {
                        n as f64 + 1.0
                    } else {
                        0.3 / (1.0 + (i + 2 * j) as f64)
                    };
                }
            }
            for i in 0..n {
                for j in 0..i {
                    a[i * n + j] = a[j * n + i];
                }
            }
            assert!(cholesky(&mut a, n));
            let b: Vec<f64> = (0..2 * n).map(|k| (k as f64 * 0.7).sin() + 0.1).collect();
            let mut both = b.clone();
            cholesky_solve(&a, n, &mut both, 2);
            for c in 0..2 {
                let mut one: Vec<f64> = (0..n).map(|i| b[2 * i + c]).collect();
                cholesky_solve(&a, n, &mut one, 1);
                for i in 0..n {
                    assert_eq!(
                        both[2 * i + c].to_bits(),
                        one[i].to_bits(),
                        "n {n} column {c} row {i}"
                    );
                }
            }
        }
    }

    /// A random SPD matrix n × n (seeded): B Bᵀ + n I with B uniform in [−1, 1).
    fn random_spd(rng: &mut crate::math::rng::SplitMix64, n: usize) -> Vec<f64> {
        let b: Vec<f64> = (0..n * n).map(|_| 2.0 * rng.uniform() - 1.0).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| b[i * n + k] * b[j * n + k]).sum::<f64>();
            }
            a[i * n + i] += n as f64;
        }
        a
    }

    #[test]
    fn the_fixed_size_path_is_the_general_one_bit_for_bit_and_agrees_with_faer() {
        // The kernel's sizes n = 2, 4, 6 run the loops with n a constant (unrolled): the same
        // operations in the same order, so the factor and the two-column solve must equal the
        // loops run with a size the compiler cannot see (black_box) bit for bit (200 random SPD matrices per size, seed 11). Independent
        // truth: faer's LLᵀ solve of the same systems, within 1e-12 relative to the largest
        // |x| (condition numbers here ≤ ≈ 10: rounding is ≈ 1e-15).
        use faer::linalg::solvers::Solve;
        let mut rng = crate::math::rng::SplitMix64::new(11);
        for n in [2usize, 4, 6] {
            for _ in 0..200 {
                let a = random_spd(&mut rng, n);
                let rhs: Vec<f64> = (0..2 * n).map(|_| 2.0 * rng.uniform() - 1.0).collect();
                let (mut fixed, mut general) = (a.clone(), a.clone());
                assert!(cholesky(&mut fixed, n) && cholesky_loops(&mut general, std::hint::black_box(n)));
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&fixed), bits(&general), "factor, n {n}");
                let mut x = rhs.clone();
                cholesky_solve(&fixed, n, &mut x, 2);
                let mut y = rhs.clone();
                solve2_loops(&general, &mut y, std::hint::black_box(n));
                assert_eq!(bits(&x), bits(&y), "solve, n {n}");
                let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[i * n + j]);
                let b = faer::Mat::<f64>::from_fn(n, 2, |i, c| rhs[2 * i + c]);
                let want = m.llt(faer::Side::Lower).unwrap().solve(&b);
                let scale = (0..2 * n).map(|k| x[k].abs()).fold(0.0, f64::max);
                for i in 0..n {
                    for c in 0..2 {
                        let d = (x[2 * i + c] - want[(i, c)]).abs();
                        assert!(
                            d <= 1e-12 * scale,
                            "n {n} ({i}, {c}): {} vs {}",
                            x[2 * i + c],
                            want[(i, c)]
                        );
                    }
                }
            }
        }
        // not positive definite: the fixed path refuses as the general one does
        let mut a = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut a, 2));
    }

    #[test]
    fn spd_inverse_of_a_known_matrix_and_a_singular_one() {
        // [[2, 1], [1, 2]]⁻¹ = [[2, −1], [−1, 2]] / 3 (closed form; 1e-15 is a few ulps)
        let inv = spd_inverse(&[2.0, 1.0, 1.0, 2.0], 2, 1e-10).unwrap();
        for (got, want) in inv.iter().zip([2.0 / 3.0, -1.0 / 3.0, -1.0 / 3.0, 2.0 / 3.0]) {
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
        // rank one: the second pivot vanishes
        assert!(spd_inverse(&[1.0, 1.0, 1.0, 1.0], 2, 1e-10).is_none());
    }
}
