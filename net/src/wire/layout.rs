//! Byte offsets, sizes and codes of the layout (the table in the [`super`] docs).
//!
//! Everything is little-endian. Offsets of the payload are relative to
//! [`PAYLOAD`]; the CRC follows the payload directly.

use super::packet::Kind;

/// Magic bytes at offset 0: ASCII `"TLOP"`.
pub const MAGIC: [u8; 4] = *b"TLOP";
/// Wire layout version this codec reads and writes (offset 4).
/// Version 2 changed the Tdpa payload from n value + n energy words to n value
/// words + one port energy; version 1 packets are refused as `UnsupportedVersion`.
pub const WIRE_VERSION: u8 = 2;
/// Largest number of degrees of freedom a packet carries.
pub const MAX_DOF: usize = 6;

/// Offset of the magic (4 bytes).
pub const OFF_MAGIC: usize = 0;
/// Offset of the version byte.
pub const OFF_VERSION: usize = 4;
/// Offset of the kind byte.
pub const OFF_KIND: usize = 5;
/// Offset of the flags byte.
pub const OFF_FLAGS: usize = 6;
/// Offset of the DOF count byte.
pub const OFF_DOF: usize = 7;
/// Offset of the session id (u64).
pub const OFF_SESSION: usize = 8;
/// Offset of the sample index (u64).
pub const OFF_INDEX: usize = 16;
/// Offset of the sender timestamp (u64, µs).
pub const OFF_SENT_US: usize = 24;
/// Offset of the echoed index (u64).
pub const OFF_ECHO_INDEX: usize = 32;
/// Offset of the echo hold time (u32, µs).
pub const OFF_ECHO_HELD_US: usize = 40;
/// Offset of the payload; also the header length.
pub const PAYLOAD: usize = 44;

/// Header length in bytes.
pub const HEADER_LEN: usize = PAYLOAD;
/// CRC length in bytes.
pub const CRC_LEN: usize = 4;
/// E-stop payload: reason code (u16).
pub const ESTOP_PAYLOAD_LEN: usize = 2;
/// Hello payload: scheme (u8), protocol (u16), parameter hash (u64).
pub const HELLO_PAYLOAD_LEN: usize = 11;

/// Flag bit 0: clutch engaged.
pub const FLAG_CLUTCH: u8 = 1 << 0;
/// Flag bit 1: operator button pressed.
pub const FLAG_BUTTON: u8 = 1 << 1;
/// Flag bit 2: sender in emergency stop.
pub const FLAG_ESTOP: u8 = 1 << 2;
/// Flag bit 3: the echo fields are valid.
pub const FLAG_ECHO: u8 = 1 << 3;
/// All flag bits this version defines; any other bit set is an error.
pub const FLAGS_KNOWN: u8 = FLAG_CLUTCH | FLAG_BUTTON | FLAG_ESTOP | FLAG_ECHO;

/// Shortest valid packet: a header and a CRC (a heartbeat).
pub const MIN_PACKET_LEN: usize = HEADER_LEN + CRC_LEN;
/// Longest valid packet (a 6-DOF `WaveIntegral`): 144 bytes. Receive
/// buffers of this size hold any packet; anything longer is `Oversized`.
pub const MAX_PACKET_LEN: usize = max_len();

/// Encoded length in bytes of a packet of `kind` with `dof` degrees of freedom.
pub const fn encoded_len(kind: Kind, dof: usize) -> usize {
    kind.encoded_len(dof)
}

const fn max_len() -> usize {
    let mut max = 0;
    let mut i = 0;
    while i < Kind::ALL.len() {
        let n = Kind::ALL[i].encoded_len(MAX_DOF);
        if n > max {
            max = n;
        }
        i += 1;
    }
    max
}

const _: () = assert!(MAX_PACKET_LEN == 144);
const _: () = assert!(OFF_ECHO_HELD_US + 4 == PAYLOAD);
