//! Communication Signal Management (thesis 1.5.7, figure 1.9; passivity notes §3).
//!
//! One direction of a wave channel that survives variable delay, loss, reordering
//! and duplication without generating energy:
//!
//! ```text
//! u_in ─▶ summer Σu ─▶ packetizer {k, Σu(k)} ─▶ link ─▶ subtractor (1.12, 1.13)
//!      ─▶ interpolator (1.14) ─▶ FIFO ⇄ compressor (1.15) / expander (1.16) ─▶ u_out
//! ```
//!
//! - [`CsmSender`] (summer and packetizer) keeps Σu per DOF as a [`FixedSum`] and
//!   yields [`CsmSums`] every tick: what a CsmSums packet carries.
//! - [`CsmReceiver`] accepts only packets newer than the last accepted one (stale and
//!   duplicate packets are counted and dropped, so no information is delivered
//!   twice), turns each into t̃ samples ũ/t̃ in its FIFO, and on every tick
//!   [`CsmReceiver::pull`]s one output sample. The fill level drives the compressor
//!   (near full) and the expander (near empty), either ON/OFF with hysteresis or
//!   smoothly with membership functions ([`CsmMode`]). An empty buffer outputs 0.
//! - With [`CsmConfig::reservoir`] the compressor and expander preserve the
//!   integral whenever an energy reservoir can pay for it ([`reservoir`]).
//!
//! Every block is passive: the interpolator by Cauchy–Schwarz (ũ²/t̃ ≤ Σu²), the
//! compressor and expander conserve energy (or bank the slack in the reservoir),
//! and a lost stretch is averaged, never repeated. The compressor and expander do
//! not keep the integral; [`CsmReport::drift`] measures what they cost.
//!
//! All state is per DOF, for `N` DOF at once (default 6), with a fixed-capacity
//! ring allocated at construction: nothing allocates per tick.
//!
//! Units: wave samples u in the wave unit (√(N·cm/s) with the project's units); the
//! sample period T in seconds; indices in ticks.
//!
//! [`FixedSum`]: crate::fixed::FixedSum

pub mod buffer;
pub mod compander;
pub mod interpolator;
pub mod mode;
pub mod receiver;
pub mod reservoir;
pub mod sender;
pub mod subtractor;

pub use receiver::{CsmReceiver, CsmReport};
pub use sender::{CsmSender, CsmSums};
pub use subtractor::PacketRejected;

use serde::Deserialize;
use thiserror::Error;

/// Largest FIFO length accepted by [`CsmConfig::validate`] (samples).
pub const MAX_BUFFER_LEN: usize = 1 << 20;
/// Largest compression / expansion factor m accepted by [`CsmConfig::validate`].
pub const MAX_FACTOR: usize = 64;

/// How the compressor and expander are switched by the FIFO fill level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CsmMode {
    /// Discrete ON/OFF with hysteresis: the compressor turns on at `high` and off at
    /// `target`; the expander turns on at `low` and off at `target`.
    #[default]
    OnOff,
    /// Membership functions of the fill level f: μ_expand = 1 at f ≤ `low` falling
    /// linearly to 0 at `target`, μ_compress = 0 at f ≤ `target` rising to 1 at
    /// `high`; each tick the compressor (expander) acts with frequency μ (a credit
    /// accumulator), so the correction grows smoothly with the fill error.
    Smooth,
    /// Plain FIFO: neither compressor nor expander (overflow is still merged
    /// passively). Keeps the integral exactly; useful as a baseline.
    Fifo,
}

/// Configuration of one CSM direction. Fractions are of the FIFO length.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CsmConfig {
    /// Sample period T (s); the added latency is occupancy × T.
    pub sample_period: f64,
    /// FIFO length in samples (≈ jitter span / T). Default 200 (±100 ms at 1 kHz).
    pub buffer_len: usize,
    /// Fill fraction at or below which the buffer is "near empty" (default 0.25).
    pub low: f64,
    /// Fill fraction the compressor and expander steer to (default 0.5).
    pub target: f64,
    /// Fill fraction at or above which the buffer is "near full" (default 0.75).
    pub high: f64,
    /// Compression / expansion factor m of (1.15), (1.16) (default 2).
    pub factor: usize,
    /// Switching of the compressor and expander (default ON/OFF with hysteresis).
    pub mode: CsmMode,
    /// Use the energy reservoir to preserve the integral where energy allows
    /// (passivity notes §3). Default off (the thesis's (1.15), (1.16)).
    pub reservoir: bool,
}

impl Default for CsmConfig {
    fn default() -> Self {
        CsmConfig {
            sample_period: 1e-3,
            buffer_len: 200,
            low: 0.25,
            target: 0.5,
            high: 0.75,
            factor: 2,
            mode: CsmMode::OnOff,
            reservoir: false,
        }
    }
}

/// What is wrong with a [`CsmConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum CsmConfigError {
    /// The sample period is not a finite positive number of seconds.
    #[error("CSM sample_period must be finite and > 0 s, got {0}")]
    SamplePeriod(f64),
    /// The FIFO length is 0 or too large.
    #[error("CSM buffer_len must be in 2..={max} samples, got {got}")]
    BufferLen {
        /// The configured length.
        got: usize,
        /// The largest accepted length.
        max: usize,
    },
    /// The fill thresholds are not ordered 0 ≤ low < target < high ≤ 1.
    #[error(
        "CSM thresholds must satisfy 0 <= low < target < high <= 1, got low={low} target={target} high={high}"
    )]
    Thresholds {
        /// Configured low threshold.
        low: f64,
        /// Configured target fill.
        target: f64,
        /// Configured high threshold.
        high: f64,
    },
    /// The compression / expansion factor is out of range.
    #[error("CSM factor m must be in 2..={max}, got {got}")]
    Factor {
        /// The configured factor.
        got: usize,
        /// The largest accepted factor.
        max: usize,
    },
}

impl CsmConfig {
    /// Checks every field; the receiver is built only from a valid configuration.
    pub fn validate(&self) -> Result<(), CsmConfigError> {
        if !(self.sample_period.is_finite() && self.sample_period > 0.0) {
            return Err(CsmConfigError::SamplePeriod(self.sample_period));
        }
        if !(2..=MAX_BUFFER_LEN).contains(&self.buffer_len) {
            return Err(CsmConfigError::BufferLen {
                got: self.buffer_len,
                max: MAX_BUFFER_LEN,
            });
        }
        let ordered = 0.0 <= self.low
            && self.low < self.target
            && self.target < self.high
            && self.high <= 1.0;
        if !ordered {
            return Err(CsmConfigError::Thresholds {
                low: self.low,
                target: self.target,
                high: self.high,
            });
        }
        if !(2..=MAX_FACTOR).contains(&self.factor) {
            return Err(CsmConfigError::Factor {
                got: self.factor,
                max: MAX_FACTOR,
            });
        }
        Ok(())
    }
}
