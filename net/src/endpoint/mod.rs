//! The two ends of one direction of the link, without I/O: a [`SendEndpoint`]
//! turns each tick's [`Sample`] into the bytes of one datagram, a
//! [`ReceiveEndpoint`] takes datagrams in and gives the far side's scheme one
//! [`Sample`] (or nothing) per tick.
//!
//! Between them goes whatever carries datagrams: the lab's [`crate::emulator`] in
//! virtual time, or a site's Zenoh/UDP transport in real time. Both ends are
//! quinn-proto-style state machines: time is an argument (`now_us`, µs of the
//! caller's own clock), nothing reads a clock or a socket, and after construction
//! nothing allocates (the caller owns the datagram buffers, at most
//! [`wire::MAX_PACKET_LEN`] bytes).
//!
//! # What travels, by [`Transmission`]
//!
//! | transmission    | packet kind ([`wire::Kind`])       | receiving block |
//! |-----------------|------------------------------------|-----------------|
//! | `Plain(p)`      | the kind of `p` ([`PlainPayload`]) | newest packet only: a tick whose datagrams hold a newer index gets that sample, any other tick `None` |
//! | `PlainHold(p)`  | the kind of `p`                    | as `Plain`, but a tick without a newer packet repeats the last one (the negative control of passivity notes §1: it delivers the same energy twice) |
//! | `Csm(cfg)`      | `CsmSums` (Σu per DOF)             | CSM receiver of thesis figure 1.9: subtractor (1.12, 1.13), interpolator (1.14), FIFO, compressor (1.15) and expander (1.16); a sample every tick |
//! | `WaveIntegral(cfg)` | `WaveIntegral` (U and E per DOF) | newest packet and the energy filter of thesis (1.11), passivity notes §2; a sample every tick |
//!
//! Every packet carries all 6 DOF of [`Sample::value`], the sample's flags, the
//! session id, the sample index `tick + 1` (index 0 is never sent, so it can mean
//! "nothing yet" in an echo), the send time and optionally an echo for RTT.
//!
//! # What the receiver refuses, in this order
//!
//! 1. bytes that do not decode ([`wire::decode`]): a bad CRC-32C counts as
//!    [`ReceiveStats::crc_rejected`], any other decode error as
//!    [`ReceiveStats::malformed`] by reason (decode checks length, magic, version,
//!    kind and DOF before the CRC, so a bit flip there reads as malformed);
//! 2. another session's packets ([`ReceiveStats::wrong_session`]);
//! 3. a valid packet of a kind this transmission does not carry
//!    ([`ReceiveStats::unexpected_kind`]; Hello, Heartbeat and E-stop are the
//!    session layer's, which decodes them itself);
//! 4. an index already received ([`ReceiveStats::duplicates`], exact within the
//!    last [`DUPLICATE_WINDOW`] indices), or not newer than the last accepted
//!    ([`ReceiveStats::stale`]): nothing is delivered twice;
//! 5. what the block itself refuses ([`ReceiveStats::refused_by_block`]: a
//!    wave-integral packet whose energy total decreased).
//!
//! Everything else is [`ReceiveStats::accepted`] and fed to the block.

mod receiver;
mod sender;
mod stats;

pub use receiver::{DUPLICATE_WINDOW, ReceiveEndpoint, Received};
pub use sender::SendEndpoint;
pub use stats::{MalformedCounts, ReceiveStats, SendStats};

use crate::csm::{CsmConfig, CsmConfigError};
use crate::wave_integral::{WaveIntegralConfig, WaveIntegralConfigError};
use crate::wire;
use thiserror::Error;

#[cfg(doc)]
use teleop_core::channel::Sample;

/// Number of DOF every endpoint packet carries (all of [`Sample::value`]).
pub const ENDPOINT_DOF: u8 = 6;

/// What a plain stream's packets carry, by scheme and direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlainPayload {
    /// A pose, cm and rad (KFB forward): kind `SamplePose`.
    Pose,
    /// A velocity, cm/s and rad/s (PEB forward): kind `SampleVelocity`.
    Velocity,
    /// A force, N and N·m (KFB, PEB back): kind `SampleForce`.
    Force,
    /// A wave variable, √W-like wave units (wave schemes, thesis (1.6)–(1.7)): kind `Wave`.
    Wave,
    /// A value (velocity or force) and the sender's cumulative port input energy
    /// [`Sample::energy`] in J (TDPA, passivity notes §4): kind `Tdpa`.
    Tdpa,
}

impl PlainPayload {
    /// The wire kind of this payload.
    pub const fn kind(self) -> wire::Kind {
        match self {
            PlainPayload::Pose => wire::Kind::SamplePose,
            PlainPayload::Velocity => wire::Kind::SampleVelocity,
            PlainPayload::Force => wire::Kind::SampleForce,
            PlainPayload::Wave => wire::Kind::Wave,
            PlainPayload::Tdpa => wire::Kind::Tdpa,
        }
    }
}

/// How one direction carries its samples: the payload kind and the receiving block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transmission {
    /// The plain stream, newest packet only.
    Plain(PlainPayload),
    /// The plain stream holding the last sample on ticks without a newer packet
    /// (negative control, passivity notes §1).
    PlainHold(PlainPayload),
    /// Communication Signal Management on waves (thesis figure 1.9); the
    /// configuration's `sample_period` (s) is the tick period.
    Csm(CsmConfig),
    /// Wave integrals with the energy filter (thesis figure 1.8b, (1.11)); the
    /// configuration's `sample_period` (s) is the tick period.
    WaveIntegral(WaveIntegralConfig),
}

impl Transmission {
    /// The wire kind of this transmission's data packets.
    pub const fn kind(&self) -> wire::Kind {
        match self {
            Transmission::Plain(p) | Transmission::PlainHold(p) => p.kind(),
            Transmission::Csm(_) => wire::Kind::CsmSums,
            Transmission::WaveIntegral(_) => wire::Kind::WaveIntegral,
        }
    }
}

/// Configuration of one direction, the same at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndpointConfig {
    /// Session id written by the sender and required by the receiver.
    pub session: u64,
    /// Payload kind and receiving block.
    pub transmission: Transmission,
}

/// Why an endpoint cannot be built from an [`EndpointConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum EndpointConfigError {
    /// The CSM configuration is invalid.
    #[error("CSM endpoint: {0}")]
    Csm(#[from] CsmConfigError),
    /// The wave-integral configuration is invalid.
    #[error("wave-integral endpoint: {0}")]
    WaveIntegral(#[from] WaveIntegralConfigError),
}
