//! The noise grid's cells of a [`super::tables::ControllerTable`] without a logarithm per
//! look-up: the cell of σ² on the log grid ln σ²_k = ln σ²_0 + kΔ is the number of precomputed
//! edges ≤ σ², found from a first guess read off σ²'s bits (the batch kernel selects a node per
//! star, rate and axis: node selection fell from 5.6 to 4.1 % of the kernel's time, docs/performance.md
//! "Batch kernel, 2026-12-22 (third pass)").

/// The coefficients (c1, c0) of the cell's first guess c1 · bits(σ²) + c0: the bits of a
/// positive double read as an integer are ≈ 2⁵² (log₂ σ² + 1023) (within 0.09 of log₂ σ²), so
/// the guess is within ≈ 0.06/Δ cells of (ln σ² − ln σ²_0)/Δ.
pub(super) fn cell_guess(ln0: f64, d_ln: f64) -> [f64; 2] {
    let ln2 = std::f64::consts::LN_2;
    [ln2 / (d_ln * (1u64 << 52) as f64), (-1023.0 * ln2 - ln0) / d_ln]
}

/// The cell of σ² from the `edges` ([`cell_edges`]): the number of edges ≤ σ², found from the
/// first guess `guess` ([`cell_guess`]) by stepping over the edges it missed (usually none;
/// NaN and σ² ≤ 0 walk down to cell 0). Exact whatever the guess: the steps stop only where
/// edges[i − 1] ≤ σ² < edges[i].
#[inline]
pub(super) fn cell_by_edges(edges: &[f64], guess: [f64; 2], noise_var: f64) -> usize {
    let m = edges.len();
    let g = guess[0] * noise_var.to_bits() as f64 + guess[1];
    let mut i = g.clamp(0.0, m as f64) as usize;
    while i < m && edges[i] <= noise_var {
        i += 1;
    }
    while i > 0 && (noise_var < edges[i - 1] || noise_var.is_nan()) {
        i -= 1;
    }
    i
}

/// The noise grid's cell index of σ² as [`ControllerTable::select`] computed it, from the
/// logarithm: ⌊clamp((ln σ² − ln σ²_0)/Δ, 0, n − 1)⌋, at most n − 2 (0 for NaN, σ² ≤ 0).
#[inline]
pub(super) fn cell_from_ln(noise_var: f64, ln0: f64, d_ln: f64, n: usize) -> usize {
    let u = ((noise_var.ln() - ln0) / d_ln).clamp(0.0, (n - 1) as f64);
    (u as usize).min(n - 2)
}

/// For k = 1 … n − 2 the smallest σ² whose [`cell_from_ln`] reaches k, found by bisection over
/// the ordered positive doubles, so that the cell of σ² is the number of edges ≤ σ² — the same
/// index without a logarithm per look-up, as long as the computed ln is monotone (checked at
/// and around every edge: `cell_edges_reproduce_the_logarithm`). Empty when Δ is not > 0.
pub(super) fn cell_edges(ln0: f64, d_ln: f64, n: usize) -> Vec<f64> {
    if !(d_ln > 0.0 && d_ln.is_finite() && ln0.is_finite()) || n < 3 {
        return Vec::new();
    }
    (1..n - 1)
        .map(|k| {
            // cell(lo) < k ≤ cell(hi): +0 is in cell 0, +∞ in cell n − 2 ≥ k
            let (mut lo, mut hi) = (0.0f64.to_bits(), f64::INFINITY.to_bits());
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if cell_from_ln(f64::from_bits(mid), ln0, d_ln, n) >= k {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            f64::from_bits(hi)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_edges_reproduce_the_logarithm() {
        // select's cell by comparison with the edges (from its first guess, from either end,
        // and by bisection) against the logarithm's formula it replaces (cell_from_ln, the
        // independent truth here): equal at every edge, at the 3
        // doubles either side of it, on 20 000 log-uniform σ² (seed 5) over and beyond the
        // grid, and for 0, −1, NaN, ±∞ — exact equality (one index off would be another node).
        let mut rng = crate::math::rng::SplitMix64::new(5);
        for (lo, hi, n) in [
            (1e-4, 1e3, 64usize),
            (3.7e-7, 12.5, 24),
            (0.01, 0.02, 3),
            (1e-3, 1e4, 97),
        ] {
            let ln0 = f64::ln(lo);
            let d_ln = (f64::ln(hi) - ln0) / (n - 1) as f64;
            let edges = cell_edges(ln0, d_ln, n);
            assert_eq!(edges.len(), n - 2);
            let guess = cell_guess(ln0, d_ln);
            let by_edges = |x: f64| {
                let i = cell_by_edges(&edges, guess, x);
                // the count of edges ≤ σ², however the guess starts
                assert_eq!(i, edges.partition_point(|&e| e <= x), "σ² {x:e}");
                assert_eq!(i, cell_by_edges(&edges, [0.0, 0.0], x), "from cell 0, σ² {x:e}");
                assert_eq!(
                    i,
                    cell_by_edges(&edges, [0.0, 1e9], x),
                    "from the last cell, σ² {x:e}"
                );
                i
            };
            let mut xs: Vec<f64> = vec![0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
            for &e in &edges {
                for d in -3i64..=3 {
                    xs.push(f64::from_bits((e.to_bits() as i64 + d) as u64));
                }
            }
            for _ in 0..20_000 {
                xs.push((ln0 - 2.0 + (f64::ln(hi) - ln0 + 4.0) * rng.uniform()).exp());
            }
            for x in xs {
                assert_eq!(
                    by_edges(x),
                    cell_from_ln(x, ln0, d_ln, n),
                    "σ² {x:e}, grid {lo}…{hi} × {n}"
                );
            }
        }
        // a grid without width keeps the logarithm
        assert!(cell_edges(0.0, 0.0, 8).is_empty());
    }
}
