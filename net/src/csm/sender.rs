//! The summer and packetizer of figure 1.9: Σu per DOF in fixed point.

use crate::fixed::FixedSum;

/// Largest wave magnitude a sender lets into the channel (wave units); larger
/// samples are clamped, so every square and every per-packet difference stays far
/// inside the exact range of [`FixedSum`].
pub const MAX_WAVE: f64 = 32768.0;

/// What a CsmSums packet carries: the sample index k (samples summed so far) and
/// Σ_{j≤k} u(j) per DOF as fixed-point counts of 2⁻³² (wave units × ticks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CsmSums<const N: usize = 6> {
    /// Sample index k ≥ 1: the number of samples in the sums.
    pub index: u64,
    /// Σu(k) per DOF (wrapping; only differences are meaningful).
    pub sums: [FixedSum; N],
}

/// Summer and packetizer (figure 1.9): Σu(k) = Σ_{j≤k} u(j), packet {k, Σu(k)}.
#[derive(Debug, Clone)]
pub struct CsmSender<const N: usize = 6> {
    index: u64,
    sums: [FixedSum; N],
    refused: u64,
}

impl<const N: usize> Default for CsmSender<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// Rounds one wave sample to the fixed-point grid as a sender lets it into the
/// channel: non-finite → 0, |u| > [`MAX_WAVE`] → clamped. Returns the counts and
/// whether the sample had to be changed beyond rounding.
#[inline]
pub(crate) fn admit(u: f64) -> (i64, bool) {
    if !u.is_finite() {
        return (0, true);
    }
    let clamped = u.clamp(-MAX_WAVE, MAX_WAVE);
    // In range by construction, so quantize cannot refuse it.
    let c = FixedSum::quantize(clamped).unwrap_or(0);
    (c, clamped != u)
}

impl<const N: usize> CsmSender<N> {
    /// A sender at index 0 with all sums zero (the receiver starts from the same state).
    pub fn new() -> Self {
        CsmSender {
            index: 0,
            sums: [FixedSum::default(); N],
            refused: 0,
        }
    }

    /// Adds this tick's wave u (wave units, per DOF) and returns the packet to send.
    ///
    /// Each sample is rounded once to 2⁻³² (non-finite samples count as 0 and
    /// samples beyond ±[`MAX_WAVE`] are clamped; both are counted in
    /// [`CsmSender::refused`]). `entered`, if given, receives the samples as they
    /// entered the channel: account the channel's input energy on these.
    pub fn push(&mut self, u: &[f64; N], entered: Option<&mut [f64; N]>) -> CsmSums<N> {
        let mut changed = false;
        let mut out = [0.0; N];
        for d in 0..N {
            let (c, bad) = admit(u[d]);
            changed |= bad;
            self.sums[d].add_counts(c);
            out[d] = FixedSum::counts_to_value(c);
        }
        if changed {
            self.refused += 1;
        }
        if let Some(e) = entered {
            *e = out;
        }
        self.index += 1;
        self.packet()
    }

    /// The packet for the current state (the last one [`CsmSender::push`] returned).
    pub fn packet(&self) -> CsmSums<N> {
        CsmSums {
            index: self.index,
            sums: self.sums,
        }
    }

    /// Samples summed so far (ticks).
    pub fn index(&self) -> u64 {
        self.index
    }

    /// Ticks whose input had a non-finite or out-of-range sample.
    pub fn refused(&self) -> u64 {
        self.refused
    }
}
