//! The link emulator's settings and their validation.
//!
//! [`LinkConfig`] deserializes (serde, unknown fields rejected) from any format, e.g.
//! JSON:
//!
//! ```json
//! { "delay": { "mean_ms": 100, "jitter_ms": 30, "distribution": "normal",
//!              "order": "fifo" },
//!   "loss": { "model": "gilbert-elliott", "p": 0.025, "r": 0.25 },
//!   "duplicate": { "probability": 0.01 },
//!   "rate": { "bytes_per_s": 125000, "queue_bytes": 32000 },
//!   "blackouts": [ { "start_s": 10, "end_s": 12 } ] }
//! ```
//!
//! Every field has a default (an ideal link), so a config names only what it
//! changes. `delay.order` is `"jitter"` (default: jitter may reorder, as netem's
//! own queue) or `"fifo"` (in-order delivery after the jitter, as netem with a
//! `pfifo` child; see [`super::delay`]). Named profiles are in [`super::profile`]; overrides on top of one are
//! ordinary field updates: `LinkConfig { loss, ..LinkConfig::profile("wifi")? }`.
//! Order of effects on a datagram: size check, blackout, loss (trace or model),
//! rate limiter, duplication, then per copy reorder/delay, delivery order and
//! corruption.

use serde::Deserialize;

use super::EmulatorError;
use super::delay::DelayConfig;
use super::impairment::{Chance, ReorderConfig};
use super::loss::{Blackout, LossConfig};
use super::queue::RateConfig;
use super::trace::TraceConfig;

/// Largest `max_datagram` accepted (bytes): the largest UDP payload.
pub const MAX_DATAGRAM_LIMIT: usize = 65_507;
/// Largest `queue_capacity` accepted (datagrams in flight).
pub const QUEUE_CAPACITY_LIMIT: usize = 1 << 20;
/// Largest in-flight store accepted, `queue_capacity × max_datagram` (bytes):
/// 1 GiB, allocated (lazily touched) per direction when the link is made.
pub const QUEUE_BYTES_LIMIT: usize = 1 << 30;

/// Everything the link does to datagrams. See the module docs for the format.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Propagation delay and jitter.
    pub delay: DelayConfig,
    /// Random loss model.
    pub loss: LossConfig,
    /// Duplication probability (a surviving datagram is delivered twice).
    pub duplicate: Chance,
    /// Corruption probability (one bit of the payload flipped).
    pub corrupt: Chance,
    /// netem-style reordering (some datagrams skip the delay).
    pub reorder: ReorderConfig,
    /// Bottleneck rate and queue; `None` for unlimited.
    pub rate: Option<RateConfig>,
    /// Outage windows.
    pub blackouts: Vec<Blackout>,
    /// Recorded trace; when given it replaces `delay`'s mean/jitter and `loss`.
    pub trace: Option<TraceConfig>,
    /// Largest datagram carried (bytes), 1 ..= 65507; longer ones are dropped as
    /// oversize. Default 1500.
    pub max_datagram: usize,
    /// Datagrams that may be in flight at once, 1 ..= 2²⁰; more are dropped as queue
    /// overflow. Default 4096. Memory is `queue_capacity × max_datagram` bytes.
    pub queue_capacity: usize,
}

impl Default for LinkConfig {
    /// An ideal link: no delay, no loss, 1500-byte datagrams, 4096 in flight.
    fn default() -> Self {
        LinkConfig {
            delay: DelayConfig::default(),
            loss: LossConfig::None,
            duplicate: Chance::default(),
            corrupt: Chance::default(),
            reorder: ReorderConfig::default(),
            rate: None,
            blackouts: Vec::new(),
            trace: None,
            max_datagram: 1500,
            queue_capacity: 4096,
        }
    }
}

fn invalid(
    field: impl Into<String>,
    value: impl std::fmt::Display,
    reason: &'static str,
) -> EmulatorError {
    EmulatorError::InvalidField {
        field: field.into(),
        value: value.to_string(),
        reason,
    }
}

fn probability(field: &str, v: f64) -> Result<(), EmulatorError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, v, "must be a probability in [0, 1]"))
    }
}

fn correlation(field: &str, v: f64) -> Result<(), EmulatorError> {
    if (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, v, "must be a correlation in [0, 1)"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), EmulatorError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "must be finite and ≥ 0"))
    }
}

impl LinkConfig {
    /// Checks every field except the trace's contents; the error names the field
    /// (e.g. `loss.p`, `blackouts[1].end_s`) and its value.
    pub(crate) fn validate_fields(&self) -> Result<(), EmulatorError> {
        non_negative("delay.mean_ms", self.delay.mean_ms)?;
        non_negative("delay.jitter_ms", self.delay.jitter_ms)?;
        // Delays up to about a year keep every ns count far inside u64.
        if self.delay.mean_ms + 4.0 * self.delay.jitter_ms > 3.0e10 {
            return Err(invalid(
                "delay.mean_ms",
                self.delay.mean_ms,
                "mean + 4 jitter must stay below 3e10 ms",
            ));
        }
        correlation("delay.correlation", self.delay.correlation)?;
        match self.loss {
            LossConfig::None => {}
            LossConfig::Bernoulli { p, correlation: c } => {
                probability("loss.p", p)?;
                correlation("loss.correlation", c)?;
            }
            LossConfig::GilbertElliott {
                p,
                r,
                one_minus_h,
                one_minus_k,
            } => {
                probability("loss.p", p)?;
                if let Some(r) = r {
                    probability("loss.r", r)?;
                }
                probability("loss.one_minus_h", one_minus_h)?;
                probability("loss.one_minus_k", one_minus_k)?;
            }
        }
        probability("duplicate.probability", self.duplicate.probability)?;
        correlation("duplicate.correlation", self.duplicate.correlation)?;
        probability("corrupt.probability", self.corrupt.probability)?;
        correlation("corrupt.correlation", self.corrupt.correlation)?;
        probability("reorder.probability", self.reorder.probability)?;
        correlation("reorder.correlation", self.reorder.correlation)?;
        if self.reorder.gap == 0 {
            return Err(invalid("reorder.gap", 0, "must be ≥ 1"));
        }
        if !(1..=MAX_DATAGRAM_LIMIT).contains(&self.max_datagram) {
            return Err(invalid(
                "max_datagram",
                self.max_datagram,
                "must be in 1 ..= 65507 bytes",
            ));
        }
        if !(1..=QUEUE_CAPACITY_LIMIT).contains(&self.queue_capacity) {
            return Err(invalid(
                "queue_capacity",
                self.queue_capacity,
                "must be in 1 ..= 1048576 datagrams",
            ));
        }
        if self.queue_capacity.saturating_mul(self.max_datagram) > QUEUE_BYTES_LIMIT {
            return Err(invalid(
                "queue_capacity × max_datagram",
                format!("{} × {} bytes", self.queue_capacity, self.max_datagram),
                "must be at most 1 GiB (the in-flight store, allocated per direction)",
            ));
        }
        if let Some(rate) = &self.rate {
            if !(rate.bytes_per_s.is_finite() && rate.bytes_per_s > 0.0) {
                return Err(invalid(
                    "rate.bytes_per_s",
                    rate.bytes_per_s,
                    "must be finite and > 0",
                ));
            }
            if rate.queue_bytes < self.max_datagram as u64 {
                return Err(invalid(
                    "rate.queue_bytes",
                    rate.queue_bytes,
                    "must hold at least one max_datagram",
                ));
            }
        }
        for (i, b) in self.blackouts.iter().enumerate() {
            // Up to about 31 years keeps ns inside u64 with room to spare.
            if !(b.start_s.is_finite() && (0.0..1e9).contains(&b.start_s)) {
                return Err(invalid(
                    format!("blackouts[{i}].start_s"),
                    b.start_s,
                    "must be finite, ≥ 0 and < 1e9 s",
                ));
            }
            if !(b.end_s.is_finite() && b.end_s > b.start_s && b.end_s < 1e9) {
                return Err(invalid(
                    format!("blackouts[{i}].end_s"),
                    b.end_s,
                    "must be finite, > start_s and < 1e9 s",
                ));
            }
        }
        Ok(())
    }

    /// Checks the whole configuration, including reading and parsing the trace.
    pub fn validate(&self) -> Result<(), EmulatorError> {
        self.validate_fields()?;
        if let Some(trace) = &self.trace {
            super::trace::load(trace)?;
        }
        Ok(())
    }
}
