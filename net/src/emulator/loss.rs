//! Random loss models (Bernoulli, Gilbert–Elliott) and scheduled blackouts.
//!
//! - Bernoulli (netem `loss random P [CORR]`): each datagram is lost with probability
//!   `p`; with correlation ρ the uniform number compared with `p` is netem's
//!   correlated one (see [`super::delay`]), which makes losses come in runs but, as
//!   in netem, also moves the marginal loss rate away from `p` when `p ≠ ½`.
//! - Gilbert–Elliott (netem `loss gemodel p [r [1-h [1-k]]]`): a two-state Markov
//!   chain evaluated once per datagram. In the Good state a datagram is lost with
//!   probability `1−k`, in the Bad state with `1−h`; after the decision the chain
//!   moves Good→Bad with probability `p` and Bad→Good with `r`. The stationary share
//!   of Bad is `π_B = p/(p+r)`, the loss rate `π_G·(1−k) + π_B·(1−h)`, and with
//!   `1−h = 1`, `1−k = 0` (simple Gilbert) losses come in bursts of mean length `1/r`.
//!   Losses in Good count as `random`, losses in Bad as `burst`.
//! - Blackouts: [start, end) windows of time since the epoch in which every datagram
//!   sent is lost (link down, handover, route flap).

use serde::Deserialize;
use teleop_core::rng::Rng;

use super::delay::CorrelatedUniform;

/// Random loss model. Probabilities are fractions in [0, 1] (netem's percent / 100).
#[derive(Debug, Clone, PartialEq, Default, Deserialize, serde::Serialize)]
#[serde(tag = "model", rename_all = "kebab-case", deny_unknown_fields)]
pub enum LossConfig {
    /// No random loss.
    #[default]
    None,
    /// Independent (or netem-correlated) loss with probability `p`.
    Bernoulli {
        /// Loss probability per datagram, in [0, 1].
        p: f64,
        /// Correlation ρ of successive draws, in [0, 1); 0 for independent loss.
        #[serde(default)]
        correlation: f64,
    },
    /// Gilbert–Elliott two-state loss (netem `loss gemodel`).
    GilbertElliott {
        /// Probability of moving Good → Bad after a datagram, in [0, 1].
        p: f64,
        /// Probability of moving Bad → Good after a datagram, in [0, 1]; default
        /// `1 − p` as in netem.
        #[serde(default)]
        r: Option<f64>,
        /// Loss probability in the Bad state (netem's `1-h`), in [0, 1]; default 1.
        #[serde(default = "one")]
        one_minus_h: f64,
        /// Loss probability in the Good state (netem's `1-k`), in [0, 1]; default 0.
        #[serde(default)]
        one_minus_k: f64,
    },
}

fn one() -> f64 {
    1.0
}

impl LossConfig {
    /// Simple Gilbert model: bursts of mean length `mean_burst` datagrams (≥ 1) and a
    /// stationary loss rate `loss_rate` (in [0, 1)), i.e. `r = 1/mean_burst` and
    /// `p = r·rate/(1 − rate)`. Invalid inputs give a config that validation rejects.
    pub fn bursty(loss_rate: f64, mean_burst: f64) -> Self {
        let r = 1.0 / mean_burst;
        LossConfig::GilbertElliott {
            p: r * loss_rate / (1.0 - loss_rate),
            r: Some(r),
            one_minus_h: 1.0,
            one_minus_k: 0.0,
        }
    }

    /// Long-run fraction of datagrams this model loses (0 for `None`; for correlated
    /// Bernoulli the nominal `p`).
    pub fn stationary_loss_rate(&self) -> f64 {
        match *self {
            LossConfig::None => 0.0,
            LossConfig::Bernoulli { p, .. } => p,
            LossConfig::GilbertElliott {
                p,
                r,
                one_minus_h,
                one_minus_k,
            } => {
                let r = r.unwrap_or(1.0 - p);
                if p + r == 0.0 {
                    // The chain never leaves Good.
                    return one_minus_k;
                }
                let bad = p / (p + r);
                (1.0 - bad) * one_minus_k + bad * one_minus_h
            }
        }
    }
}

/// Why the loss model dropped a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LossCause {
    /// Bernoulli loss or Gilbert–Elliott loss in the Good state.
    Random,
    /// Gilbert–Elliott loss in the Bad state.
    Burst,
}

/// Runtime state of a [`LossConfig`].
#[derive(Debug, Clone)]
pub(crate) enum LossModel {
    None,
    Bernoulli {
        p: f64,
        uniform: CorrelatedUniform,
        rng: Rng,
    },
    GilbertElliott {
        p: f64,
        r: f64,
        loss_bad: f64,
        loss_good: f64,
        bad: bool,
        rng: Rng,
    },
}

impl LossModel {
    pub(crate) fn new(config: &LossConfig, mut rng: Rng) -> Self {
        match *config {
            LossConfig::None => LossModel::None,
            LossConfig::Bernoulli { p, correlation } => LossModel::Bernoulli {
                p,
                uniform: CorrelatedUniform::new(correlation, &mut rng),
                rng,
            },
            LossConfig::GilbertElliott {
                p,
                r,
                one_minus_h,
                one_minus_k,
            } => LossModel::GilbertElliott {
                p,
                r: r.unwrap_or(1.0 - p),
                loss_bad: one_minus_h,
                loss_good: one_minus_k,
                bad: false,
                rng,
            },
        }
    }

    /// Decides the fate of one datagram: `Some(cause)` if it is lost.
    pub(crate) fn decide(&mut self) -> Option<LossCause> {
        match self {
            LossModel::None => None,
            LossModel::Bernoulli { p, uniform, rng } => {
                (uniform.next(rng) < *p).then_some(LossCause::Random)
            }
            LossModel::GilbertElliott {
                p,
                r,
                loss_bad,
                loss_good,
                bad,
                rng,
            } => {
                let lost = if *bad {
                    rng.bernoulli(*loss_bad).then_some(LossCause::Burst)
                } else {
                    rng.bernoulli(*loss_good).then_some(LossCause::Random)
                };
                let flip = rng.bernoulli(if *bad { *r } else { *p });
                if flip {
                    *bad = !*bad;
                }
                lost
            }
        }
    }
}

/// A scheduled outage: every datagram sent at a time `t` with `start_s ≤ t < end_s`
/// (seconds since the epoch of the `now` arguments) is lost.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Blackout {
    /// Start of the window (s), finite and ≥ 0.
    pub start_s: f64,
    /// End of the window (s, exclusive), finite and > `start_s`.
    pub end_s: f64,
}

/// Blackout windows sorted and merged, in ns.
#[derive(Debug, Clone, Default)]
pub(crate) struct BlackoutSchedule {
    windows: Vec<(u64, u64)>,
}

impl BlackoutSchedule {
    /// Builds the schedule from validated windows (overlaps are merged).
    pub(crate) fn new(blackouts: &[Blackout]) -> Self {
        let mut windows: Vec<(u64, u64)> = blackouts
            .iter()
            .map(|b| (seconds_to_ns(b.start_s), seconds_to_ns(b.end_s)))
            .filter(|(s, e)| s < e)
            .collect();
        windows.sort_unstable();
        let mut merged: Vec<(u64, u64)> = Vec::with_capacity(windows.len());
        for (s, e) in windows {
            match merged.last_mut() {
                Some(last) if s <= last.1 => last.1 = last.1.max(e),
                _ => merged.push((s, e)),
            }
        }
        BlackoutSchedule { windows: merged }
    }

    /// Whether time `t_ns` falls inside a window.
    pub(crate) fn contains(&self, t_ns: u64) -> bool {
        let i = self.windows.partition_point(|&(s, _)| s <= t_ns);
        i > 0 && t_ns < self.windows[i - 1].1
    }
}

/// Seconds (finite, ≥ 0) to whole nanoseconds, rounded; saturates.
pub(crate) fn seconds_to_ns(s: f64) -> u64 {
    super::delay::ns_f64_to_u64(s * 1e9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blackout_windows_are_half_open_and_merged() {
        let s = BlackoutSchedule::new(&[
            Blackout {
                start_s: 2.0,
                end_s: 3.0,
            },
            Blackout {
                start_s: 1.0,
                end_s: 2.5,
            },
            Blackout {
                start_s: 5.0,
                end_s: 6.0,
            },
        ]);
        assert!(!s.contains(999_999_999));
        assert!(s.contains(1_000_000_000));
        assert!(s.contains(2_999_999_999));
        assert!(!s.contains(3_000_000_000));
        assert!(s.contains(5_500_000_000));
        assert!(!s.contains(6_000_000_000));
    }

    #[test]
    fn bursty_constructor_gives_the_requested_stationary_rate() {
        let c = LossConfig::bursty(0.1, 4.0);
        assert!((c.stationary_loss_rate() - 0.1).abs() < 1e-12);
    }
}
