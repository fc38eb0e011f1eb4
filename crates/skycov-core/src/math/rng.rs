//! The random number generator of the core: SplitMix64 [Steele, Lea & Flood 2014, OOPSLA],
//! with uniforms on (0, 1) from the top 53 bits and Box–Muller normals. The Python star fields
//! (python/skycov/starfield.py) hash with the same finaliser; `next_u64` is that finaliser
//! applied to the advanced state.

use std::f64::consts::PI;

/// SplitMix64: a 64-bit state advanced by the golden-ratio increment, output through a
/// variant-13 mix of Stafford's finaliser.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform on (0, 1): ((x >> 11) + ½)/2⁵³, never 0 (so ln u is finite).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Standard normal by Box–Muller (the cosine branch; one normal per two uniforms).
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_reference_sequence() {
        // seed 0: the first outputs of the reference implementation (Vigna, splitmix64.c)
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }
}
