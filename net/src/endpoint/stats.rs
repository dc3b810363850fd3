//! Counters of the two endpoints: what the sender built, and what the receiver did
//! with every datagram it was handed.

use crate::wire::WireError;

/// Datagrams that did not decode for a reason other than the CRC, by reason (the
/// [`WireError`] variants, in the order [`crate::wire::decode`] checks them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MalformedCounts {
    /// Shorter than the shortest packet or than its kind and DOF count need.
    pub truncated: u64,
    /// Longer than [`crate::wire::MAX_PACKET_LEN`].
    pub oversized: u64,
    /// Not starting with `"TLOP"`.
    pub bad_magic: u64,
    /// A wire layout version this codec does not read.
    pub unsupported_version: u64,
    /// A kind code the wire format does not define.
    pub unknown_kind: u64,
    /// DOF count outside 1..=6.
    pub dof_out_of_range: u64,
    /// Longer than its kind and DOF count allow.
    pub bad_length: u64,
    /// Undefined flag bits set (checked after the CRC).
    pub unknown_flags: u64,
    /// Echo fields set without the echo flag (checked after the CRC).
    pub stray_echo: u64,
    /// NaN or ±∞ in a value (checked after the CRC).
    pub non_finite: u64,
}

impl MalformedCounts {
    /// All malformed datagrams.
    pub fn total(&self) -> u64 {
        self.truncated
            + self.oversized
            + self.bad_magic
            + self.unsupported_version
            + self.unknown_kind
            + self.dof_out_of_range
            + self.bad_length
            + self.unknown_flags
            + self.stray_echo
            + self.non_finite
    }

    /// Adds another set of counts (e.g. the other direction's).
    pub fn add(&mut self, o: &MalformedCounts) {
        self.truncated += o.truncated;
        self.oversized += o.oversized;
        self.bad_magic += o.bad_magic;
        self.unsupported_version += o.unsupported_version;
        self.unknown_kind += o.unknown_kind;
        self.dof_out_of_range += o.dof_out_of_range;
        self.bad_length += o.bad_length;
        self.unknown_flags += o.unknown_flags;
        self.stray_echo += o.stray_echo;
        self.non_finite += o.non_finite;
    }

    /// Counts one decode error other than `BadCrc` (and `BufferTooSmall`, which
    /// decoding never returns; it is counted as truncated).
    pub(crate) fn count(&mut self, e: &WireError) {
        let c = match e {
            WireError::Truncated { .. } | WireError::BufferTooSmall { .. } => &mut self.truncated,
            WireError::Oversized { .. } => &mut self.oversized,
            WireError::BadMagic(_) => &mut self.bad_magic,
            WireError::UnsupportedVersion(_) => &mut self.unsupported_version,
            WireError::UnknownKind(_) => &mut self.unknown_kind,
            WireError::DofOutOfRange(_) => &mut self.dof_out_of_range,
            WireError::BadLength { .. } => &mut self.bad_length,
            WireError::UnknownFlags(_) => &mut self.unknown_flags,
            WireError::StrayEcho { .. } => &mut self.stray_echo,
            WireError::NonFinite { .. } => &mut self.non_finite,
            // Counted by the caller as crc_rejected; never reaches here.
            WireError::BadCrc { .. } => return,
        };
        *c += 1;
    }
}

/// What a [`super::ReceiveEndpoint`] did with the datagrams it was handed. Every
/// datagram is counted exactly once: `datagrams = accepted + crc_rejected +
/// malformed.total() + wrong_session + unexpected_kind + duplicates + stale +
/// refused_by_block` ([`ReceiveStats::is_consistent`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReceiveStats {
    /// Datagrams handed in.
    pub datagrams: u64,
    /// Packets fed to the block and taken by it.
    pub accepted: u64,
    /// Datagrams whose CRC-32C did not match (corruption past the structural fields).
    pub crc_rejected: u64,
    /// Datagrams that failed another decode check, by reason.
    pub malformed: MalformedCounts,
    /// Valid packets of another session.
    pub wrong_session: u64,
    /// Valid packets of this session of a kind this transmission does not carry.
    pub unexpected_kind: u64,
    /// Packets whose index was already received (within the duplicate window).
    pub duplicates: u64,
    /// Packets first received after a newer one was accepted (late, reordered or
    /// older than the duplicate window): their information was already delivered.
    pub stale: u64,
    /// Packets the block refused (a wave-integral energy total that decreased).
    pub refused_by_block: u64,
}

impl ReceiveStats {
    /// Datagrams refused for any reason.
    pub fn refused(&self) -> u64 {
        self.crc_rejected
            + self.malformed.total()
            + self.wrong_session
            + self.unexpected_kind
            + self.duplicates
            + self.stale
            + self.refused_by_block
    }

    /// Whether every datagram is counted exactly once
    /// (`datagrams = accepted + refused()`).
    pub fn is_consistent(&self) -> bool {
        self.datagrams == self.accepted + self.refused()
    }

    /// Adds another set of counts (e.g. the other direction's).
    pub fn add(&mut self, o: &ReceiveStats) {
        self.datagrams += o.datagrams;
        self.accepted += o.accepted;
        self.crc_rejected += o.crc_rejected;
        self.malformed.add(&o.malformed);
        self.wrong_session += o.wrong_session;
        self.unexpected_kind += o.unexpected_kind;
        self.duplicates += o.duplicates;
        self.stale += o.stale;
        self.refused_by_block += o.refused_by_block;
    }
}

/// What a [`super::SendEndpoint`] has built.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SendStats {
    /// Packets written.
    pub packets: u64,
    /// Samples with a NaN/∞ (value or energy), sent with 0 in its place.
    pub sanitized: u64,
    /// Calls that wrote nothing (the caller's buffer was too small).
    pub failed: u64,
}
