//! Named link profiles: typical paths with documented parameters.
//!
//! | name            | delay (one way)                         | loss                                         | other                                        |
//! |-----------------|-----------------------------------------|----------------------------------------------|----------------------------------------------|
//! | `ideal`         | 0                                       | none                                         | —                                            |
//! | `lan`           | 0.2 ms ± 0.05 ms uniform, FIFO          | none                                         | 125 MB/s (1 Gbit/s), 256 kB queue            |
//! | `wifi`          | 3 ms ± 2 ms Pareto-normal, ρ 0.25, FIFO | Gilbert–Elliott p 0.5 %, r 30 %, 1−k 0.1 %   | 1 % reorder, 2.5 MB/s (20 Mbit/s), 64 kB     |
//! | `transatlantic` | 40 ms ± 2 ms normal, FIFO               | Bernoulli 0.1 %                              | —                                            |
//! | `internet`      | 40 ms ± 10 ms normal, ρ 0.95, FIFO      | Bernoulli 2 %                                | — (`teleop demo`'s default path; the jitter drifts over tens of ms, as queueing delay does) |
//! | `mobile-bad`    | 80 ms ± 40 ms Pareto-normal, ρ 0.25, FIFO | Gilbert–Elliott p 2 %, r 20 %, 1−h 80 %, 1−k 0.5 % | 0.5 % dup, 125 kB/s (1 Mbit/s), 32 kB  |
//! | `satellite`     | 300 ms ± 10 ms normal, FIFO             | Bernoulli 0.5 %                              | 1.25 MB/s (10 Mbit/s), 256 kB queue          |
//! | `lossy-ci`      | 20 ms ± 10 ms normal                    | Gilbert–Elliott p 2.5 %, r 25 % (≈ 9 %, bursts of 4) | 1 % dup, 2 % reorder, 1 % corrupt     |
//!
//! `lossy-ci` is the harsh-but-quick profile for tests and benchmarks: every
//! impairment on (jitter reordering included), no rate limit so it runs at full
//! speed in virtual time.
//!
//! The profiles of real paths deliver in FIFO order (see [`super::delay`]): their
//! jitter comes from queueing (router queues, Wi-Fi contention and retransmission,
//! cellular scheduling and HARQ) and the MAC or radio link layer hands packets on in
//! order, so only the explicit `reorder` of `wifi` reorders. The delays in the
//! table are the drawn ones; the FIFO raises them (most at high packet rates).
//!
//! In a config file, [`LinkSpec`] names a profile and overrides whole sections of
//! it, e.g. `{ "profile": "wifi", "loss": { "model": "bernoulli", "p": 0.05 } }`.

use std::str::FromStr;

use serde::Deserialize;

use super::EmulatorError;
use super::config::LinkConfig;
use super::delay::{DelayConfig, DelayDistribution, DeliveryOrder};
use super::impairment::{Chance, ReorderConfig};
use super::loss::{Blackout, LossConfig};
use super::queue::RateConfig;
use super::trace::TraceConfig;

/// Names accepted by [`LinkConfig::profile`].
pub const PROFILE_NAMES: [&str; 8] = [
    "ideal",
    "lan",
    "wifi",
    "transatlantic",
    "internet",
    "mobile-bad",
    "satellite",
    "lossy-ci",
];

fn delay(
    mean_ms: f64,
    jitter_ms: f64,
    correlation: f64,
    distribution: DelayDistribution,
    order: DeliveryOrder,
) -> DelayConfig {
    DelayConfig {
        mean_ms,
        jitter_ms,
        correlation,
        distribution,
        order,
    }
}

fn chance(probability: f64) -> Chance {
    Chance {
        probability,
        correlation: 0.0,
    }
}

impl LinkConfig {
    /// The named profile (see the module table); unknown names give
    /// [`EmulatorError::UnknownProfile`] listing the known ones.
    pub fn profile(name: &str) -> Result<LinkConfig, EmulatorError> {
        use DelayDistribution::*;
        use DeliveryOrder::*;
        let base = LinkConfig::default();
        Ok(match name {
            "ideal" => base,
            "lan" => LinkConfig {
                delay: delay(0.2, 0.05, 0.0, Uniform, Fifo),
                rate: Some(RateConfig {
                    bytes_per_s: 125e6,
                    queue_bytes: 256_000,
                }),
                ..base
            },
            "wifi" => LinkConfig {
                delay: delay(3.0, 2.0, 0.25, ParetoNormal, Fifo),
                loss: LossConfig::GilbertElliott {
                    p: 0.005,
                    r: Some(0.3),
                    one_minus_h: 1.0,
                    one_minus_k: 0.001,
                },
                reorder: ReorderConfig {
                    probability: 0.01,
                    correlation: 0.0,
                    gap: 1,
                },
                rate: Some(RateConfig {
                    bytes_per_s: 2.5e6,
                    queue_bytes: 64_000,
                }),
                ..base
            },
            "transatlantic" => LinkConfig {
                delay: delay(40.0, 2.0, 0.0, Normal, Fifo),
                loss: LossConfig::Bernoulli {
                    p: 0.001,
                    correlation: 0.0,
                },
                ..base
            },
            "internet" => LinkConfig {
                delay: delay(40.0, 10.0, 0.95, Normal, Fifo),
                loss: LossConfig::Bernoulli {
                    p: 0.02,
                    correlation: 0.0,
                },
                ..base
            },
            "mobile-bad" => LinkConfig {
                delay: delay(80.0, 40.0, 0.25, ParetoNormal, Fifo),
                loss: LossConfig::GilbertElliott {
                    p: 0.02,
                    r: Some(0.2),
                    one_minus_h: 0.8,
                    one_minus_k: 0.005,
                },
                duplicate: chance(0.005),
                rate: Some(RateConfig {
                    bytes_per_s: 125e3,
                    queue_bytes: 32_000,
                }),
                ..base
            },
            "satellite" => LinkConfig {
                delay: delay(300.0, 10.0, 0.0, Normal, Fifo),
                loss: LossConfig::Bernoulli {
                    p: 0.005,
                    correlation: 0.0,
                },
                rate: Some(RateConfig {
                    bytes_per_s: 1.25e6,
                    queue_bytes: 256_000,
                }),
                ..base
            },
            "lossy-ci" => LinkConfig {
                delay: delay(20.0, 10.0, 0.0, Normal, Jitter),
                loss: LossConfig::GilbertElliott {
                    p: 0.025,
                    r: Some(0.25),
                    one_minus_h: 1.0,
                    one_minus_k: 0.0,
                },
                duplicate: chance(0.01),
                corrupt: chance(0.01),
                reorder: ReorderConfig {
                    probability: 0.02,
                    correlation: 0.0,
                    gap: 1,
                },
                ..base
            },
            _ => {
                return Err(EmulatorError::UnknownProfile {
                    name: name.to_string(),
                    known: PROFILE_NAMES.join(", "),
                });
            }
        })
    }
}

impl FromStr for LinkConfig {
    type Err = EmulatorError;

    /// A profile by name, as [`LinkConfig::profile`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LinkConfig::profile(s.trim())
    }
}

/// A profile plus overrides, as written in a config file. Each section given
/// replaces the profile's section whole (a `delay` section sets all of `delay`,
/// with that section's defaults for fields it omits); sections not given keep the
/// profile's values. Without `profile` the base is the ideal link.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSpec {
    /// Name of the base profile (see the module table); `None` for `ideal`.
    pub profile: Option<String>,
    /// Replaces the delay section.
    pub delay: Option<DelayConfig>,
    /// Replaces the loss model.
    pub loss: Option<LossConfig>,
    /// Replaces the duplication probability.
    pub duplicate: Option<Chance>,
    /// Replaces the corruption probability.
    pub corrupt: Option<Chance>,
    /// Replaces the reorder settings.
    pub reorder: Option<ReorderConfig>,
    /// Replaces the rate limit (there is no way to remove a profile's rate here:
    /// use the `ideal` base and give the sections wanted).
    pub rate: Option<RateConfig>,
    /// Replaces the blackout list.
    pub blackouts: Option<Vec<Blackout>>,
    /// Sets a trace.
    pub trace: Option<TraceConfig>,
    /// Replaces `max_datagram` (bytes).
    pub max_datagram: Option<usize>,
    /// Replaces `queue_capacity` (datagrams).
    pub queue_capacity: Option<usize>,
}

impl LinkSpec {
    /// The profile with the overrides applied, validated (trace included).
    pub fn resolve(&self) -> Result<LinkConfig, EmulatorError> {
        let mut c = LinkConfig::profile(self.profile.as_deref().unwrap_or("ideal"))?;
        let s = self.clone();
        if let Some(v) = s.delay {
            c.delay = v;
        }
        if let Some(v) = s.loss {
            c.loss = v;
        }
        if let Some(v) = s.duplicate {
            c.duplicate = v;
        }
        if let Some(v) = s.corrupt {
            c.corrupt = v;
        }
        if let Some(v) = s.reorder {
            c.reorder = v;
        }
        if let Some(v) = s.rate {
            c.rate = Some(v);
        }
        if let Some(v) = s.blackouts {
            c.blackouts = v;
        }
        if let Some(v) = s.trace {
            c.trace = Some(v);
        }
        if let Some(v) = s.max_datagram {
            c.max_datagram = v;
        }
        if let Some(v) = s.queue_capacity {
            c.queue_capacity = v;
        }
        c.validate()?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    /// `teleop netem --list-profiles` prints them so, for `--link FILE`.
    fn every_profile_written_as_toml_reads_back_as_the_same_link() {
        for name in PROFILE_NAMES {
            let p = LinkConfig::profile(name).unwrap();
            let text = toml::to_string(&p).unwrap();
            let back: LinkConfig =
                toml::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
            assert_eq!(back, p, "{name}:\n{text}");
        }
    }

    #[test]
    fn every_named_profile_is_valid_and_unknown_names_list_the_known_ones() {
        for name in PROFILE_NAMES {
            let c: LinkConfig = name.parse().unwrap();
            c.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        let e = LinkConfig::profile("dialup").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("dialup") && msg.contains("mobile-bad") && msg.contains("lossy-ci"),
            "{msg}"
        );
    }
}
