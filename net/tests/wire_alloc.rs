//! Encoding and decoding allocate nothing: a counting global allocator sees zero
//! allocations across many encode → decode cycles of every kind.

use teleop_net::fixed::FixedSum;
use teleop_net::wire::{
    EStopReason, Echo, Flags, Header, Hello, MAX_PACKET_LEN, Packet, Payload, Quantity, decode,
    encode,
};

// The per-thread counting allocator of teleop-core's allocation tests: the test
// harness's own threads allocate on their own schedule and must not count.
#[path = "../../core/tests/common/mod.rs"]
mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn payloads(k: u64) -> [Payload; 8] {
    let x = k as f64 * 0.001;
    let s = FixedSum(k as i64 * 4_294_967);
    [
        Payload::Sample {
            quantity: Quantity::Velocity,
            values: [x; 6],
        },
        Payload::Wave([-x; 6]),
        Payload::CsmSums([s; 6]),
        Payload::WaveIntegral {
            u: [s; 6],
            e: [s; 6],
        },
        Payload::Tdpa {
            value: [x; 6],
            energy: x * x,
        },
        Payload::Heartbeat,
        Payload::EStop(EStopReason::WATCHDOG),
        Payload::Hello(Hello {
            scheme: 2,
            protocol: 1,
            params_hash: k,
        }),
    ]
}

#[test]
fn encode_and_decode_allocate_nothing() {
    let mut buf = [0u8; MAX_PACKET_LEN];
    // Warm up: the CPU feature detection cache and the test harness settle first.
    let _ = encode(
        &Packet {
            header: Header {
                dof: 6,
                ..Header::default()
            },
            payload: Payload::Heartbeat,
        },
        &mut buf,
    );
    let before = allocations();
    let mut decoded = 0u64;
    let mut rejected = 0u64;
    for k in 0..10_000u64 {
        for payload in payloads(k) {
            let p = Packet {
                header: Header {
                    flags: Flags {
                        clutch: k % 2 == 0,
                        button: false,
                        estop: false,
                    },
                    dof: (k % 6 + 1) as u8,
                    session: 9,
                    index: k,
                    sent_us: k * 1000,
                    echo: Some(Echo {
                        index: k.saturating_sub(3),
                        held_us: 120,
                    }),
                },
                payload,
            };
            let n = encode(&p, &mut buf).unwrap();
            if decode(&buf[..n]).is_ok() {
                decoded += 1;
            }
            // Error paths must not allocate either.
            buf[n / 2] ^= 1;
            if decode(&buf[..n]).is_err() {
                rejected += 1;
            }
        }
    }
    let after = allocations();
    // The counter itself works: a Vec on this thread is seen.
    let v = std::hint::black_box(vec![1u8; 16]);
    assert_eq!(allocations(), after + 1);
    drop(v);
    assert_eq!(decoded, 80_000);
    assert_eq!(rejected, 80_000);
    assert_eq!(
        after - before,
        0,
        "encode/decode allocated {} times",
        after - before
    );
}
