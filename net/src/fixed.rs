//! Fixed-point running sums whose differences are exact.
//!
//! A running sum Σu over a 24-hour session at 1 kHz has 86.4 M terms; in `f64` its
//! low bits are lost long before the end, and the receiver's difference
//! Σu(k_new) − Σu(k_last) (CSM subtractor (1.12, 1.13), wave-integral ΔU) would
//! carry that error. Instead every sample is rounded once to a multiple of
//! 2⁻³² ([`SCALE`]) and summed in a wrapping `i64`. The sum itself may wrap, but the
//! difference of two sums computed with wrapping subtraction is exact whenever the
//! true difference lies in ±2³¹ (in value units), i.e. per packet gap. The only
//! error is the single rounding of each sample (≤ 2⁻³³ ≈ 1.2e-10 per sample), and
//! that rounding is applied identically at both ends, so sender and receiver agree
//! bit for bit on the integral of what was sent.

/// Number of fractional bits.
pub const FRACTION_BITS: u32 = 32;
/// Value of one least significant bit: 2⁻³².
pub const LSB: f64 = 1.0 / (1u64 << FRACTION_BITS) as f64;
/// Counts per value unit: 2³².
pub const SCALE: f64 = (1u64 << FRACTION_BITS) as f64;
/// Largest magnitude a single sample or a difference of two sums may have (value units).
pub const MAX_ABS: f64 = (1u64 << 31) as f64;

/// A wrapping fixed-point running sum, 2⁻³² units per count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct FixedSum(pub i64);

impl FixedSum {
    /// Rounds one sample to fixed point (nearest count). `None` if the sample is not
    /// finite or its magnitude exceeds [`MAX_ABS`].
    #[inline]
    pub fn quantize(x: f64) -> Option<i64> {
        if !x.is_finite() || x.abs() >= MAX_ABS {
            return None;
        }
        // Round half away from zero, as `f64::round`, without its software call on
        // baseline x86-64: truncate, then fix up from the exact fractional part.
        let y = x * SCALE;
        let t = y as i64;
        let frac = y - t as f64;
        Some(t + i64::from(frac >= 0.5) - i64::from(frac <= -0.5))
    }

    /// Adds one sample already quantized with [`FixedSum::quantize`].
    #[inline]
    pub fn add_counts(&mut self, counts: i64) {
        self.0 = self.0.wrapping_add(counts);
    }

    /// Adds one sample; returns the value actually added (the rounded sample), or
    /// `None` (and adds nothing) if the sample is not representable.
    pub fn add(&mut self, x: f64) -> Option<f64> {
        let c = Self::quantize(x)?;
        self.add_counts(c);
        Some(c as f64 * LSB)
    }

    /// Exact difference `self − earlier` in value units (valid while the true
    /// difference lies within ±2³¹).
    #[inline]
    pub fn since(self, earlier: FixedSum) -> f64 {
        self.0.wrapping_sub(earlier.0) as f64 * LSB
    }

    /// Exact difference in counts.
    #[inline]
    pub fn counts_since(self, earlier: FixedSum) -> i64 {
        self.0.wrapping_sub(earlier.0)
    }

    /// Value in value units of a count difference (exact while |counts| < 2⁵³).
    #[inline]
    pub fn counts_to_value(counts: i64) -> f64 {
        counts as f64 * LSB
    }

    /// The square of a quantized sample, in counts, rounded up: for a sample of
    /// `counts` counts (value c·2⁻³²) returns ⌈c²·2⁻³²⌉, so a running Σu² built from
    /// it never understates the energy. Saturates at `i64::MAX` (for samples beyond
    /// about ±2¹⁵·⁵ in value, whose squares are not representable).
    pub fn square_counts_ceil(counts: i64) -> i64 {
        let c = counts.unsigned_abs() as u128;
        let sq = c * c;
        let up = (sq + ((1u128 << FRACTION_BITS) - 1)) >> FRACTION_BITS;
        i64::try_from(up).unwrap_or(i64::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_stay_exact_after_wrapping() {
        let mut s = FixedSum(i64::MAX - 5);
        let before = s;
        s.add(3.25).unwrap();
        assert!(s.0 < 0, "the sum wrapped");
        assert_eq!(s.since(before), 3.25);
    }

    #[test]
    fn quantize_rounds_like_f64_round() {
        let mut r = teleop_core::rng::Rng::new(5);
        for i in 0..200_000 {
            let x = match i % 4 {
                0 => (r.uniform() - 0.5) * 1e-6,
                1 => (r.uniform() - 0.5) * 4e9,
                2 => ((r.below(1 << 20) as f64) + 0.5) * LSB * if i % 8 == 2 { -1.0 } else { 1.0 },
                _ => (r.uniform() - 0.5) * 200.0,
            };
            if let Some(c) = FixedSum::quantize(x) {
                assert_eq!(c, (x * SCALE).round() as i64, "x = {x}");
            }
        }
    }

    #[test]
    fn non_finite_and_huge_samples_are_refused() {
        let mut s = FixedSum::default();
        assert_eq!(s.add(f64::NAN), None);
        assert_eq!(s.add(f64::INFINITY), None);
        assert_eq!(s.add(3e9), None);
        assert_eq!(s, FixedSum::default());
    }
}
