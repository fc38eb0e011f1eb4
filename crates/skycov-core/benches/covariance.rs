//! Pure-Rust timings of the covariance core (no Python): `cargo bench -p skycov-core`.
//! Reads the ESO 35-layer median profile from data/ (bench only; the core reads no files).
//! Results are recorded in docs/performance.md; nothing here asserts on time.

mod common;

use skycov_core::{CovarianceModel, Telescope};
use std::hint::black_box;
use std::time::Instant;

const ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;

fn best<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let atm = common::eso_median(25.0);
    let tel = Telescope::elt();
    let inf = f64::INFINITY;
    let threads = rayon::current_num_threads();
    println!("skycov-core covariance bench, ESO 35-layer median on the ELT, rayon threads = {threads}");

    let pair = CovarianceModel::new(&atm, &tel, &[2], inf, inf).unwrap();
    let mut out = [0.0; 1];
    let t = best(50, || {
        pair.block_exact(black_box(30.0 * ARCSEC), 0.0, &mut out).unwrap()
    });
    println!("exact (Z2,Z2) at 30\", 35 layers: {:.3} ms", t * 1e3);

    let tt = CovarianceModel::new(&atm, &tel, &[2, 3], inf, inf).unwrap();
    let t = best(10, || {
        black_box(tt.table(240.0 * ARCSEC, None).unwrap());
    });
    println!("table build tip/tilt to 240\": {:.1} ms", t * 1e3);
    let modes: Vec<u32> = (2..=21).collect();
    let m21 = CovarianceModel::new(&atm, &tel, &modes, inf, inf).unwrap();
    let t = best(3, || {
        black_box(m21.table(240.0 * ARCSEC, None).unwrap());
    });
    println!("table build j <= 21 to 240\": {:.1} ms", t * 1e3);

    let table = tt.table(240.0 * ARCSEC, None).unwrap();
    let n = 1_000_000;
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 240.0 * ARCSEC
    };
    let dx: Vec<f64> = (0..n).map(|_| rnd()).collect();
    let dy: Vec<f64> = (0..n).map(|_| rnd()).collect();
    let mut scratch = vec![0.0; table.model().scratch_len()];
    let mut blk = [0.0; 4];
    let mut acc = 0.0;
    let t = best(5, || {
        for i in 0..n {
            table.block(dx[i], dy[i], &mut blk, &mut scratch).unwrap();
            acc += blk[1];
        }
    });
    black_box(acc);
    println!(
        "tabulated 2x2 tip/tilt block, one thread: {:.1} ns",
        t / n as f64 * 1e9
    );
    let mut outv = vec![0.0; n * 4];
    let t = best(5, || table.blocks(&dx, &dy, &mut outv).unwrap());
    println!(
        "10^6 blocks, batched over {threads} threads: {:.1} ms ({:.1} ns/block)",
        t * 1e3,
        t / n as f64 * 1e9
    );
}
