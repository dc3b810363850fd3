//! One-way delay models as Linux netem defines them: a mean μ plus a jitter σ drawn
//! from a uniform, normal, Pareto or Pareto-normal distribution, optionally
//! correlated from packet to packet.
//!
//! netem computes `delay = μ + σ·Y` where `Y` comes from a distribution table indexed
//! by a (possibly correlated) uniform random number. The tables are inverse
//! cumulative distribution functions, so here `Y = F⁻¹(u)` is evaluated exactly
//! instead of looked up ([`DelayDistribution::unit_quantile`]):
//!
//! - `uniform`: `Y = 2u − 1`, i.e. delay uniform in [μ − σ, μ + σ] (netem's default
//!   when no distribution is named);
//! - `normal`: `Y = Φ⁻¹(u)`, clipped to ±4 as netem's 16-bit table (scale 8192) is;
//! - `pareto`: iproute2's table, a Pareto law of shape 3 shifted to mean zero and
//!   scaled by 4/3: `Y = 4/3·((1 − u)^(−1/3) − 1.5)`, clipped to 32767/8192;
//! - `pareto-normal`: iproute2's table, the comonotone mix
//!   `Y = 0.25·Φ⁻¹(u) + 0.75·Y_pareto(u)`, clipped to [−4, 32767/8192].
//!
//! A constant delay is `jitter_ms = 0`. A negative draw (μ − σ·|Y| < 0) is clamped to
//! zero delay, as netem sends such packets at once.
//!
//! Correlation follows netem's `get_crandom`: with correlation ρ the uniform number
//! is `u_n = (1 − ρ)·U_n + ρ·u_{n−1}` with `U_n` fresh. Like netem's, this makes
//! consecutive delays similar but also narrows the marginal distribution (the
//! correlated `u` concentrates around ½): a known property of netem kept for
//! fidelity, so quantile guarantees hold for ρ = 0 only.
//!
//! # Delivery order
//!
//! `order` ([`DeliveryOrder`]) says whether that jitter may reorder datagrams:
//!
//! - `jitter` (the default, netem's `tfifo`): datagram n leaves at
//!   `d_n = t_n + D_n` (`t_n` its departure from the rate limiter, or its send time
//!   without one; `D_n` its draw), so with jitter larger than the packet spacing
//!   nearly every datagram overtakes or is overtaken;
//! - `fifo` (netem with a `pfifo` child, or a queue on a single path): the draw is
//!   followed by a first-in-first-out queue, `d_n = max(t_n + D_n, d_{n−1})` with
//!   `d_{n−1}` the delivery time of the previous delayed copy on the link, so no
//!   datagram overtakes an earlier one through jitter.
//!
//! In `fifo` order no datagram's delay is ever shorter than its own draw, so the
//! delay law is raised: every quantile is at least the drawn law's and the mean
//! grows. How much depends on the spacing: when datagrams are further apart than
//! the jitter's whole range nothing changes at all; at 1 ms spacing with ±30 ms
//! normal jitter the delay becomes roughly the running maximum of the recent draws
//! (the low quantiles rise most: 100 ± 30 ms becomes about 150 ms mean, 121 ms at
//! the 1 % quantile, the maximum unchanged).
//!
//! Interplay with the other impairments, in `fifo` order:
//! - losses, blackouts, the rate limit and queue overflows are decided before the
//!   delay and use the same random draws in both orders: `fifo` only retimes, it
//!   never loses, adds or alters a datagram (and draws nothing itself);
//! - a trace's delays are queued the same way as drawn ones;
//! - a duplicate is a second copy with its own draw, queued behind the first, so
//!   (unless `reorder` picks one of them) the copy arrives at or after the
//!   original;
//! - a datagram picked by netem's `reorder` skips the delay and the queue (it
//!   leaves at `t_n` and does not hold back later ones), so `reorder` still
//!   reorders, as netem's does with a `pfifo` child.

use serde::Deserialize;
use teleop_core::rng::Rng;

/// netem's table range for normal-type distributions: ±4 (16-bit table at scale 8192).
const NORMAL_CLIP: f64 = 4.0;
/// netem's upper clip for Pareto table entries: 32767 / 8192.
const PARETO_CLIP: f64 = 32767.0 / 8192.0;

/// Shape of the jitter around the mean delay (netem's `distribution`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DelayDistribution {
    /// Uniform in [μ − σ, μ + σ] (netem's default).
    #[default]
    Uniform,
    /// Normal with mean μ and standard deviation σ, clipped at ±4σ.
    Normal,
    /// iproute2's `pareto` table: heavy right tail, lower bound μ − 2σ/3.
    Pareto,
    /// iproute2's `paretonormal` table: ¼ normal + ¾ Pareto.
    ParetoNormal,
}

impl DelayDistribution {
    /// The standardized jitter `Y = F⁻¹(u)` for a uniform `u` in [0, 1]; the delay is
    /// `μ + σ·Y` (dimensionless). Always finite.
    pub fn unit_quantile(self, u: f64) -> f64 {
        let u = if u.is_nan() { 0.5 } else { u.clamp(0.0, 1.0) };
        match self {
            DelayDistribution::Uniform => 2.0 * u - 1.0,
            DelayDistribution::Normal => inverse_normal_cdf(u).clamp(-NORMAL_CLIP, NORMAL_CLIP),
            DelayDistribution::Pareto => pareto_unit(u),
            DelayDistribution::ParetoNormal => {
                let n = inverse_normal_cdf(u).clamp(-NORMAL_CLIP, NORMAL_CLIP);
                (0.25 * n + 0.75 * pareto_unit(u)).clamp(-NORMAL_CLIP, PARETO_CLIP)
            }
        }
    }
}

/// iproute2's Pareto table entry for quantile `u`: shape 3, mean removed, scaled 4/3.
fn pareto_unit(u: f64) -> f64 {
    let tail = 1.0 - u;
    if tail <= 0.0 {
        return PARETO_CLIP;
    }
    (4.0 / 3.0 * (tail.powf(-1.0 / 3.0) - 1.5)).min(PARETO_CLIP)
}

/// Inverse of the standard normal CDF Φ⁻¹(p) (dimensionless), by Acklam's rational
/// approximation (relative error below 1.2e-9). Returns −∞ for p ≤ 0, +∞ for p ≥ 1
/// and NaN for NaN.
pub fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.02425;
    if p.is_nan() {
        return f64::NAN;
    }
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    }
}

/// The order in which delayed datagrams may leave the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DeliveryOrder {
    /// netem's default: each datagram leaves at send time + its own delay, so with
    /// jitter larger than the inter-packet gap a later datagram may overtake an
    /// earlier one.
    #[default]
    Jitter,
    /// First in, first out: a datagram never leaves before one sent earlier (its
    /// delivery time is raised to the previous one's), as on a single wired path.
    /// Datagrams picked by the `reorder` impairment still jump the queue.
    Fifo,
}

/// Delay settings (netem's `delay TIME [JITTER [CORRELATION]] [distribution DIST]`,
/// plus the delivery order: see the module docs).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DelayConfig {
    /// Mean one-way delay μ (ms), finite and ≥ 0.
    pub mean_ms: f64,
    /// Jitter σ (ms), finite and ≥ 0: the half-width for `uniform`, the standard
    /// deviation for `normal`, the scale of the table for the Pareto laws. 0 gives a
    /// constant delay.
    pub jitter_ms: f64,
    /// Correlation ρ of successive jitter draws, in [0, 1) (netem's percentage / 100).
    pub correlation: f64,
    /// Shape of the jitter.
    pub distribution: DelayDistribution,
    /// Whether jitter may reorder datagrams (`jitter`, the default) or delivery is
    /// first in, first out (`fifo`); see the module docs.
    pub order: DeliveryOrder,
}

impl Default for DelayConfig {
    /// No delay, no jitter.
    fn default() -> Self {
        DelayConfig {
            mean_ms: 0.0,
            jitter_ms: 0.0,
            correlation: 0.0,
            distribution: DelayDistribution::Uniform,
            order: DeliveryOrder::Jitter,
        }
    }
}

/// netem's correlated uniform generator (`get_crandom`): `u_n = (1 − ρ)·U_n + ρ·u_{n−1}`.
#[derive(Debug, Clone)]
pub(crate) struct CorrelatedUniform {
    rho: f64,
    last: f64,
}

impl CorrelatedUniform {
    /// A generator with correlation `rho` in [0, 1); the memory starts at a fresh draw.
    pub(crate) fn new(rho: f64, rng: &mut Rng) -> Self {
        CorrelatedUniform {
            rho,
            last: rng.uniform(),
        }
    }

    /// The next correlated uniform number in [0, 1).
    pub(crate) fn next(&mut self, rng: &mut Rng) -> f64 {
        let u = rng.uniform();
        if self.rho == 0.0 {
            return u;
        }
        let v = (1.0 - self.rho) * u + self.rho * self.last;
        self.last = v;
        v
    }
}

/// Draws per-datagram delays (ns) from a validated [`DelayConfig`].
#[derive(Debug, Clone)]
pub(crate) struct DelaySampler {
    mean_ns: f64,
    jitter_ns: f64,
    distribution: DelayDistribution,
    uniform: CorrelatedUniform,
    rng: Rng,
}

impl DelaySampler {
    pub(crate) fn new(config: &DelayConfig, mut rng: Rng) -> Self {
        DelaySampler {
            mean_ns: config.mean_ms * 1e6,
            jitter_ns: config.jitter_ms * 1e6,
            distribution: config.distribution,
            uniform: CorrelatedUniform::new(config.correlation, &mut rng),
            rng,
        }
    }

    /// One delay draw (ns), ≥ 0.
    pub(crate) fn sample_ns(&mut self) -> u64 {
        if self.jitter_ns == 0.0 {
            return ns_f64_to_u64(self.mean_ns);
        }
        let u = self.uniform.next(&mut self.rng);
        let y = self.distribution.unit_quantile(u);
        ns_f64_to_u64(self.mean_ns + self.jitter_ns * y)
    }
}

/// Rounds a non-negative nanosecond count held in `f64` to `u64` (negatives and NaN
/// give 0; huge values saturate).
pub(crate) fn ns_f64_to_u64(ns: f64) -> u64 {
    if ns.is_nan() || ns <= 0.0 {
        0
    } else {
        // `as` saturates at u64::MAX.
        ns.round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_normal_cdf_matches_tabulated_quantiles() {
        for (p, z) in [
            (0.5, 0.0),
            (0.841_344_746_068_542_9, 1.0),
            (0.975, 1.959_963_984_540_054),
            (0.001, -3.090_232_306_167_813_5),
            (0.999_999, 4.753_424_308_822_899),
            (0.01, -2.326_347_874_040_841),
        ] {
            let got = inverse_normal_cdf(p);
            assert!((got - z).abs() < 1e-8, "Φ⁻¹({p}) = {got}, expected {z}");
        }
    }

    #[test]
    fn unit_quantiles_are_finite_and_monotone_on_the_closed_interval() {
        for d in [
            DelayDistribution::Uniform,
            DelayDistribution::Normal,
            DelayDistribution::Pareto,
            DelayDistribution::ParetoNormal,
        ] {
            let mut prev = f64::NEG_INFINITY;
            for i in 0..=10_000 {
                let y = d.unit_quantile(i as f64 / 10_000.0);
                assert!(y.is_finite(), "{d:?} at {i}");
                assert!(y >= prev, "{d:?} not monotone at {i}");
                prev = y;
            }
            assert!(d.unit_quantile(f64::NAN).is_finite());
        }
        assert_eq!(DelayDistribution::Pareto.unit_quantile(0.0), -2.0 / 3.0);
    }
}
