//! Wire format: one UDP datagram per packet, a fixed little-endian layout.
//!
//! Every control tick each site sends one packet: a 44-byte header, a payload
//! whose length follows from the kind and the DOF count, and a CRC-32C. The layout
//! is specified here byte by byte so that another implementation (a C++ device
//! driver, a Wireshark dissector) can follow it without reading this code.
//!
//! # Header (all packets)
//!
//! | offset | size | field        | meaning |
//! |-------:|-----:|--------------|---------|
//! | 0      | 4    | magic        | ASCII `"TLOP"` (`54 4C 4F 50`) |
//! | 4      | 1    | version      | wire layout version, [`WIRE_VERSION`] = 2 |
//! | 5      | 1    | kind         | payload kind, table below |
//! | 6      | 1    | flags        | bit 0 clutch engaged, bit 1 button pressed, bit 2 e-stop (latched), bit 3 echo valid; bits 4–7 must be 0 |
//! | 7      | 1    | dof          | number of degrees of freedom n, 1..=6 |
//! | 8      | 8    | session      | u64 session id, chosen at session start |
//! | 16     | 8    | index        | u64 sample index i of this packet (one per sender tick) |
//! | 24     | 8    | sent_us      | u64 send time, µs of the sender's own clock (any epoch) |
//! | 32     | 8    | echo_index   | u64 index of the last packet received from the peer (0 unless bit 3) |
//! | 40     | 4    | echo_held_us | u32 µs that packet was held before this one was sent (0 unless bit 3) |
//! | 44     | P    | payload      | kind-specific, below |
//! | 44+P   | 4    | crc          | u32 CRC-32C ([`crc32c`]) of bytes 0 .. 44+P |
//!
//! RTT without synchronized clocks: site A keeps the `sent_us` of its own packets;
//! when B's packet echoes A's index j, held h, A measures
//! RTT = now_A − sent_us_A(j) − h ([`Echo::rtt_us`]).
//!
//! # Payloads (n = dof; arrays are n consecutive little-endian values, DOF 0 first)
//!
//! | kind | name            | P (bytes) | payload |
//! |-----:|-----------------|----------:|---------|
//! | 0x01 | SamplePose      | 8n  | n × f64 pose coordinates (cm, rad) |
//! | 0x02 | SampleVelocity  | 8n  | n × f64 velocities (cm/s, rad/s) |
//! | 0x03 | SampleForce     | 8n  | n × f64 forces/torques (N, N·m) |
//! | 0x04 | Wave            | 8n  | n × f64 wave variables u or v (√W), thesis (1.6)–(1.7) |
//! | 0x05 | CsmSums         | 8n  | n × i64 CSM running sums Σu(k), fixed point 2⁻³² (thesis fig. 1.9, (1.12)) |
//! | 0x06 | WaveIntegral    | 16n | n × i64 U(k), then n × i64 E(k), fixed point 2⁻³² (thesis (1.11)) |
//! | 0x07 | Tdpa            | 8n + 8 | n × f64 value (velocity or force), then one f64 cumulative input energy E_in of the sender's port (J), passivity notes §4 |
//! | 0x08 | Heartbeat       | 0   | none |
//! | 0x09 | EStop           | 2   | u16 reason code ([`EStopReason`]; unknown codes are carried, not refused) |
//! | 0x0A | Hello           | 11  | u8 scheme id, u16 protocol version ([`PROTOCOL_VERSION`]), u64 parameter hash ([`ParamsHasher`]) |
//!
//! Encoded sizes (header 44 + P + CRC 4), from [`Kind::encoded_len`]:
//!
//! | kind                          | n = 1 | n = 6 |
//! |-------------------------------|------:|------:|
//! | Sample*, Wave, CsmSums        | 56    | 96    |
//! | WaveIntegral                  | 64    | 144   |
//! | Tdpa                          | 64    | 104   |
//! | Heartbeat                     | 48    | 48    |
//! | EStop                         | 50    | 50    |
//! | Hello                         | 59    | 59    |
//!
//! [`MAX_PACKET_LEN`] = 144, [`MIN_PACKET_LEN`] = 48.
//!
//! # Running sums
//!
//! Σu, U and E are cumulative over a session (86.4 M ticks in 24 h at 1 kHz). In
//! f64 their low bits would be lost and the receiver's differences (CSM subtractor
//! (1.12)–(1.13), the energy filter's dU, dE) would drift. They travel as wrapping
//! i64 counts of 2⁻³² ([`crate::fixed::FixedSum`]): the difference of two received
//! sums is exact while the true difference is within ±2³¹ value units, and sender
//! and receiver agree on it bit for bit. E is non-decreasing at an honest sender;
//! the codec carries whatever arrives and a negative dE is the energy filter's to
//! refuse.
//!
//! # Decisions
//!
//! - **Hand-written codec** over this table, not serde + `postcard`: the layout is
//!   a fixed specification that other implementations can follow from the table
//!   alone (postcard's varints make sizes depend on values); no serde framing or
//!   enum tags to keep stable across crate versions; no allocation and no
//!   dependency; checks (DOF range, NaN/∞, exact length) happen in the one pass that
//!   reads the bytes. `bincode` is unmaintained and not an option.
//! - **Unknown flag bits are an error** (`UnknownFlags`), not ignored: flags carry
//!   safety state (e-stop), and a bit this version does not know may be one that
//!   matters; new meanings come with a new [`WIRE_VERSION`].
//! - **Strict and canonical**: exact length per kind and DOF, echo fields zero when
//!   the echo flag is clear, NaN/∞ refused. A byte string that decodes re-encodes to
//!   the same bytes (the fuzz target asserts it).
//! - **CRC-32C** on every packet, checked after the structural fields (see
//!   [`decode`] for the order); it catches every single-bit and every burst error up
//!   to 32 bits, which the tests assert for single-bit flips.
//! - **One TDPA energy per port** (version 2): the passivity observer of
//!   passivity notes §4 accounts the power F·v of the whole n-DOF port, one inner
//!   product, so each side has one cumulative input energy E_in and the far side's
//!   controller compares its own output energy against that one number (one α or
//!   β for all DOFs). Version 1 carried n energies, of which a scheme fills one and
//!   sends zeros in the rest: bytes on every packet that mean nothing, and a field a
//!   receiver could misread as per-DOF accounting. A per-DOF TDPA would be a
//!   different scheme and would get its own kind.
//! - **The version was bumped** (1 → 2) for that change, although nothing is
//!   released: a version 1 peer is told `UnsupportedVersion` on every packet,
//!   rather than `Truncated` or `BadLength` on Tdpa packets depending on n (at
//!   n = 1 the two layouts coincide).
//! - A packet is at most 144 bytes, far below any path MTU: no fragmentation.

pub mod codec;
pub mod crc32c;
pub mod error;
pub mod hello;
pub mod layout;
pub mod packet;

pub use codec::{decode, encode};
pub use error::{HelloMismatch, WireError};
pub use hello::{PROTOCOL_VERSION, ParamsHasher, check_hello};
pub use layout::{
    HEADER_LEN, MAGIC, MAX_DOF, MAX_PACKET_LEN, MIN_PACKET_LEN, WIRE_VERSION, encoded_len,
};
pub use packet::{EStopReason, Echo, Flags, Header, Hello, Kind, Packet, Payload, Quantity};
