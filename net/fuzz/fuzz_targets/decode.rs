//! Fuzz target for the wire decoder.
//!
//! Properties checked on every input:
//! - `decode` returns (never panics, never hangs) on the raw bytes;
//! - the same bytes with their last four replaced by a correct CRC-32C also decode
//!   without panicking, which takes the fuzzer past the CRC to the flag, echo and
//!   NaN/∞ checks it could otherwise almost never reach;
//! - whatever decodes re-encodes to exactly the same bytes (the encoding is canonical).

#![no_main]

use libfuzzer_sys::fuzz_target;
use teleop_net::wire::{MAX_PACKET_LEN, crc32c, decode, encode};

fn check(bytes: &[u8]) {
    if let Ok(packet) = decode(bytes) {
        let mut buf = [0u8; MAX_PACKET_LEN];
        let n = encode(&packet, &mut buf).expect("a decoded packet re-encodes");
        assert_eq!(&buf[..n], bytes, "decoding is canonical");
    }
}

fuzz_target!(|data: &[u8]| {
    check(data);
    if (4..=MAX_PACKET_LEN).contains(&data.len()) {
        let mut sealed = [0u8; MAX_PACKET_LEN];
        let sealed = &mut sealed[..data.len()];
        sealed.copy_from_slice(data);
        let at = sealed.len() - 4;
        let crc = crc32c::checksum(&sealed[..at]);
        sealed[at..].copy_from_slice(&crc.to_le_bytes());
        check(sealed);
    }
});
