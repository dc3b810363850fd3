//! A deterministic, sans-IO link emulator (our netem: the kernel has none).
//!
//! [`LinkEmulator`] is a one-way datagram link. The caller hands it datagrams with
//! [`LinkEmulator::send`] and takes them out with [`LinkEmulator::poll`], passing
//! the current time each time — virtual time in the lab, a real clock's time since
//! an epoch in `teleop netem`. [`LinkEmulator::next_event`] says when to poll next.
//! Nothing reads a clock, a socket or a global; every random decision comes from
//! the seed, in separate sub-streams per impairment (so enabling duplication does
//! not change which datagrams are lost). The same config, seed and sequence of
//! calls give the same deliveries, bit for bit.
//!
//! Models (each documented in its module):
//! - [`delay`]: netem's constant/uniform/normal/Pareto/Pareto-normal delay with
//!   correlation, in jitter-reordering or FIFO order;
//! - [`loss`]: Bernoulli and Gilbert–Elliott loss, scheduled blackouts;
//! - [`impairment`]: duplication, corruption (bit flips), netem `reorder`;
//! - [`queue`]: rate limit with a bounded byte queue, the in-flight queue;
//! - [`trace`]: replay of a recorded delay/loss trace from CSV;
//! - [`profile`]: named profiles (`lan`, `wifi`, `transatlantic`, …);
//! - [`stats`]: counters and the delay histogram.
//!
//! Memory: all storage (`queue_capacity` slots of `max_datagram` bytes, the heap,
//! the histogram, the trace) is allocated in [`LinkEmulator::new`]; `send` and
//! `poll` never allocate.
//!
//! Not modelled: per-flow or per-size behaviour, bit-error rates proportional to
//! length (corruption flips exactly one bit), netem's 4-state loss model, slotting.

pub mod config;
pub mod delay;
pub mod impairment;
pub mod loss;
pub mod profile;
pub mod queue;
pub mod stats;
pub mod trace;

use std::time::Duration;

use teleop_core::rng::Rng;
use thiserror::Error;

pub use config::LinkConfig;
pub use delay::{DelayConfig, DelayDistribution, DeliveryOrder};
pub use impairment::{Chance, ReorderConfig};
pub use loss::{Blackout, LossConfig};
pub use profile::{LinkSpec, PROFILE_NAMES};
pub use queue::RateConfig;
pub use stats::{DelayHistogram, LinkStats, LossCounts};
pub use trace::{Trace, TraceConfig, TraceEnd, TraceError};

use delay::DelaySampler;
use impairment::{ChanceSampler, ReorderSampler};
use loss::{BlackoutSchedule, LossCause, LossModel};
use queue::{RateLimiter, SlotMeta, TimedQueue};

/// Why a link configuration was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EmulatorError {
    /// A field is out of range.
    #[error("invalid link config: {field} = {value}: {reason}")]
    InvalidField {
        /// Path of the field, e.g. `loss.p` or `blackouts[2].end_s`.
        field: String,
        /// The value given.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// No profile has this name.
    #[error("unknown link profile `{name}` (known: {known})")]
    UnknownProfile {
        /// The name asked for.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// The trace file could not be read.
    #[error("cannot read trace file {path}: {message}")]
    TraceIo {
        /// The path given.
        path: String,
        /// The system's reason.
        message: String,
    },
    /// The trace is malformed.
    #[error("trace {source_name}: {error}")]
    Trace {
        /// File path or `inline csv`.
        source_name: String,
        /// Where and what.
        error: TraceError,
    },
}

/// Sub-stream ids for [`Rng::fork`], one per source of randomness.
mod stream {
    pub const DELAY: u64 = 1;
    pub const LOSS: u64 = 2;
    pub const DUPLICATE: u64 = 3;
    pub const CORRUPT: u64 = 4;
    pub const REORDER: u64 = 5;
    pub const TRACE: u64 = 6;
}

/// One datagram [`LinkEmulator::poll_delivery`] took out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delivery {
    /// Bytes copied out.
    pub len: usize,
    /// A bit of it was flipped (the corruption impairment).
    pub corrupted: bool,
}

/// A seeded one-way datagram link with delay, loss, duplication, reordering,
/// corruption, rate limit, blackouts and trace replay. See the module docs.
#[derive(Debug, Clone)]
pub struct LinkEmulator {
    config: LinkConfig,
    delay: DelaySampler,
    loss: LossModel,
    trace: Option<std::sync::Arc<Trace>>,
    trace_rng: Rng,
    blackouts: BlackoutSchedule,
    duplicate: ChanceSampler,
    corrupt: ChanceSampler,
    reorder: ReorderSampler,
    rate: Option<RateLimiter>,
    /// Latest delivery time handed to a FIFO-ordered copy (ns).
    last_due_ns: u64,
    queue: TimedQueue,
    next_seq: u64,
    /// Highest sequence number delivered so far.
    max_delivered_seq: Option<u64>,
    stats: LinkStats,
}

/// A `Duration` since the epoch as whole ns (saturating after 584 years).
fn to_ns(t: Duration) -> u64 {
    u64::try_from(t.as_nanos()).unwrap_or(u64::MAX)
}

impl LinkEmulator {
    /// A link with the given settings and seed. The config is validated (and its
    /// trace read and parsed) here; all memory is allocated here.
    pub fn new(config: LinkConfig, seed: u64) -> Result<Self, EmulatorError> {
        config.validate_fields()?;
        let trace = config.trace.as_ref().map(trace::load).transpose()?;
        Ok(Self::build(config, seed, trace.map(std::sync::Arc::new)))
    }

    /// A fresh link with the same settings and another seed, as
    /// [`LinkEmulator::new`] would make it, but with the trace this one read
    /// (shared, not read again: the file may have changed or gone since).
    pub fn with_seed(&self, seed: u64) -> LinkEmulator {
        Self::build(self.config.clone(), seed, self.trace.clone())
    }

    fn build(config: LinkConfig, seed: u64, trace: Option<std::sync::Arc<Trace>>) -> Self {
        LinkEmulator {
            delay: DelaySampler::new(&config.delay, Rng::fork(seed, stream::DELAY)),
            loss: LossModel::new(&config.loss, Rng::fork(seed, stream::LOSS)),
            trace,
            trace_rng: Rng::fork(seed, stream::TRACE),
            blackouts: BlackoutSchedule::new(&config.blackouts),
            duplicate: ChanceSampler::new(&config.duplicate, Rng::fork(seed, stream::DUPLICATE)),
            corrupt: ChanceSampler::new(&config.corrupt, Rng::fork(seed, stream::CORRUPT)),
            reorder: ReorderSampler::new(&config.reorder, Rng::fork(seed, stream::REORDER)),
            rate: config.rate.as_ref().map(RateLimiter::new),
            last_due_ns: 0,
            queue: TimedQueue::new(config.queue_capacity, config.max_datagram),
            next_seq: 0,
            max_delivered_seq: None,
            stats: LinkStats::new(),
            config,
        }
    }

    /// Hands one datagram to the link at time `now` (since the epoch that
    /// blackouts and time-indexed traces refer to). It is dropped (and counted) or
    /// scheduled, possibly twice; never allocates.
    pub fn send(&mut self, now: Duration, bytes: &[u8]) {
        let now_ns = to_ns(now);
        let seq = self.next_seq;
        self.next_seq += 1;
        self.stats.sent += 1;
        if bytes.len() > self.config.max_datagram {
            self.stats.lost.oversize += 1;
            return;
        }
        if self.blackouts.contains(now_ns) {
            self.stats.lost.blackout += 1;
            return;
        }
        let trace_delay_ns = match &self.trace {
            Some(trace) => {
                let (delay_ns, loss) = trace.lookup(seq, now_ns);
                if loss > 0.0 && self.trace_rng.bernoulli(loss) {
                    self.stats.lost.trace += 1;
                    return;
                }
                Some(delay_ns)
            }
            None => {
                match self.loss.decide() {
                    Some(LossCause::Random) => {
                        self.stats.lost.random += 1;
                        return;
                    }
                    Some(LossCause::Burst) => {
                        self.stats.lost.burst += 1;
                        return;
                    }
                    None => {}
                }
                None
            }
        };
        let departure_ns = match &mut self.rate {
            Some(rate) => match rate.admit(now_ns, bytes.len()) {
                Some(t) => t,
                None => {
                    self.stats.lost.queue_overflow += 1;
                    return;
                }
            },
            None => now_ns,
        };
        let copies = if self.duplicate.hit() {
            self.stats.duplicated += 1;
            2
        } else {
            1
        };
        for _ in 0..copies {
            let immediate = self.reorder.immediate();
            let mut due_ns = if immediate {
                departure_ns
            } else {
                let delay_ns = trace_delay_ns.unwrap_or_else(|| self.delay.sample_ns());
                departure_ns.saturating_add(delay_ns)
            };
            if !immediate && self.config.delay.order == DeliveryOrder::Fifo {
                due_ns = due_ns.max(self.last_due_ns);
                self.last_due_ns = due_ns;
            }
            let corrupt = self.corrupt.hit() && !bytes.is_empty();
            let bit = if corrupt {
                self.corrupt.below(bytes.len() as u64 * 8)
            } else {
                0
            };
            let meta = SlotMeta {
                len: bytes.len(),
                seq,
                delay_ns: due_ns - now_ns,
                corrupted: corrupt,
            };
            match self.queue.push(due_ns, meta, bytes) {
                Some(payload) => {
                    if corrupt {
                        payload[(bit / 8) as usize] ^= 1 << (bit % 8);
                        self.stats.corrupted += 1;
                    }
                }
                None => self.stats.lost.queue_overflow += 1,
            }
        }
    }

    /// Takes out the next datagram due at or before `now`, if any, copying it into
    /// `out` and returning its length in bytes. Datagrams come out in delivery-time
    /// order (ties in send order). A buffer shorter than the datagram receives its
    /// first `out.len()` bytes, the returned length is the number copied and the
    /// delivery is counted as truncated; use a buffer of `max_datagram` bytes.
    pub fn poll(&mut self, now: Duration, out: &mut [u8]) -> Option<usize> {
        self.poll_delivery(now, out).map(|d| d.len)
    }

    /// [`poll`](Self::poll), saying also whether the datagram had a bit flipped
    /// (a relay between real hosts drops those, as the receiver's UDP checksum
    /// would).
    pub fn poll_delivery(&mut self, now: Duration, out: &mut [u8]) -> Option<Delivery> {
        let meta = self.queue.pop_due(to_ns(now), out)?;
        self.stats.delivered += 1;
        self.stats.delay.record(meta.delay_ns);
        match self.max_delivered_seq {
            Some(max) if meta.seq < max => self.stats.reordered += 1,
            _ => self.max_delivered_seq = Some(meta.seq),
        }
        if out.len() < meta.len {
            self.stats.truncated += 1;
        }
        Some(Delivery {
            len: meta.len.min(out.len()),
            corrupted: meta.corrupted,
        })
    }

    /// When, at or after `now`, the next datagram becomes due (time since the
    /// epoch): `now` itself if one is already due, `None` when nothing is in flight.
    /// `poll` at or after this time returns it; a driver sleeps until then.
    pub fn next_event(&self, now: Duration) -> Option<Duration> {
        self.queue
            .next_due()
            .map(|due| Duration::from_nanos(due).max(now))
    }

    /// The scheduled delivery time of the next datagram in flight, even when it is
    /// already past (what [`LinkEmulator::next_event`] clamps to `now`): for
    /// measuring how late a real-time delivery is.
    pub fn next_due(&self) -> Option<Duration> {
        self.queue.next_due().map(Duration::from_nanos)
    }

    /// Counters and delay histogram so far.
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Datagrams in flight (scheduled, not yet polled).
    pub fn in_flight(&self) -> usize {
        self.queue.len()
    }

    /// The settings this link was built with.
    pub fn config(&self) -> &LinkConfig {
        &self.config
    }
}
