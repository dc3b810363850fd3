//! Typed errors of the wire codec and of the Hello compatibility check.

use super::packet::Kind;

/// Why a byte string is not a packet (decode), or a packet cannot be written (encode).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Fewer bytes than the header announces (or than the shortest packet).
    #[error("truncated packet: need {need} bytes, got {got}")]
    Truncated {
        /// Bytes the packet needs.
        need: usize,
        /// Bytes received.
        got: usize,
    },
    /// Longer than any valid packet ([`super::MAX_PACKET_LEN`]).
    #[error("oversized packet: {got} bytes, at most {max}")]
    Oversized {
        /// Bytes received.
        got: usize,
        /// Longest valid packet.
        max: usize,
    },
    /// The first four bytes are not `"TLOP"`; carries them as a little-endian u32.
    #[error("bad magic 0x{0:08x} (expected \"TLOP\")")]
    BadMagic(u32),
    /// A wire layout version this codec does not read.
    #[error("unsupported wire version {0} (this codec reads version {ver})", ver = super::WIRE_VERSION)]
    UnsupportedVersion(u8),
    /// A kind code this version does not define.
    #[error("unknown packet kind 0x{0:02x}")]
    UnknownKind(u8),
    /// DOF count outside 1..=6.
    #[error("DOF count {0} out of range 1..=6")]
    DofOutOfRange(u8),
    /// More bytes than the kind and DOF count allow.
    #[error("bad length for {kind:?}: expected {expected} bytes, got {got}")]
    BadLength {
        /// The packet's kind.
        kind: Kind,
        /// Length the kind and DOF count give.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// The CRC-32C in the packet does not match its contents.
    #[error("bad CRC-32C: packet says 0x{expected:08x}, contents give 0x{computed:08x}")]
    BadCrc {
        /// CRC carried by the packet.
        expected: u32,
        /// CRC computed over the received bytes.
        computed: u32,
    },
    /// Flag bits this version does not define (carries the unknown bits only).
    #[error("unknown flag bits 0b{0:08b}")]
    UnknownFlags(u8),
    /// Echo fields not zero while the echo flag is clear.
    #[error("echo fields set (index {index}, held {held_us} µs) without the echo flag")]
    StrayEcho {
        /// Echoed index found.
        index: u64,
        /// Hold time found, µs.
        held_us: u32,
    },
    /// A NaN or ±∞ in an f64 field.
    #[error("non-finite value in {field} of DOF {dof}")]
    NonFinite {
        /// Which field: "values", "wave", "tdpa value" or "tdpa energy".
        field: &'static str,
        /// Zero-based DOF index (0 for the scalar "tdpa energy").
        dof: u8,
    },
    /// Encode only: the output buffer is shorter than the packet.
    #[error("output buffer too small: need {need} bytes, got {got}")]
    BufferTooSmall {
        /// Bytes the packet needs.
        need: usize,
        /// Bytes in the buffer.
        got: usize,
    },
}

/// Why two sites must refuse to run together (their Hellos disagree).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HelloMismatch {
    /// The peer's packet is not a Hello.
    #[error("expected a Hello, got a {0:?} packet")]
    NotHello(Kind),
    /// Different control schemes.
    #[error("scheme mismatch: ours {ours}, peer's {theirs}")]
    Scheme {
        /// Our scheme id.
        ours: u8,
        /// The peer's scheme id.
        theirs: u8,
    },
    /// Different site-to-site protocol versions.
    #[error("protocol version mismatch: ours {ours}, peer's {theirs}")]
    Protocol {
        /// Our protocol version.
        ours: u16,
        /// The peer's protocol version.
        theirs: u16,
    },
    /// Same scheme, different parameters.
    #[error("scheme parameters differ: our hash 0x{ours:016x}, peer's 0x{theirs:016x}")]
    Parameters {
        /// Our parameter hash.
        ours: u64,
        /// The peer's parameter hash.
        theirs: u64,
    },
    /// Different numbers of degrees of freedom.
    #[error("DOF mismatch: ours {ours}, peer's {theirs}")]
    Dof {
        /// Our DOF count.
        ours: u8,
        /// The peer's DOF count.
        theirs: u8,
    },
}
