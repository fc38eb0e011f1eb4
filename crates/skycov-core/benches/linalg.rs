//! Small dense linear algebra of the control core, hand-written vs faer 0.24, at the sizes the
//! controllers and closed loops use (n = 2 … 16): `cargo bench -p skycov-core --bench linalg`.
//! The numbers justify keeping the hand-written kernels in `math::linalg` (cited there).

use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{c64, Mat};
use skycov_core::math::linalg::{invert, matmul, solve_complex};
use std::hint::black_box;
use std::time::Instant;

/// Median time per call in ns over `reps` calls.
fn per_call<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let mut v: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                f();
            }
            t.elapsed().as_secs_f64() * 1e9 / reps as f64
        })
        .collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[3]
}

fn main() {
    println!("small dense linear algebra, ns per call (median of 7)");
    for n in [2usize, 4, 8, 16] {
        let a: Vec<f64> = (0..n * n)
            .map(|i| ((i * 7 + 3) % 11) as f64 * 0.1 + if i % (n + 1) == 0 { 2.0 } else { 0.0 })
            .collect();
        let fa = Mat::<f64>::from_fn(n, n, |i, j| a[i * n + j]);
        let reps = 200_000 / (n * n);
        let t_mm = per_call(reps, || {
            black_box(matmul(black_box(&a), black_box(&a), n, n, n));
        });
        let t_mm_f = per_call(reps, || {
            black_box(black_box(&fa) * black_box(&fa));
        });
        let t_inv = per_call(reps, || {
            black_box(invert(black_box(&a), n).unwrap());
        });
        let t_inv_f = per_call(reps, || {
            black_box(black_box(&fa).partial_piv_lu().inverse());
        });
        let z = c64::new(0.3, 0.9);
        let t_cs = per_call(reps, || {
            let mut m: Vec<c64> = a.iter().map(|&v| c64::new(-v, 0.0)).collect();
            for i in 0..n {
                m[i * n + i] += z;
            }
            let mut x = vec![c64::new(1.0, 0.0); n];
            solve_complex(&mut m, &mut x, n);
            black_box(x);
        });
        let t_cs_f = per_call(reps, || {
            let m = Mat::<c64>::from_fn(n, n, |i, j| {
                c64::new(-a[i * n + j], 0.0) + if i == j { z } else { c64::new(0.0, 0.0) }
            });
            let b = Mat::<c64>::from_fn(n, 1, |_, _| c64::new(1.0, 0.0));
            black_box(m.partial_piv_lu().solve(&b));
        });
        println!(
            "n = {n:2}: matmul {t_mm:7.0} vs faer {t_mm_f:7.0}; invert {t_inv:7.0} vs faer LU {t_inv_f:7.0}; \
             complex solve {t_cs:7.0} vs faer LU {t_cs_f:7.0}"
        );
    }
}
