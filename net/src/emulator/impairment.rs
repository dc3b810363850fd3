//! Per-datagram impairments besides loss: duplication, corruption and netem-style
//! reordering.
//!
//! - Duplication (netem `duplicate P [CORR]`): a datagram that survives loss is sent
//!   twice with probability `P`; each copy draws its own delay, reorder and corruption
//!   decisions. (netem decides loss and duplication independently and lets a
//!   duplicate make up for a loss; here loss is decided once per sent datagram, so the
//!   loss rate and the duplication rate are each exactly what is configured.)
//! - Corruption (netem `corrupt P [CORR]`): a copy is corrupted with probability `P` by
//!   flipping one uniformly chosen bit of its payload, as netem does. Empty datagrams
//!   cannot be corrupted.
//! - Reordering (netem `reorder P [CORR] [gap N]`): the link counts datagrams that
//!   took the normal delayed path; once `N − 1` of them have gone since the last
//!   reordered one, each further datagram is, with probability `P`, sent immediately
//!   (no propagation delay; it still waits for the rate limiter) and the count
//!   restarts. `gap = 1` makes every datagram eligible. As in netem this only
//!   reorders when there is a delay to skip.

use serde::Deserialize;
use teleop_core::rng::Rng;

use super::delay::CorrelatedUniform;

/// A probability with netem-style correlation, for duplication and corruption.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Chance {
    /// Probability per datagram, in [0, 1]; 0 disables the impairment.
    pub probability: f64,
    /// Correlation ρ of successive draws, in [0, 1).
    pub correlation: f64,
}

/// netem's `reorder` settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReorderConfig {
    /// Probability that an eligible datagram skips the delay, in [0, 1]; 0 disables.
    pub probability: f64,
    /// Correlation ρ of successive draws, in [0, 1).
    pub correlation: f64,
    /// netem's `gap`: after a reordered datagram, `gap − 1` datagrams are always
    /// delayed before the next may be reordered; ≥ 1 (default 1).
    pub gap: u32,
}

impl Default for ReorderConfig {
    /// Reordering off, gap 1.
    fn default() -> Self {
        ReorderConfig {
            probability: 0.0,
            correlation: 0.0,
            gap: 1,
        }
    }
}

/// Runtime state of a [`Chance`].
#[derive(Debug, Clone)]
pub(crate) struct ChanceSampler {
    probability: f64,
    uniform: CorrelatedUniform,
    rng: Rng,
}

impl ChanceSampler {
    pub(crate) fn new(chance: &Chance, mut rng: Rng) -> Self {
        ChanceSampler {
            probability: chance.probability,
            uniform: CorrelatedUniform::new(chance.correlation, &mut rng),
            rng,
        }
    }

    /// Whether the impairment hits this datagram (draws nothing when disabled).
    pub(crate) fn hit(&mut self) -> bool {
        self.probability > 0.0 && self.uniform.next(&mut self.rng) < self.probability
    }

    /// A uniform integer in [0, n) from this sampler's stream (n > 0).
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        self.rng.below(n)
    }
}

/// Runtime state of a [`ReorderConfig`].
#[derive(Debug, Clone)]
pub(crate) struct ReorderSampler {
    chance: ChanceSampler,
    gap: u32,
    counter: u32,
}

impl ReorderSampler {
    pub(crate) fn new(config: &ReorderConfig, rng: Rng) -> Self {
        ReorderSampler {
            chance: ChanceSampler::new(
                &Chance {
                    probability: config.probability,
                    correlation: config.correlation,
                },
                rng,
            ),
            gap: config.gap.max(1),
            counter: 0,
        }
    }

    /// Whether this datagram skips the delay (netem's "put at the head of the queue").
    pub(crate) fn immediate(&mut self) -> bool {
        if self.chance.probability <= 0.0 {
            return false;
        }
        if self.counter + 1 < self.gap || !self.chance.hit() {
            self.counter = self.counter.saturating_add(1);
            false
        } else {
            self.counter = 0;
            true
        }
    }
}
