//! The interpolator of figure 1.9, (1.14): an increment ũ over t̃ ticks becomes t̃
//! samples û = ũ/t̃ in the FIFO.
//!
//! The split is done in fixed-point counts: each DOF's ũ (counts of 2⁻³²) is divided
//! into t̃ integers differing by at most one count, so the samples sum to ũ exactly
//! (the integral is kept bit for bit) and, being the most even integer split, have
//! no more energy than the samples the sender summed (Cauchy–Schwarz on the grid).
//!
//! When the FIFO cannot take t̃ samples (a burst after a long outage), the stretch
//! is spread over the free slots with its interpolated energy ũ²/t̃ (the compressor
//! law, [`spread`]); with no free slot it is merged into the newest sample. Both
//! are passive; both are counted.

use super::buffer::SampleRing;
use super::compander::spread;
use super::reservoir::Reservoir;
use super::subtractor::Increment;
use crate::fixed::FixedSum;

/// How an increment went into the FIFO.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolated {
    /// t̃ samples ũ/t̃ pushed, integral exact.
    Exact,
    /// Fewer free slots than t̃: spread over the free slots (energy kept).
    Squeezed,
    /// FIFO full: merged into the newest sample (energy kept).
    Merged,
}

/// Pushes the increment into the ring, (1.14); see the module docs.
pub fn interpolate<const N: usize>(
    inc: &Increment<N>,
    ring: &mut SampleRing<N>,
    mut reservoir: Option<&mut Reservoir<N>>,
) -> Interpolated {
    let free = ring.free();
    let t = inc.ticks.max(1);
    if t == 1 && free > 0 {
        // The usual case, one packet per tick: no division.
        let mut x = [0.0; N];
        for (xd, &c) in x.iter_mut().zip(&inc.counts) {
            *xd = FixedSum::counts_to_value(c);
        }
        ring.push_back(x);
        return Interpolated::Exact;
    }
    if t <= free as u64 {
        let t_i = t as i64;
        let mut q = [0i64; N];
        let mut r = [0i64; N];
        for d in 0..N {
            q[d] = inc.counts[d].div_euclid(t_i);
            r[d] = inc.counts[d].rem_euclid(t_i);
        }
        for j in 0..t_i {
            let mut x = [0.0; N];
            for d in 0..N {
                x[d] = FixedSum::counts_to_value(q[d] + i64::from(j < r[d]));
            }
            ring.push_back(x);
        }
        return Interpolated::Exact;
    }
    let tf = t as f64;
    if free > 0 {
        let mut x = [0.0; N];
        for (d, (xd, &counts)) in x.iter_mut().zip(&inc.counts).enumerate() {
            let sum = FixedSum::counts_to_value(counts);
            *xd = spread(
                sum,
                sum * sum / tf,
                free,
                reservoir.as_deref_mut().map(|r| (r, d)),
            );
        }
        for _ in 0..free {
            ring.push_back(x);
        }
        return Interpolated::Squeezed;
    }
    if let Some(back) = ring.back_mut() {
        for (d, (b, &counts)) in back.iter_mut().zip(&inc.counts).enumerate() {
            let inc_sum = FixedSum::counts_to_value(counts);
            let sum = *b + inc_sum;
            let energy = *b * *b + inc_sum * inc_sum / tf;
            *b = spread(sum, energy, 1, reservoir.as_deref_mut().map(|r| (r, d)));
        }
    }
    Interpolated::Merged
}
