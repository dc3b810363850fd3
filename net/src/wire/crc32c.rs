//! CRC-32C (Castagnoli), the integrity check at the end of every packet.
//!
//! Parameters (the "CRC-32/ISCSI" of the CRC catalogue): polynomial 0x1EDC6F41,
//! processed reflected (0x82F63B78), initial value 0xFFFF_FFFF, reflected input and
//! output, final XOR 0xFFFF_FFFF. Check value: `"123456789"` → `0xE306_9283`.
//!
//! Why CRC-32C: it detects every error of up to 5 bits in messages of our size
//! (Hamming distance ≥ 6 up to a few thousand bits, Koopman 2002), all burst errors up
//! to 32 bits, and x86-64 (SSE4.2) and AArch64 compute it in hardware. A UDP
//! checksum is optional in IPv4 and only 16 bits wide, so it is no substitute.
//!
//! Why hand-written rather than a crate: the whole algorithm is a few dozen lines,
//! the tables are built at compile time by a `const fn`, and every path is checked
//! against the standard test vector, the RFC 3720 vectors and a bit-at-a-time
//! reference in the tests; a crate would add a dependency for no gain in speed
//! (the hardware path below is already one instruction per 8 bytes). Two paths with
//! identical results:
//! - portable slicing-by-8 (eight 256-entry tables, 8 KiB, eight bytes per step),
//! - on x86-64 with SSE4.2 (detected at run time, then cached by `std`), the `crc32`
//!   instruction, eight bytes per instruction, the last 4 bytes of a part in one
//!   more: 24 ns for 140 bytes against 83 ns for the portable path on the project
//!   machine (see `BENCHMARKS.md`).
//!
//! The codec does not call [`checksum`]: it picks an `Engine` once per `encode` or
//! `decode` call (a value of the SSE4.2 engine proves the feature), so that the whole codec path
//! is compiled with SSE4.2 and the `crc32` steps are inline in it; and it feeds the
//! header and the payload as two parts ([`checksum_parts`]), so that every word
//! the CRC loads is one the encoder stored whole.
//!
//! Not done: running three `crc32` streams in parallel and joining them with a
//! carry-less multiplication. It was tried and was slower on the project machine
//! (AMD Zen 1, where `crc32` has a throughput of one per three cycles, equal to its
//! latency, so there is no parallelism to win on packets of at most 140 bytes;
//! two and three independent `crc32` chains measured 1.8× and 2.6× the time of
//! one).

/// The reflected Castagnoli polynomial (0x1EDC6F41 bit-reversed).
pub const POLY_REFLECTED: u32 = 0x82F6_3B78;

/// Slicing-by-8 tables: `TABLES[0]` is the classic byte table; `TABLES[k][n]` is the
/// CRC state after feeding byte `n` followed by `k` zero bytes.
static TABLES: [[u32; 256]; 8] = build_tables();

const fn build_tables() -> [[u32; 256]; 8] {
    let mut t = [[0u32; 256]; 8];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ POLY_REFLECTED
            } else {
                c >> 1
            };
            bit += 1;
        }
        t[0][n] = c;
        n += 1;
    }
    let mut k = 1;
    while k < 8 {
        let mut n = 0;
        while n < 256 {
            let prev = t[k - 1][n];
            t[k][n] = (prev >> 8) ^ t[0][(prev & 0xFF) as usize];
            n += 1;
        }
        k += 1;
    }
    t
}

/// CRC-32C of `bytes`, using the hardware instruction where the CPU has one.
#[inline]
pub fn checksum(bytes: &[u8]) -> u32 {
    checksum_parts(bytes, &[])
}

/// CRC-32C of `head` followed by `tail` (the same value as [`checksum`] of the two
/// concatenated), using the hardware instruction where the CPU has one.
///
/// Each part is stepped in whole 8-byte words from its own start, then one 4-byte
/// word, then single bytes. The codec passes the 44-byte header and the payload as
/// the two parts: the header is five words and one 4-byte word, and every payload
/// word is read back exactly as the encoder stored it, so each load is forwarded
/// from one store instead of waiting for two (a store-forwarding stall per word).
#[inline]
pub fn checksum_parts(head: &[u8], tail: &[u8]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("sse4.2") {
            // SAFETY: the CPU supports SSE4.2, checked just above.
            return unsafe { checksum_sse42(head, tail) };
        }
    }
    !update_portable(update_portable(!0, head), tail)
}

/// How the codec computes a packet's CRC, chosen once per `encode` or `decode`
/// call, so that the whole codec path is compiled for the hardware CRC and the
/// CRC is inlined into it (no call, no second feature test).
pub(crate) trait Engine: Copy {
    /// CRC-32C of `head` followed by `tail`, as [`checksum_parts`].
    fn checksum_parts(self, head: &[u8], tail: &[u8]) -> u32;
}

/// The slicing-by-8 tables, on any CPU.
#[derive(Clone, Copy)]
pub(crate) struct Portable;

impl Engine for Portable {
    #[inline(always)]
    fn checksum_parts(self, head: &[u8], tail: &[u8]) -> u32 {
        !update_portable(update_portable(!0, head), tail)
    }
}

/// The SSE4.2 `crc32` instruction. A value of this type exists only on a CPU that
/// has SSE4.2 ([`Sse42::detect`]): it is the proof that the instruction may run.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Sse42(());

#[cfg(target_arch = "x86_64")]
impl Sse42 {
    /// `Some` if and only if the CPU supports SSE4.2 (detected once, cached by `std`).
    #[inline(always)]
    pub(crate) fn detect() -> Option<Sse42> {
        std::is_x86_feature_detected!("sse4.2").then_some(Sse42(()))
    }
}

#[cfg(target_arch = "x86_64")]
impl Engine for Sse42 {
    #[inline(always)]
    fn checksum_parts(self, head: &[u8], tail: &[u8]) -> u32 {
        // SAFETY: a `Sse42` value exists only if the CPU supports SSE4.2.
        unsafe { !update_sse42(update_sse42(!0, head), tail) }
    }
}

/// The state after feeding `bytes` to state `crc` with the `crc32` instruction:
/// 8-byte words, then one 4-byte word if 4 or more bytes remain, then bytes.
/// Inlined into callers compiled with SSE4.2 (where the intrinsics inline too).
///
/// # Safety
/// The CPU must support SSE4.2.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn update_sse42(crc: u32, bytes: &[u8]) -> u32 {
    use std::arch::x86_64::{_mm_crc32_u8, _mm_crc32_u32, _mm_crc32_u64};
    let (words, rest) = bytes.as_chunks::<8>();
    let mut c = crc as u64;
    for w in words {
        // SAFETY (all three intrinsics): the caller guarantees SSE4.2.
        c = unsafe { _mm_crc32_u64(c, u64::from_le_bytes(*w)) };
    }
    let mut c = c as u32;
    let rest = match rest.split_first_chunk::<4>() {
        Some((w, r)) => {
            c = unsafe { _mm_crc32_u32(c, u32::from_le_bytes(*w)) };
            r
        }
        None => rest,
    };
    for &b in rest {
        c = unsafe { _mm_crc32_u8(c, b) };
    }
    c
}

/// CRC-32C of `bytes` by slicing-by-8 tables, on any CPU.
pub fn checksum_portable(bytes: &[u8]) -> u32 {
    !update_portable(!0, bytes)
}

/// One slicing-by-8 step: the state after feeding the 8 bytes of `word` (little
/// endian) to state `crc`.
#[inline(always)]
fn step8_portable(crc: u32, word: u64) -> u32 {
    let lo = crc ^ word as u32;
    let hi = (word >> 32) as u32;
    TABLES[7][(lo & 0xFF) as usize]
        ^ TABLES[6][((lo >> 8) & 0xFF) as usize]
        ^ TABLES[5][((lo >> 16) & 0xFF) as usize]
        ^ TABLES[4][(lo >> 24) as usize]
        ^ TABLES[3][(hi & 0xFF) as usize]
        ^ TABLES[2][((hi >> 8) & 0xFF) as usize]
        ^ TABLES[1][((hi >> 16) & 0xFF) as usize]
        ^ TABLES[0][(hi >> 24) as usize]
}

/// The state after feeding `bytes` to state `crc` (no initial or final XOR).
fn update_portable(mut crc: u32, bytes: &[u8]) -> u32 {
    let (words, rest) = bytes.as_chunks::<8>();
    for w in words {
        crc = step8_portable(crc, u64::from_le_bytes(*w));
    }
    for &b in rest {
        crc = (crc >> 8) ^ TABLES[0][((crc ^ b as u32) & 0xFF) as usize];
    }
    crc
}

/// CRC-32C of `bytes` one bit at a time: the definition, for tests only.
pub fn checksum_bitwise(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ POLY_REFLECTED
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// CRC-32C of `head` then `tail` with the SSE4.2 `crc32` instruction: eight bytes
/// per instruction, then one 4-byte and single-byte steps for the rest of each part
/// (a packet's 44-byte header ends in a 4-byte word: one instruction, not four).
///
/// # Safety
/// The CPU must support SSE4.2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.2")]
unsafe fn checksum_sse42(head: &[u8], tail: &[u8]) -> u32 {
    // SAFETY: the caller guarantees SSE4.2.
    unsafe { !update_sse42(update_sse42(!0, head), tail) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value_matches_the_standard_vector() {
        assert_eq!(checksum(b"123456789"), 0xE306_9283);
        assert_eq!(checksum_portable(b"123456789"), 0xE306_9283);
        assert_eq!(checksum_bitwise(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn empty_input_has_crc_zero() {
        assert_eq!(checksum(b""), 0);
        assert_eq!(checksum_portable(b""), 0);
    }

    #[test]
    fn iscsi_test_vectors_match() {
        // RFC 3720 appendix B.4: 32 bytes of zeros, of 0xFF, ascending, descending.
        assert_eq!(checksum(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(checksum(&[0xFFu8; 32]), 0x62A8_AB43);
        let asc: [u8; 32] = core::array::from_fn(|i| i as u8);
        let desc: [u8; 32] = core::array::from_fn(|i| 31 - i as u8);
        assert_eq!(checksum_portable(&asc), 0x46DD_794E);
        assert_eq!(checksum_portable(&desc), 0x113F_DB5C);
    }

    #[test]
    fn all_paths_agree_on_every_length_up_to_300() {
        let data: Vec<u8> = (0..300u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for n in 0..=data.len() {
            let want = checksum_bitwise(&data[..n]);
            assert_eq!(checksum_portable(&data[..n]), want, "portable, len {n}");
            assert_eq!(checksum(&data[..n]), want, "dispatch, len {n}");
            for at in [0, 1, 3, 4, 7, 8, 44, n / 2, n] {
                let (a, b) = data[..n].split_at(at.min(n));
                assert_eq!(checksum_parts(a, b), want, "parts, len {n} split {at}");
            }
        }
    }
}
