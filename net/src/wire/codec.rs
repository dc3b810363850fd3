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
//! `Truncated` rather than as corruption. Every read goes through bounds-checked
//! `split_first_chunk`, so no input can index out of range, and nothing allocates.
//! The encoding is canonical: a byte string that decodes re-encodes to itself.

use super::crc32c;
use super::error::WireError;
use super::layout::*;
use super::packet::{EStopReason, Echo, Flags, Header, Hello, Kind, Packet, Payload, Quantity};
use crate::fixed::FixedSum;

/// Bounds-checked little-endian reader over a byte slice.
struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    #[inline(always)]
    fn take<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        match self.rest.split_first_chunk::<N>() {
            Some((head, tail)) => {
                self.rest = tail;
                Ok(*head)
            }
            // Unreachable after the length check; kept so the reader is total.
            None => Err(WireError::Truncated {
                need: N,
                got: self.rest.len(),
            }),
        }
    }
    #[inline(always)]
    fn u8(&mut self) -> Result<u8, WireError> {
        Ok(self.take::<1>()?[0])
    }
    #[inline(always)]
    fn u16(&mut self) -> Result<u16, WireError> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    #[inline(always)]
    fn u32(&mut self) -> Result<u32, WireError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    #[inline(always)]
    fn u64(&mut self) -> Result<u64, WireError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    #[inline(always)]
    fn i64s(&mut self, dof: usize) -> Result<[FixedSum; MAX_DOF], WireError> {
        let mut out = [FixedSum(0); MAX_DOF];
        for slot in out.iter_mut().take(dof) {
            *slot = FixedSum(i64::from_le_bytes(self.take()?));
        }
        Ok(out)
    }
    #[inline(always)]
    fn f64s(&mut self, dof: usize, field: &'static str) -> Result<[f64; MAX_DOF], WireError> {
        let mut out = [0.0; MAX_DOF];
        for (i, slot) in out.iter_mut().take(dof).enumerate() {
            let x = f64::from_le_bytes(self.take()?);
            if !x.is_finite() {
                return Err(WireError::NonFinite {
                    field,
                    dof: i as u8,
                });
            }
            *slot = x;
        }
        Ok(out)
    }
}

/// Bounds-checked little-endian writer into a byte slice.
struct Writer<'a> {
    rest: &'a mut [u8],
}

impl<'a> Writer<'a> {
    #[inline(always)]
    fn put<const N: usize>(&mut self, bytes: [u8; N]) -> Result<(), WireError> {
        let rest = core::mem::take(&mut self.rest);
        let got = rest.len();
        match rest.split_first_chunk_mut::<N>() {
            Some((head, tail)) => {
                *head = bytes;
                self.rest = tail;
                Ok(())
            }
            // Unreachable after the length check; kept so the writer is total.
            None => Err(WireError::BufferTooSmall { need: N, got }),
        }
    }
    #[inline(always)]
    fn i64s(&mut self, dof: usize, v: &[FixedSum; MAX_DOF]) -> Result<(), WireError> {
        for s in v.iter().take(dof) {
            self.put(s.0.to_le_bytes())?;
        }
        Ok(())
    }
    #[inline(always)]
    fn f64s(&mut self, dof: usize, v: &[f64; MAX_DOF]) -> Result<(), WireError> {
        for x in v.iter().take(dof) {
            self.put(x.to_le_bytes())?;
        }
        Ok(())
    }
}

#[inline(always)]
fn check_finite(dof: usize, v: &[f64; MAX_DOF], field: &'static str) -> Result<(), WireError> {
    match v.iter().take(dof).position(|x| !x.is_finite()) {
        Some(i) => Err(WireError::NonFinite {
            field,
            dof: i as u8,
        }),
        None => Ok(()),
    }
}

/// Writes `packet` into the start of `buf` and returns the encoded length in bytes
/// ([`Kind::encoded_len`]). Entries of per-DOF arrays at and beyond `header.dof`
/// are ignored. Errors: `DofOutOfRange` (dof not in 1..=6), `NonFinite` (NaN/∞ in an
/// f64 field in use), `BufferTooSmall`. On error `buf` may be partly written.
pub fn encode(packet: &Packet, buf: &mut [u8]) -> Result<usize, WireError> {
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
            check_finite(dof, energy, "tdpa energy")?;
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

    let (body, _) = buf.split_at_mut(len);
    let mut w = Writer { rest: body };
    w.put(MAGIC)?;
    w.put([WIRE_VERSION, packet.kind().code(), flags, h.dof])?;
    w.put(h.session.to_le_bytes())?;
    w.put(h.index.to_le_bytes())?;
    w.put(h.sent_us.to_le_bytes())?;
    w.put(echo.index.to_le_bytes())?;
    w.put(echo.held_us.to_le_bytes())?;
    match &packet.payload {
        Payload::Sample { values, .. } => w.f64s(dof, values)?,
        Payload::Wave(v) => w.f64s(dof, v)?,
        Payload::CsmSums(s) => w.i64s(dof, s)?,
        Payload::WaveIntegral { u, e } => {
            w.i64s(dof, u)?;
            w.i64s(dof, e)?;
        }
        Payload::Tdpa { value, energy } => {
            w.f64s(dof, value)?;
            w.f64s(dof, energy)?;
        }
        Payload::Heartbeat => {}
        Payload::EStop(r) => w.put(r.0.to_le_bytes())?,
        Payload::Hello(hello) => {
            w.put([hello.scheme])?;
            w.put(hello.protocol.to_le_bytes())?;
            w.put(hello.params_hash.to_le_bytes())?;
        }
    }
    let crc_at = len - CRC_LEN;
    let crc = crc32c::checksum(&buf[..crc_at]);
    buf[crc_at..len].copy_from_slice(&crc.to_le_bytes());
    Ok(len)
}

/// Decodes one packet from exactly the bytes of one datagram. Total: every input
/// gives a packet or a [`WireError`]; never panics, never allocates. See the module
/// docs for the order of the checks.
pub fn decode(bytes: &[u8]) -> Result<Packet, WireError> {
    let got = bytes.len();
    if got > MAX_PACKET_LEN {
        return Err(WireError::Oversized {
            got,
            max: MAX_PACKET_LEN,
        });
    }
    let mut r = Reader { rest: bytes };
    if got < MIN_PACKET_LEN {
        return Err(WireError::Truncated {
            need: MIN_PACKET_LEN,
            got,
        });
    }
    let magic = r.take::<4>()?;
    if magic != MAGIC {
        return Err(WireError::BadMagic(u32::from_le_bytes(magic)));
    }
    let [version, kind_code, flags, dof] = r.take::<4>()?;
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
    let (body, crc_bytes) = bytes.split_at(expected - CRC_LEN);
    let stored = Reader { rest: crc_bytes }.u32()?;
    let computed = crc32c::checksum(body);
    if stored != computed {
        return Err(WireError::BadCrc {
            expected: stored,
            computed,
        });
    }
    if flags & !FLAGS_KNOWN != 0 {
        return Err(WireError::UnknownFlags(flags & !FLAGS_KNOWN));
    }
    let session = r.u64()?;
    let index = r.u64()?;
    let sent_us = r.u64()?;
    let echo_index = r.u64()?;
    let held_us = r.u32()?;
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
    let payload = match kind {
        Kind::SamplePose | Kind::SampleVelocity | Kind::SampleForce => {
            let quantity = match kind {
                Kind::SamplePose => Quantity::Pose,
                Kind::SampleVelocity => Quantity::Velocity,
                _ => Quantity::Force,
            };
            Payload::Sample {
                quantity,
                values: r.f64s(d, "values")?,
            }
        }
        Kind::Wave => Payload::Wave(r.f64s(d, "wave")?),
        Kind::CsmSums => Payload::CsmSums(r.i64s(d)?),
        Kind::WaveIntegral => {
            let u = r.i64s(d)?;
            let e = r.i64s(d)?;
            Payload::WaveIntegral { u, e }
        }
        Kind::Tdpa => {
            let value = r.f64s(d, "tdpa value")?;
            let energy = r.f64s(d, "tdpa energy")?;
            Payload::Tdpa { value, energy }
        }
        Kind::Heartbeat => Payload::Heartbeat,
        Kind::EStop => Payload::EStop(EStopReason(r.u16()?)),
        Kind::Hello => Payload::Hello(Hello {
            scheme: r.u8()?,
            protocol: r.u16()?,
            params_hash: r.u64()?,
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
            session,
            index,
            sent_us,
            echo,
        },
        payload,
    })
}
