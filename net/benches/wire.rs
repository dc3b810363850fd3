//! Speed of the wire codec: encode + decode of the largest control packets.
//!
//! Run: `cargo bench -p teleop-net --bench wire -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use teleop_net::fixed::FixedSum;
use teleop_net::wire::{
    Echo, Flags, Header, MAX_PACKET_LEN, Packet, Payload, crc32c, decode, encode,
};

fn header() -> Header {
    Header {
        flags: Flags {
            clutch: true,
            button: false,
            estop: false,
        },
        dof: 6,
        session: 0xDEAD_BEEF,
        index: 86_400_000,
        sent_us: 86_400_000_000,
        echo: Some(Echo {
            index: 86_399_950,
            held_us: 180,
        }),
    }
}

fn sums(seed: i64) -> [FixedSum; 6] {
    core::array::from_fn(|i| FixedSum(seed.wrapping_mul(0x9E37_79B9) + i as i64 * 1_000_003))
}

fn bench_pair(c: &mut Criterion, name: &str, p: Packet) {
    let mut buf = [0u8; MAX_PACKET_LEN];
    c.bench_function(name, |b| {
        b.iter(|| {
            let n = encode(black_box(&p), &mut buf).unwrap();
            decode(black_box(&buf[..n])).unwrap()
        })
    });
}

fn wire(c: &mut Criterion) {
    bench_pair(
        c,
        "encode+decode CsmSums 6 DOF (96 B)",
        Packet {
            header: header(),
            payload: Payload::CsmSums(sums(7)),
        },
    );
    bench_pair(
        c,
        "encode+decode WaveIntegral 6 DOF (144 B)",
        Packet {
            header: header(),
            payload: Payload::WaveIntegral {
                u: sums(7),
                e: sums(11),
            },
        },
    );
    bench_pair(
        c,
        "encode+decode Tdpa 6 DOF (144 B)",
        Packet {
            header: header(),
            payload: Payload::Tdpa {
                value: [0.25, -1.5, 3.0, 0.0, 1e-3, 42.0],
                energy: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            },
        },
    );
    let data = [0xA5u8; 140];
    c.bench_function("crc32c 140 B (dispatch)", |b| {
        b.iter(|| crc32c::checksum(black_box(&data)))
    });
    c.bench_function("crc32c 140 B (portable slicing-by-8)", |b| {
        b.iter(|| crc32c::checksum_portable(black_box(&data)))
    });
}

criterion_group!(benches, wire);
criterion_main!(benches);
