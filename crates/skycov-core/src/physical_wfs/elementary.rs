//! sin/cos and ln for the frame's inner loops (the pupil field e^{iφ} of image.rs and the
//! Box–Muller normals of the screens), without libm's calls: the profile of a frame spent 62 % of
//! its instructions in `sincos` (docs/performance.md, "Cheaper physical-optics frames"). Both
//! agree with the standard library to rounding (a few units in the last place, tested), so every
//! screen, image and statistic is the same to rounding.
//!
//! * sin, cos: x = n·π/2 + r by a three-part Cody–Waite reduction (π/2 = P1 + P2 + P3, P1 and P2
//!   of 32 bits, so n·P1 and n·P2 are exact for |n| < 2²¹: |x| ≤ 3·10⁶), |r| ≤ π/4, and the
//!   Taylor series of sin r to r¹⁷ and cos r to r¹⁶ (truncation ≤ r¹⁹/19! ≈ 1e-19 and
//!   r¹⁸/18! ≈ 2e-18 at π/4); the quadrant n mod 4 picks the signs (Abramowitz & Stegun 4.3.16).
//! * ln: x = 2^e·m, m ∈ [√½, √2), ln m = 2 atanh s = 2(s + s³/3 + s⁵/5 + …), s = (m − 1)/(m + 1),
//!   |s| ≤ 0.172, to s²³ (A&S 4.1.27), plus e·ln 2 in two parts; for normal x > 0 only.

use std::f64::consts::FRAC_2_PI;

/// π/2 in three parts (32 + 32 + 53 bits), their sum π/2 to ~1e-37.
const P1: f64 = 1.570_796_326_734_125_6;
const P2: f64 = 6.077_100_506_303_966e-11;
const P3: f64 = 2.022_266_248_795_950_6e-21;
/// Largest |x| of [`sin_cos`] (n·P1, n·P2 exact).
pub const MAX_SIN_COS_ARG: f64 = 3.0e6;
/// ln 2 in two parts (32 bits + the rest).
const LN2_HI: f64 = 0.693_147_180_369_123_8;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;

/// 1.5·2⁵²: (v + M) − M is v rounded to the nearest integer (|v| < 2⁵¹), and the low bits of
/// v + M hold that integer (two's complement), without a call to `round`.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// The mantissa bits of √2 (m ∈ [1, 2) is > √2 iff its mantissa bits are).
const SQRT2_MANTISSA: u64 = 0x0006_a09e_667f_3bcd;
const MANTISSA: u64 = 0x000f_ffff_ffff_ffff;

/// Horner's rule from the inside out: c[0] + x (c[1] + … + x (c[N−1] + x · innermost)), the
/// innermost term given whole (so each series keeps its own last operation). A written-out
/// nesting of these depths takes rustfmt minutes; the loop unrolls to the same operations.
#[inline(always)]
fn horner<const N: usize>(x: f64, c: [f64; N], innermost: f64) -> f64 {
    let mut p = innermost;
    for k in (0..N).rev() {
        p = c[k] + x * p;
    }
    p
}

/// sin and cos for |x| ≤ [`MAX_SIN_COS_ARG`], branch-free (so that loops over slices vectorise).
#[inline(always)]
fn sin_cos_kernel(x: f64) -> (f64, f64) {
    let t = x * FRAC_2_PI + ROUND_MAGIC;
    let q = t.to_bits() & 3;
    let n = t - ROUND_MAGIC;
    let r = ((x - n * P1) - n * P2) - n * P3;
    let r2 = r * r;
    // Taylor coefficients (−1)^k/(2k+1)! and (−1)^k/(2k)!, Horner in r²
    let s = r + r
        * r2
        * horner(
            r2,
            [
                -1.0 / 6.0,
                1.0 / 120.0,
                -1.0 / 5040.0,
                1.0 / 362_880.0,
                -1.0 / 39_916_800.0,
                1.0 / 6_227_020_800.0,
            ],
            -1.0 / 1_307_674_368_000.0 + r2 * (1.0 / 355_687_428_096_000.0),
        );
    let c = horner(
        r2,
        [
            1.0,
            -0.5,
            1.0 / 24.0,
            -1.0 / 720.0,
            1.0 / 40_320.0,
            -1.0 / 3_628_800.0,
            1.0 / 479_001_600.0,
        ],
        -1.0 / 87_178_291_200.0 + r2 * (1.0 / 20_922_789_888_000.0),
    );
    // quadrant q: (s, c), (c, −s), (−s, −c), (−c, s) — a swap for odd q, then sign bits
    let swap = 0u64.wrapping_sub(q & 1);
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let a = (cb & swap) | (sb & !swap);
    let b = (sb & swap) | (cb & !swap);
    (
        f64::from_bits(a ^ ((q & 2) << 62)),
        f64::from_bits(b ^ (((q + 1) & 2) << 62)),
    )
}

/// ln x for normal x > 0, branch-free.
#[inline(always)]
fn ln_kernel(x: f64) -> f64 {
    let bits = x.to_bits();
    let big = ((bits & MANTISSA) > SQRT2_MANTISSA) as u64;
    // m ∈ [√½, √2): the exponent field 1023 − big; e = the biased exponent + big − 1023
    let m = f64::from_bits((bits & MANTISSA) | ((0x3ff - big) << 52));
    let e = f64::from_bits(0x4330_0000_0000_0000 | (((bits >> 52) & 0x7ff) + big)) - 4_503_599_627_371_519.0;
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    // 1 + s²/3 + s⁴/5 + … + s²²/23, Horner in s²
    let series = horner(
        s2,
        [
            1.0,
            1.0 / 3.0,
            1.0 / 5.0,
            1.0 / 7.0,
            1.0 / 9.0,
            1.0 / 11.0,
            1.0 / 13.0,
            1.0 / 15.0,
            1.0 / 17.0,
            1.0 / 19.0,
        ],
        1.0 / 21.0 + s2 / 23.0,
    );
    e * LN2_HI + (2.0 * s * series + e * LN2_LO)
}

/// (sin x, cos x) for |x| ≤ [`MAX_SIN_COS_ARG`] (beyond it, and for NaN, the standard library's).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() > MAX_SIN_COS_ARG {
        return x.sin_cos();
    }
    sin_cos_kernel(x)
}

/// ln x for normal x > 0 (0, subnormals, infinities and NaN: the standard library's).
#[inline]
pub fn ln(x: f64) -> f64 {
    if !(x.is_normal() && x > 0.0) {
        return x.ln();
    }
    ln_kernel(x)
}

/// Box–Muller on slices: (g₁, g₂) = √(−2 ln u₁)·(cos 2πu₂, sin 2πu₂) for uniforms on (0, 1)
/// (`SplitMix64::uniform`: normal numbers ≥ 2⁻⁵⁴), the same numbers as [`ln`] and [`sin_cos`]
/// one by one; the loop vectorises (AVX2 where the processor has it: the same IEEE operations,
/// so the same bits).
pub fn box_muller(u1: &[f64], u2: &[f64], g1: &mut [f64], g2: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above)
        return unsafe { box_muller_avx2(u1, u2, g1, g2) };
    }
    box_muller_loop(u1, u2, g1, g2);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn box_muller_avx2(u1: &[f64], u2: &[f64], g1: &mut [f64], g2: &mut [f64]) {
    box_muller_loop(u1, u2, g1, g2);
}

#[inline(always)]
fn box_muller_loop(u1: &[f64], u2: &[f64], g1: &mut [f64], g2: &mut [f64]) {
    let two_pi = 2.0 * std::f64::consts::PI;
    for (((a, b), x), y) in u1.iter().zip(u2).zip(g1.iter_mut()).zip(g2.iter_mut()) {
        let r = (-2.0 * ln_kernel(*a)).sqrt();
        let (s, c) = sin_cos_kernel(two_pi * b);
        *x = r * c;
        *y = r * s;
    }
}

/// [`sin_cos`] over a slice (the loop vectorises, AVX2 where available; the same bits).
pub fn sin_cos_slice(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above)
        unsafe { sin_cos_avx2(x, sin, cos) };
    } else {
        sin_cos_loop(x, sin, cos);
    }
    #[cfg(not(target_arch = "x86_64"))]
    sin_cos_loop(x, sin, cos);
    // the arguments outside the reduction's range (and NaN): the standard library's
    for ((v, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        if v.is_nan() || v.abs() > MAX_SIN_COS_ARG {
            (*s, *c) = v.sin_cos();
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sin_cos_avx2(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    sin_cos_loop(x, sin, cos);
}

#[inline(always)]
fn sin_cos_loop(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    for ((v, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        (*s, *c) = sin_cos_kernel(*v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rng::SplitMix64;

    /// Against the standard library (libm, correctly rounded to < 1 ulp): |Δ| ≤ 4e-16 absolute
    /// for sin and cos (values ≤ 1: ~2 ulp of 1, the reduction's and Horner's rounding) over 10⁶
    /// arguments uniform in ±50 rad (the pupil phases) and 10⁵ in ±3·10⁶ (the reduction's
    /// range: |Δ| ≤ 4e-16 + 1e-22·|x|, the rounding of x itself is the same for both), the
    /// quadrant boundaries ±kπ/4 and 0; the signs of sin and cos and sin² + cos² = 1 follow.
    #[test]
    fn sin_cos_is_the_standard_librarys_to_rounding() {
        let mut rng = SplitMix64::new(3);
        let check = |x: f64| {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            let tol = 4e-16 + 1e-22 * x.abs();
            assert!(
                (s - s0).abs() <= tol && (c - c0).abs() <= tol,
                "x = {x}: ({s}, {c}) vs ({s0}, {c0})"
            );
        };
        for _ in 0..1_000_000 {
            check(100.0 * (rng.uniform() - 0.5));
        }
        for _ in 0..100_000 {
            check(2.0 * MAX_SIN_COS_ARG * (rng.uniform() - 0.5));
        }
        for k in -400..=400 {
            let x = k as f64 * std::f64::consts::FRAC_PI_4;
            for d in [-1e-15, 0.0, 1e-15] {
                check(x + d);
            }
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(1e7);
        assert_eq!(
            (s, c),
            1e7f64.sin_cos(),
            "beyond the range: the standard library's"
        );
        assert!(sin_cos(f64::NAN).0.is_nan());
    }

    /// The slice versions are the scalar ones bit for bit (the same IEEE operations, vectorised
    /// or not), beyond the range too; Box–Muller of slices is ln and sin_cos one by one.
    #[test]
    fn slices_are_the_scalar_functions() {
        let mut rng = SplitMix64::new(11);
        let n = 1003;
        let mut x: Vec<f64> = (0..n).map(|_| 100.0 * (rng.uniform() - 0.5)).collect();
        x[7] = 1e7;
        x[8] = f64::NAN;
        let (mut s, mut c) = (vec![0.0; n], vec![0.0; n]);
        sin_cos_slice(&x, &mut s, &mut c);
        for k in 0..n {
            let (a, b) = sin_cos(x[k]);
            assert!(a.to_bits() == s[k].to_bits() && b.to_bits() == c[k].to_bits() || x[k].is_nan());
        }
        assert!(s[8].is_nan() && c[8].is_nan());
        let u1: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
        let u2: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
        let (mut g1, mut g2) = (vec![0.0; n], vec![0.0; n]);
        box_muller(&u1, &u2, &mut g1, &mut g2);
        for k in 0..n {
            let r = (-2.0 * ln(u1[k])).sqrt();
            let (sn, cs) = sin_cos(2.0 * std::f64::consts::PI * u2[k]);
            assert_eq!((g1[k], g2[k]), (r * cs, r * sn));
        }
    }

    /// Against the standard library: |Δ| ≤ 3e-16·max(|ln x|, 1) (~1.5 ulp of the larger of
    /// e·ln 2 and ln m, whose sum cancels towards x = ½·√2…1) over 10⁶ uniforms on (0, 1) (the
    /// Box–Muller argument), 10⁵ log-uniform over 1e-300 … 1e300, and at 1, 2, √2 ± 1 ulp and
    /// the powers of two (e·ln 2 to rounding); 0, negatives and NaN as the library.
    #[test]
    fn ln_is_the_standard_librarys_to_rounding() {
        let mut rng = SplitMix64::new(5);
        let check = |x: f64| {
            let (a, b) = (ln(x), x.ln());
            assert!((a - b).abs() <= 3e-16 * b.abs().max(1.0), "x = {x}: {a} vs {b}");
        };
        for _ in 0..1_000_000 {
            check(rng.uniform());
        }
        for _ in 0..100_000 {
            check(10f64.powf(600.0 * (rng.uniform() - 0.5)));
        }
        let r2 = std::f64::consts::SQRT_2;
        for x in [
            1.0,
            2.0,
            0.5,
            r2,
            f64::from_bits(r2.to_bits() + 1),
            f64::from_bits(r2.to_bits() - 1),
            0.5 / (1u64 << 53) as f64,
            1.0 - 0.5 / (1u64 << 53) as f64,
        ] {
            check(x);
        }
        for k in -1000..1000 {
            check(2f64.powi(k));
        }
        assert_eq!(ln(1.0), 0.0);
        assert_eq!(ln(0.0), f64::NEG_INFINITY);
        assert!(ln(-1.0).is_nan() && ln(f64::NAN).is_nan());
    }
}
