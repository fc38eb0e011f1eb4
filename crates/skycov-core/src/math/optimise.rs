//! One-dimensional and simplex minimisers and a root bracket, for controller tuning and the
//! location of margin crossings.

/// Scan of a 1-D parameter on `n` nodes, then `iters` golden-section steps around the best
/// feasible node (feasibility may be an interval; the refinement stays between its
/// neighbours). Returns the best parameter found, or None if no node is feasible.
pub fn scan_then_golden(cost: impl Fn(f64) -> f64, lo: f64, hi: f64, n0: usize, iters: usize) -> Option<f64> {
    // A narrow feasible interval can fall between scan nodes: refine the scan up to 8× before
    // declaring the problem infeasible.
    let mut n = n0;
    let (xs, vals) = loop {
        let xs: Vec<f64> = (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect();
        let vals: Vec<f64> = xs.iter().map(|&x| cost(x)).collect();
        if vals.iter().any(|v| v.is_finite()) || n >= 8 * n0 {
            break (xs, vals);
        }
        n = 2 * n - 1;
    };
    let (ibest, &vbest) = vals
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .min_by(|a, b| a.1.partial_cmp(b.1).unwrap_or(std::cmp::Ordering::Equal))?;
    let mut a = xs[ibest.saturating_sub(1)];
    let mut b = xs[(ibest + 1).min(n - 1)];
    // A margin cut next to the best node: move that end of the bracket onto the cut (bisection),
    // so that the golden section never straddles the infeasible side.
    let to_cut = |inside: f64, outside: f64| {
        let (mut good, mut bad) = (inside, outside);
        for _ in 0..14 {
            let mid = 0.5 * (good + bad);
            if cost(mid).is_finite() {
                good = mid;
            } else {
                bad = mid;
            }
        }
        good
    };
    if ibest > 0 && !vals[ibest - 1].is_finite() {
        a = to_cut(xs[ibest], a);
    }
    if ibest + 1 < n && !vals[ibest + 1].is_finite() {
        b = to_cut(xs[ibest], b);
    }
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - r * (b - a);
    let mut d = a + r * (b - a);
    let (mut fc, mut fd) = (cost(c), cost(d));
    for _ in 0..iters {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - r * (b - a);
            fc = cost(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + r * (b - a);
            fd = cost(d);
        }
    }
    let (xg, vg) = if fc < fd { (c, fc) } else { (d, fd) };
    // the bracket ends themselves (a cut may be the optimum)
    let (fa, fb) = (cost(a), cost(b));
    let mut best = (xs[ibest], vbest);
    for (x, v) in [(xg, vg), (a, fa), (b, fb)] {
        if v < best.1 {
            best = (x, v);
        }
    }
    Some(best.0)
}

/// Nelder–Mead simplex minimisation (standard coefficients 1, 2, ½, ½) [Nelder & Mead 1965].
pub fn nelder_mead(f: &dyn Fn(&[f64]) -> f64, x0: &[f64], step: f64, iters: usize) -> Vec<f64> {
    let n = x0.len();
    let mut pts: Vec<Vec<f64>> = vec![x0.to_vec()];
    for i in 0..n {
        let mut p = x0.to_vec();
        p[i] += step;
        pts.push(p);
    }
    let mut vals: Vec<f64> = pts.iter().map(|p| f(p)).collect();
    for _ in 0..iters {
        let mut idx: Vec<usize> = (0..=n).collect();
        idx.sort_by(|&a, &b| vals[a].partial_cmp(&vals[b]).unwrap_or(std::cmp::Ordering::Equal));
        pts = idx.iter().map(|&i| pts[i].clone()).collect();
        vals = idx.iter().map(|&i| vals[i]).collect();
        if (vals[n] - vals[0]).abs() <= 1e-10 * vals[0].abs() {
            break;
        }
        let centroid: Vec<f64> = (0..n)
            .map(|j| pts[..n].iter().map(|p| p[j]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|j| centroid[j] + t * (pts[n][j] - centroid[j]))
                .collect()
        };
        let xr = along(-1.0);
        let fr = f(&xr);
        if fr < vals[0] {
            let xe = along(-2.0);
            let fe = f(&xe);
            if fe < fr {
                pts[n] = xe;
                vals[n] = fe;
            } else {
                pts[n] = xr;
                vals[n] = fr;
            }
        } else if fr < vals[n - 1] {
            pts[n] = xr;
            vals[n] = fr;
        } else {
            let xc = along(0.5);
            let fcv = f(&xc);
            if fcv < vals[n] {
                pts[n] = xc;
                vals[n] = fcv;
            } else {
                for i in 1..=n {
                    let p: Vec<f64> = (0..n)
                        .map(|j| pts[0][j] + 0.5 * (pts[i][j] - pts[0][j]))
                        .collect();
                    vals[i] = f(&p);
                    pts[i] = p;
                }
            }
        }
    }
    let (i, _) = vals
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.partial_cmp(b.1).unwrap_or(std::cmp::Ordering::Equal))
        .expect("simplex");
    pts[i].clone()
}

/// A root of `f` in [a, b] where f changes sign, by bisection.
pub fn bisect(mut a: f64, mut b: f64, f: impl Fn(f64) -> f64) -> f64 {
    let fa0 = f(a);
    let mut fa = fa0;
    // 48 halvings of a grid interval: far below any quoted digit of a crossing frequency
    for _ in 0..48 {
        let m = 0.5 * (a + b);
        let fm = f(m);
        if fm == 0.0 {
            return m;
        }
        if (fm < 0.0) == (fa < 0.0) {
            a = m;
            fa = fm;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}
