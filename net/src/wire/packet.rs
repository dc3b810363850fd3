//! The decoded packet: header fields and one payload per kind, in fixed-size arrays.
//!
//! Nothing here allocates: per-DOF values live in `[_; MAX_DOF]` arrays and the
//! header's `dof` says how many entries are in use. Entries at and beyond `dof` are
//! zero after decoding and ignored by encoding.

use super::layout::{self, MAX_DOF};
use crate::fixed::FixedSum;

/// Packet kind, the byte at offset 5. The codes are part of the wire format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Kind {
    /// A sample of pose coordinates (cm for positions, rad for angles), one per DOF.
    SamplePose = 0x01,
    /// A sample of velocities (cm/s, rad/s), one per DOF.
    SampleVelocity = 0x02,
    /// A sample of forces and torques (N, N·m), one per DOF.
    SampleForce = 0x03,
    /// Wave variables u or v, one per DOF, in √W (thesis (1.6)–(1.7), design (4.4)).
    Wave = 0x04,
    /// CSM running sums Σu(k), one fixed-point sum per DOF (thesis figure 1.9, (1.12)).
    CsmSums = 0x05,
    /// Wave integrals U(k) = T Σu and energies E(k) = T Σu², per DOF (thesis (1.11)).
    WaveIntegral = 0x06,
    /// TDPA: a value (velocity or force) per DOF and the sender's port's cumulative
    /// input energy E_in, one scalar (passivity notes §4).
    Tdpa = 0x07,
    /// Keep-alive with no payload; carries flags and the RTT echo.
    Heartbeat = 0x08,
    /// Emergency stop with a reason code.
    EStop = 0x09,
    /// Session opening: scheme, protocol version and parameter hash.
    Hello = 0x0A,
}

impl Kind {
    /// Every kind, in code order.
    pub const ALL: [Kind; 10] = [
        Kind::SamplePose,
        Kind::SampleVelocity,
        Kind::SampleForce,
        Kind::Wave,
        Kind::CsmSums,
        Kind::WaveIntegral,
        Kind::Tdpa,
        Kind::Heartbeat,
        Kind::EStop,
        Kind::Hello,
    ];

    /// The kind with wire code `code`, if any.
    pub const fn from_code(code: u8) -> Option<Kind> {
        Some(match code {
            0x01 => Kind::SamplePose,
            0x02 => Kind::SampleVelocity,
            0x03 => Kind::SampleForce,
            0x04 => Kind::Wave,
            0x05 => Kind::CsmSums,
            0x06 => Kind::WaveIntegral,
            0x07 => Kind::Tdpa,
            0x08 => Kind::Heartbeat,
            0x09 => Kind::EStop,
            0x0A => Kind::Hello,
            _ => return None,
        })
    }

    /// The wire code of this kind.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Payload length in bytes for `dof` degrees of freedom (not range-checked).
    pub const fn payload_len(self, dof: usize) -> usize {
        match self {
            Kind::SamplePose | Kind::SampleVelocity | Kind::SampleForce => 8 * dof,
            Kind::Wave | Kind::CsmSums => 8 * dof,
            Kind::WaveIntegral => 16 * dof,
            Kind::Tdpa => 8 * dof + 8,
            Kind::Heartbeat => 0,
            Kind::EStop => layout::ESTOP_PAYLOAD_LEN,
            Kind::Hello => layout::HELLO_PAYLOAD_LEN,
        }
    }

    /// Whole encoded packet length in bytes (header + payload + CRC) for `dof`
    /// degrees of freedom (not range-checked).
    pub const fn encoded_len(self, dof: usize) -> usize {
        layout::HEADER_LEN + self.payload_len(dof) + layout::CRC_LEN
    }
}

/// What a [`Payload::Sample`] holds; chooses among the three sample kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quantity {
    /// Pose coordinates: cm for positions, rad for angles.
    Pose,
    /// Velocities: cm/s, rad/s.
    Velocity,
    /// Forces and torques: N, N·m.
    Force,
}

/// Operator and safety flags, the byte at offset 6 (bits 0–2; bit 3 is the echo
/// flag, set by the codec from [`Header::echo`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Flags {
    /// Bit 0: the clutch is engaged (the master moves without commanding the slave).
    pub clutch: bool,
    /// Bit 1: the operator's button is pressed.
    pub button: bool,
    /// Bit 2: the sender is in emergency stop (latched; repeated on every packet).
    pub estop: bool,
}

/// Echo of the last packet the sender received from its peer, for RTT without
/// synchronized clocks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Echo {
    /// Sample index of the last packet received from the peer.
    pub index: u64,
    /// How long that packet was held before this one was sent, in µs of the
    /// sender's own clock.
    pub held_us: u32,
}

impl Echo {
    /// Round-trip time in µs of the receiver's clock: `now_us − sent_us − held_us`,
    /// where `sent_us` is the receiver's own send time of packet [`Echo::index`].
    /// `None` if that would be negative (a clock that went backwards, or a wrong
    /// `sent_us`).
    pub fn rtt_us(&self, now_us: u64, sent_us: u64) -> Option<u64> {
        now_us
            .checked_sub(sent_us)?
            .checked_sub(self.held_us as u64)
    }
}

/// Fields common to every packet.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Header {
    /// Operator and safety flags.
    pub flags: Flags,
    /// Number of degrees of freedom, 1..=[`MAX_DOF`]; fixes the payload length.
    pub dof: u8,
    /// Session identifier, chosen at session start; receivers drop other sessions.
    pub session: u64,
    /// Sample index i of this packet (one per control tick at the sender).
    pub index: u64,
    /// Send time in µs of the sender's own clock (any epoch).
    pub sent_us: u64,
    /// Echo of the last packet received from the peer, if any yet.
    pub echo: Option<Echo>,
}

/// Why the sender stopped, carried by [`Payload::EStop`]. Codes not listed are
/// accepted and carried as they are: an e-stop must stop whatever its reason says.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct EStopReason(pub u16);

impl EStopReason {
    /// No reason given.
    pub const UNSPECIFIED: EStopReason = EStopReason(0);
    /// The operator pressed an e-stop button.
    pub const OPERATOR: EStopReason = EStopReason(1);
    /// The sender's watchdog found the link silent too long.
    pub const WATCHDOG: EStopReason = EStopReason(2);
    /// A joint, velocity or torque limit was exceeded.
    pub const LIMIT: EStopReason = EStopReason(3);
    /// The peer's Hello did not match (scheme, protocol, parameters or DOF).
    pub const MISMATCH: EStopReason = EStopReason(4);
    /// A fault of the sender's own hardware or software.
    pub const FAULT: EStopReason = EStopReason(5);
}

/// Session opening message: the two sites refuse to run unless theirs match
/// (see [`super::check_hello`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Hello {
    /// Control scheme identifier (assigned by the scheme registry of the sites).
    pub scheme: u8,
    /// Version of the site-to-site protocol (behaviour of the state machines), as
    /// distinct from the wire layout version in the header; see
    /// [`super::PROTOCOL_VERSION`].
    pub protocol: u16,
    /// Stable hash of the scheme's parameters ([`super::ParamsHasher`]).
    pub params_hash: u64,
}

/// The kind-specific part of a packet. Per-DOF arrays hold `header.dof` entries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Payload {
    /// One value per DOF of the given quantity.
    Sample {
        /// Which quantity (selects the kind code).
        quantity: Quantity,
        /// Values, units of the quantity.
        values: [f64; MAX_DOF],
    },
    /// Wave variables per DOF, √W.
    Wave([f64; MAX_DOF]),
    /// CSM running sums Σu(k) per DOF, fixed point at 2⁻³² (see [`crate::fixed`]).
    CsmSums([FixedSum; MAX_DOF]),
    /// Wave integrals per DOF (thesis (1.11)), fixed point at 2⁻³².
    WaveIntegral {
        /// U(k) = T Σu, √W·s.
        u: [FixedSum; MAX_DOF],
        /// E(k) = T Σu², J. Non-decreasing at an honest sender; a decrease (dE < 0) is
        /// for the receiver's energy filter to refuse, the codec carries it as is.
        e: [FixedSum; MAX_DOF],
    },
    /// TDPA (passivity notes §4): the port's value per DOF and its input energy.
    Tdpa {
        /// Velocity (cm/s, rad/s) from the master or force (N, N·m) from the slave.
        value: [f64; MAX_DOF],
        /// The sender's cumulative input energy E_in of its whole n-DOF port, J: one
        /// scalar, as the power F·v of the port is one inner product over the DOFs.
        energy: f64,
    },
    /// No payload.
    Heartbeat,
    /// Emergency stop.
    EStop(EStopReason),
    /// Session opening.
    Hello(Hello),
}

impl Payload {
    /// The kind this payload is sent as.
    pub const fn kind(&self) -> Kind {
        match self {
            Payload::Sample { quantity, .. } => match quantity {
                Quantity::Pose => Kind::SamplePose,
                Quantity::Velocity => Kind::SampleVelocity,
                Quantity::Force => Kind::SampleForce,
            },
            Payload::Wave(_) => Kind::Wave,
            Payload::CsmSums(_) => Kind::CsmSums,
            Payload::WaveIntegral { .. } => Kind::WaveIntegral,
            Payload::Tdpa { .. } => Kind::Tdpa,
            Payload::Heartbeat => Kind::Heartbeat,
            Payload::EStop(_) => Kind::EStop,
            Payload::Hello(_) => Kind::Hello,
        }
    }
}

/// A whole packet: header and payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Packet {
    /// Common fields.
    pub header: Header,
    /// Kind-specific part.
    pub payload: Payload,
}

impl Packet {
    /// The packet's kind.
    pub const fn kind(&self) -> Kind {
        self.payload.kind()
    }

    /// Encoded length in bytes of this packet (for its `header.dof`; not range-checked).
    pub const fn encoded_len(&self) -> usize {
        self.kind().encoded_len(self.header.dof as usize)
    }
}
