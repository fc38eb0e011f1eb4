//! The M1-3 off-load transient, the disturbance the double stage and handovers must absorb.

use super::controller::check_finite;
use crate::error::{positive, Error, Result};
use std::f64::consts::PI;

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
    crate::psd::check_samples("n", n, "the number of samples (duration × frame rate)")?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transient_length_is_bounded_before_allocation() {
        // 1e7 s at 800 Hz (the CLI's --transient-duration 1e7): 8e9 samples, 64 GB
        let err = offload_transient(8_000_000_000, 800.0, 400.0, 0.5, 300.0, 0.5)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("invalid n = 8000000000") && err.contains("duration × frame rate"),
            "{err}"
        );
        assert_eq!(
            offload_transient(10, 800.0, 400.0, 0.5, 300.0, 0.5)
                .unwrap()
                .len(),
            10
        );
    }
}
