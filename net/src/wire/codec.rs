//! Encoding into a caller's buffer and total decoding from any byte string.
//!
//! Decoding checks, in this order, and stops at the first failure:
//! 1. length ≤ [`MAX_PACKET_LEN`] (`Oversized`) and ≥ [`MIN_PACKET_LEN`] (`Truncated`);
//! 2. magic (`BadMagic`), then version (`UnsupportedVersion`): these two stay at the
//!    same place in every version, so a peer of another version is told so before
//!    anything layout-specific is read;
//! 3. kind (`UnknownKind`) and DOF count (`DofOutOfRange`), which fix the length;
//!    shorter is `Truncated { need, got }`, longer is `BadLength`;
//! 4. CRC-32C over everything before it (`BadCrc`);
//! 5. flags (`UnknownFlags`), echo (`StrayEcho`) and the payload (`NonFinite`).
//!
//! The structural checks come before the CRC so that a short datagram reads as
//! `Truncated` rather than as corruption. Every read and write goes through
//! `get`/`first_chunk`/`as_chunks`, never a bare index, so no input can reach a
//! panic (the checks before each read make them in range, and the optimizer removes
//! the redundant tests); nothing allocates.
//! The encoding is canonical: a byte string that decodes re-encodes to itself.

use super::crc32c::{self, Engine};
use super::error::WireError;
use super::layout::*;
use super::packet::{EStopReason, Echo, Flags, Header, Hello, Kind, Packet, Payload, Quantity};
use crate::fixed::FixedSum;

/// `N` bytes of `b` from `at`. Every call site is in range by the length checks
/// before it (and the optimizer sees it, so no check is left); out of range would
/// read as zeros rather than panic.
#[inline(always)]
fn arr<const N: usize>(b: &[u8], at: usize) -> [u8; N] {
    match b.get(at..).and_then(|s| s.first_chunk::<N>()) {
        Some(a) => *a,
        None => [0; N],
    }
}

#[inline(always)]
fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(arr(b, at))
}

/// Writes `bytes` into `b` at `at` (in range by the checks before every call; out
/// of range would write nothing rather than panic).
#[inline(always)]
fn put<const N: usize>(b: &mut [u8], at: usize, bytes: [u8; N]) {
    if let Some(d) = b.get_mut(at..).and_then(|s| s.first_chunk_mut::<N>()) {
        *d = bytes;
    }
}

/// Bytes of a full 6-DOF array of 8-byte words.
const BLOCK: usize = 8 * MAX_DOF;

/// Reads `dof` 8-byte words from the start of `p`, converted by `f` (`zero`
/// beyond). A 6-DOF array, the common case, is read as one fixed-size block: six
/// unrolled loads, no per-word test; fewer DOFs word by word.
#[inline(always)]
fn read_words<T: Copy>(p: &[u8], dof: usize, zero: T, f: impl Fn([u8; 8]) -> T) -> [T; MAX_DOF] {
    if dof == MAX_DOF
        && let Some(block) = p.first_chunk::<BLOCK>()
    {
        return core::array::from_fn(|i| f(arr(block, 8 * i)));
    }
    let mut out = [zero; MAX_DOF];
    let (words, _) = p.as_chunks::<8>();
    for (slot, w) in out.iter_mut().zip(words.iter().take(dof)) {
        *slot = f(*w);
    }
    out
}

/// Writes the first `dof` entries of `v`, converted by `f`, as 8-byte words to the
/// start of `p` (a 6-DOF array as one fixed-size block, as [`read_words`]).
#[inline(always)]
fn write_words<T: Copy>(p: &mut [u8], v: &[T; MAX_DOF], dof: usize, f: impl Fn(T) -> [u8; 8]) {
    if dof == MAX_DOF
        && let Some(block) = p.first_chunk_mut::<BLOCK>()
    {
        for (i, x) in v.iter().enumerate() {
            put(block, 8 * i, f(*x));
        }
        return;
    }
    let (chunks, _) = p.as_chunks_mut::<8>();
    for (c, x) in chunks.iter_mut().zip(v.iter().take(dof)) {
        *c = f(*x);
    }
}

/// Reads `dof` little-endian i64 sums from the start of `p` (zeros beyond).
#[inline(always)]
fn read_sums(p: &[u8], dof: usize) -> [FixedSum; MAX_DOF] {
    read_words(p, dof, FixedSum(0), |w| FixedSum(i64::from_le_bytes(w)))
}

/// Reads `dof` little-endian f64 values from the start of `p` (zeros beyond);
/// `NonFinite` at the first NaN/∞.
#[inline(always)]
fn read_f64s(p: &[u8], dof: usize, field: &'static str) -> Result<[f64; MAX_DOF], WireError> {
    let out = read_words(p, dof, 0.0, f64::from_le_bytes);
    check_finite(dof, &out, field)?;
    Ok(out)
}

/// Writes the first `dof` entries of `v` as little-endian words to the start of `p`.
#[inline(always)]
fn write_f64s(p: &mut [u8], v: &[f64; MAX_DOF], dof: usize) {
    write_words(p, v, dof, f64::to_le_bytes);
}

/// Writes the first `dof` sums of `v` as little-endian words to the start of `p`.
#[inline(always)]
fn write_sums(p: &mut [u8], v: &[FixedSum; MAX_DOF], dof: usize) {
    write_words(p, v, dof, |x| x.0.to_le_bytes());
}

/// `NonFinite` at the first NaN/∞ among the first `dof` entries of `v`. The common
/// all-finite case is one branch-free pass; the position is searched only on error.
#[inline(always)]
#[allow(clippy::eq_op)] // x − x is the point: it is NaN exactly for non-finite x.
fn check_finite(dof: usize, v: &[f64; MAX_DOF], field: &'static str) -> Result<(), WireError> {
    // x − x is 0 for finite x and NaN for NaN/∞: one sum of those, over the entries
    // in use, is 0 exactly when all are finite (SIMD-friendly, no branch per entry).
    let mut acc = 0.0;
    for (i, x) in v.iter().enumerate() {
        acc += if i < dof { x - x } else { 0.0 };
    }
    if acc == 0.0 {
        return Ok(());
    }
    Err(first_non_finite(dof, v, field))
}

/// The TDPA port energy if finite, else `NonFinite` ("tdpa energy", DOF 0).
#[inline(always)]
fn check_energy(e: f64) -> Result<f64, WireError> {
    if e.is_finite() {
        Ok(e)
    } else {
        Err(WireError::NonFinite {
            field: "tdpa energy",
            dof: 0,
        })
    }
}

#[cold]
#[inline(never)]
fn first_non_finite(dof: usize, v: &[f64; MAX_DOF], field: &'static str) -> WireError {
    let i = v.iter().take(dof).position(|x| !x.is_finite()).unwrap_or(0);
    WireError::NonFinite {
        field,
        dof: i as u8,
    }
}

/// Writes `packet` into the start of `buf` and returns the encoded length in bytes
/// ([`Kind::encoded_len`]). Entries of per-DOF arrays at and beyond `header.dof`
/// are ignored. Errors: `DofOutOfRange` (dof not in 1..=6), `NonFinite` (NaN/∞ in an
/// f64 field in use), `BufferTooSmall`. On error `buf` may be partly written.
pub fn encode(packet: &Packet, buf: &mut [u8]) -> Result<usize, WireError> {
    #[cfg(target_arch = "x86_64")]
    if let Some(hw) = crc32c::Sse42::detect() {
        // SAFETY: `hw` exists only if the CPU supports SSE4.2.
        return unsafe { encode_sse42(hw, packet, buf) };
    }
    encode_with(crc32c::Portable, packet, buf)
}

/// [`encode`] compiled for SSE4.2, with the `crc32` instruction inline.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.2")]
fn encode_sse42(hw: crc32c::Sse42, packet: &Packet, buf: &mut [u8]) -> Result<usize, WireError> {
    encode_with(hw, packet, buf)
}

#[inline(always)]
fn encode_with<C: Engine>(engine: C, packet: &Packet, buf: &mut [u8]) -> Result<usize, WireError> {
    let h = &packet.header;
    if h.dof == 0 || h.dof as usize > MAX_DOF {
        return Err(WireError::DofOutOfRange(h.dof));
    }
    let dof = h.dof as usize;
    let len = packet.kind().encoded_len(dof);
    if buf.len() < len {
        return Err(WireError::BufferTooSmall {
            need: len,
            got: buf.len(),
        });
    }
    match &packet.payload {
        Payload::Sample { values, .. } => check_finite(dof, values, "values")?,
        Payload::Wave(w) => check_finite(dof, w, "wave")?,
        Payload::Tdpa { value, energy } => {
            check_finite(dof, value, "tdpa value")?;
            check_energy(*energy)?;
        }
        _ => {}
    }

    let mut flags = 0u8;
    if h.flags.clutch {
        flags |= FLAG_CLUTCH;
    }
    if h.flags.button {
        flags |= FLAG_BUTTON;
    }
    if h.flags.estop {
        flags |= FLAG_ESTOP;
    }
    let echo = match h.echo {
        Some(e) => {
            flags |= FLAG_ECHO;
            e
        }
        None => Echo::default(),
    };

    let got = buf.len();
    let short = WireError::BufferTooSmall { need: len, got };
    let (out, _) = buf.split_at_mut_checked(len).ok_or(short)?;
    // Whole 8-byte words where the CRC reads 8-byte words (see `checksum_parts`).
    let [m0, m1, m2, m3] = MAGIC;
    let kind = packet.kind().code();
    put(
        out,
        OFF_MAGIC,
        [m0, m1, m2, m3, WIRE_VERSION, kind, flags, h.dof],
    );
    put(out, OFF_SESSION, h.session.to_le_bytes());
    put(out, OFF_INDEX, h.index.to_le_bytes());
    put(out, OFF_SENT_US, h.sent_us.to_le_bytes());
    put(out, OFF_ECHO_INDEX, echo.index.to_le_bytes());
    put(out, OFF_ECHO_HELD_US, echo.held_us.to_le_bytes());
    let (body, crc_out) = out.split_at_mut_checked(len - CRC_LEN).ok_or(short)?;
    let (_, p) = body.split_at_mut_checked(PAYLOAD).ok_or(short)?;
    // Split after the first array (WaveIntegral, Tdpa): always in range, as the
    // payload is 16·dof or 8·dof + 8 bytes long for these kinds.
    let at = (8 * dof).min(p.len());
    match &packet.payload {
        Payload::Sample { values, .. } => write_f64s(p, values, dof),
        Payload::Wave(v) => write_f64s(p, v, dof),
        Payload::CsmSums(s) => write_sums(p, s, dof),
        Payload::WaveIntegral { u, e } => {
            let (first, second) = p.split_at_mut(at);
            write_sums(first, u, dof);
            write_sums(second, e, dof);
        }
        Payload::Tdpa { value, energy } => {
            let (first, second) = p.split_at_mut(at);
            write_f64s(first, value, dof);
            put(second, 0, energy.to_le_bytes());
        }
        Payload::Heartbeat => {}
        Payload::EStop(r) => put(p, 0, r.0.to_le_bytes()),
        Payload::Hello(hello) => {
            put(p, 0, [hello.scheme]);
            put(p, 1, hello.protocol.to_le_bytes());
            put(p, 3, hello.params_hash.to_le_bytes());
        }
    }
    let (head, p) = body.split_at(PAYLOAD.min(body.len()));
    let crc = engine.checksum_parts(head, p);
    put(crc_out, 0, crc.to_le_bytes());
    Ok(len)
}

/// Decodes one packet from exactly the bytes of one datagram. Total: every input
/// gives a packet or a [`WireError`]; never panics, never allocates. See the module
/// docs for the order of the checks.
pub fn decode(bytes: &[u8]) -> Result<Packet, WireError> {
    #[cfg(target_arch = "x86_64")]
    if let Some(hw) = crc32c::Sse42::detect() {
        // SAFETY: `hw` exists only if the CPU supports SSE4.2.
        return unsafe { decode_sse42(hw, bytes) };
    }
    decode_with(crc32c::Portable, bytes)
}

/// [`decode`] compiled for SSE4.2, with the `crc32` instruction inline.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.2")]
fn decode_sse42(hw: crc32c::Sse42, bytes: &[u8]) -> Result<Packet, WireError> {
    decode_with(hw, bytes)
}

#[inline(always)]
fn decode_with<C: Engine>(engine: C, bytes: &[u8]) -> Result<Packet, WireError> {
    let got = bytes.len();
    if got > MAX_PACKET_LEN {
        return Err(WireError::Oversized {
            got,
            max: MAX_PACKET_LEN,
        });
    }
    if got < MIN_PACKET_LEN {
        return Err(WireError::Truncated {
            need: MIN_PACKET_LEN,
            got,
        });
    }
    let magic = arr::<4>(bytes, OFF_MAGIC);
    if magic != MAGIC {
        return Err(WireError::BadMagic(u32::from_le_bytes(magic)));
    }
    let [version, kind_code, flags, dof] = arr::<4>(bytes, OFF_VERSION);
    if version != WIRE_VERSION {
        return Err(WireError::UnsupportedVersion(version));
    }
    let kind = Kind::from_code(kind_code).ok_or(WireError::UnknownKind(kind_code))?;
    if dof == 0 || dof as usize > MAX_DOF {
        return Err(WireError::DofOutOfRange(dof));
    }
    let d = dof as usize;
    let expected = kind.encoded_len(d);
    if got < expected {
        return Err(WireError::Truncated {
            need: expected,
            got,
        });
    }
    if got > expected {
        return Err(WireError::BadLength {
            kind,
            expected,
            got,
        });
    }
    let short = WireError::Truncated {
        need: expected,
        got,
    };
    let (body, crc_in) = bytes.split_at_checked(expected - CRC_LEN).ok_or(short)?;
    let stored = u32::from_le_bytes(arr(crc_in, 0));
    let (head, payload) = body.split_at(PAYLOAD.min(body.len()));
    let computed = engine.checksum_parts(head, payload);
    if stored != computed {
        return Err(WireError::BadCrc {
            expected: stored,
            computed,
        });
    }
    if flags & !FLAGS_KNOWN != 0 {
        return Err(WireError::UnknownFlags(flags & !FLAGS_KNOWN));
    }
    let echo_index = u64_at(bytes, OFF_ECHO_INDEX);
    let held_us = u32::from_le_bytes(arr(bytes, OFF_ECHO_HELD_US));
    let echo = if flags & FLAG_ECHO != 0 {
        Some(Echo {
            index: echo_index,
            held_us,
        })
    } else if echo_index != 0 || held_us != 0 {
        return Err(WireError::StrayEcho {
            index: echo_index,
            held_us,
        });
    } else {
        None
    };
    let (_, p) = body.split_at_checked(PAYLOAD).ok_or(short)?;
    let second = p.get(8 * d..).unwrap_or_default();
    let payload = match kind {
        Kind::SamplePose => Payload::Sample {
            quantity: Quantity::Pose,
            values: read_f64s(p, d, "values")?,
        },
        Kind::SampleVelocity => Payload::Sample {
            quantity: Quantity::Velocity,
            values: read_f64s(p, d, "values")?,
        },
        Kind::SampleForce => Payload::Sample {
            quantity: Quantity::Force,
            values: read_f64s(p, d, "values")?,
        },
        Kind::Wave => Payload::Wave(read_f64s(p, d, "wave")?),
        Kind::CsmSums => Payload::CsmSums(read_sums(p, d)),
        Kind::WaveIntegral => Payload::WaveIntegral {
            u: read_sums(p, d),
            e: read_sums(second, d),
        },
        Kind::Tdpa => Payload::Tdpa {
            value: read_f64s(p, d, "tdpa value")?,
            energy: check_energy(f64::from_le_bytes(arr(second, 0)))?,
        },
        Kind::Heartbeat => Payload::Heartbeat,
        Kind::EStop => Payload::EStop(EStopReason(u16::from_le_bytes(arr(p, 0)))),
        Kind::Hello => Payload::Hello(Hello {
            scheme: arr::<1>(p, 0)[0],
            protocol: u16::from_le_bytes(arr(p, 1)),
            params_hash: u64_at(p, 3),
        }),
    };
    Ok(Packet {
        header: Header {
            flags: Flags {
                clutch: flags & FLAG_CLUTCH != 0,
                button: flags & FLAG_BUTTON != 0,
                estop: flags & FLAG_ESTOP != 0,
            },
            dof,
            session: u64_at(bytes, OFF_SESSION),
            index: u64_at(bytes, OFF_INDEX),
            sent_us: u64_at(bytes, OFF_SENT_US),
            echo,
        },
        payload,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One packet of every kind for `dof` DOFs, with distinct values per entry.
    fn packets(dof: u8) -> [Packet; 8] {
        let f: [f64; MAX_DOF] = core::array::from_fn(|i| i as f64 * 1.25 - 3.0);
        let s: [FixedSum; MAX_DOF] = core::array::from_fn(|i| FixedSum(i as i64 * -7 + 3));
        let header = Header {
            flags: Flags {
                clutch: true,
                button: false,
                estop: true,
            },
            dof,
            session: 9,
            index: 10,
            sent_us: 11,
            echo: Some(Echo {
                index: 12,
                held_us: 13,
            }),
        };
        let mut masked_f = f;
        let mut masked_s = s;
        masked_f[dof as usize..].fill(0.0);
        masked_s[dof as usize..].fill(FixedSum(0));
        [
            Payload::Sample {
                quantity: Quantity::Force,
                values: masked_f,
            },
            Payload::Wave(masked_f),
            Payload::CsmSums(masked_s),
            Payload::WaveIntegral {
                u: masked_s,
                e: masked_s,
            },
            Payload::Tdpa {
                value: masked_f,
                energy: 2.5,
            },
            Payload::Heartbeat,
            Payload::EStop(EStopReason::LIMIT),
            Payload::Hello(Hello {
                scheme: 1,
                protocol: 2,
                params_hash: 3,
            }),
        ]
        .map(|payload| Packet { header, payload })
    }

    #[test]
    fn portable_and_dispatched_codec_paths_give_the_same_bytes_and_packets() {
        for dof in 1..=MAX_DOF as u8 {
            for p in packets(dof) {
                let mut a = [0u8; MAX_PACKET_LEN];
                let mut b = [0u8; MAX_PACKET_LEN];
                let n = encode(&p, &mut a).unwrap();
                let m = encode_with(crc32c::Portable, &p, &mut b).unwrap();
                assert_eq!(a[..n], b[..m], "{:?} dof {dof}", p.kind());
                assert_eq!(decode_with(crc32c::Portable, &a[..n]), Ok(p));
                assert_eq!(decode(&b[..m]), Ok(p));
                // A flipped payload or CRC bit fails on both paths alike.
                a[n - 1] ^= 0x10;
                assert_eq!(decode_with(crc32c::Portable, &a[..n]), decode(&a[..n]));
                assert!(matches!(decode(&a[..n]), Err(WireError::BadCrc { .. })));
            }
        }
    }
}
