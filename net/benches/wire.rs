//! Speed of the wire codec: encode + decode of the 6-DOF control packets.
//!
//! Run: `cargo bench -p teleop-net --bench wire -- --warm-up-time 1 --measurement-time 3`
//!
//! Each case runs twice: under wall-clock time (criterion's default) and under the
//! benchmark thread's own CPU time (`CLOCK_THREAD_CPUTIME_ID`, group `cpu/…`). On a
//! shared 2-vCPU machine the wall figure includes the time the thread spent
//! descheduled behind other work; the CPU-time figure does not, and is the one
//! compared with the 100 ns budget.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;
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

/// Encode then decode of `p`; the decoded packet is kept in place (`black_box(&d)`)
/// so the harness does not add a copy of it to every iteration.
fn bench_pair<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str, name: &str, p: Packet) {
    let mut buf = [0u8; MAX_PACKET_LEN];
    c.bench_function(&format!("{prefix}encode+decode {name}"), |b| {
        b.iter(|| {
            let n = encode(black_box(&p), &mut buf).unwrap();
            let d = decode(black_box(&buf[..n]));
            black_box(&d);
        })
    });
    c.bench_function(&format!("{prefix}encode {name}"), |b| {
        b.iter(|| black_box(encode(black_box(&p), &mut buf).unwrap()))
    });
    let n = encode(&p, &mut buf).unwrap();
    c.bench_function(&format!("{prefix}decode {name}"), |b| {
        b.iter(|| {
            let d = decode(black_box(&buf[..n]));
            black_box(&d);
        })
    });
}

fn wire<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    bench_pair(
        c,
        prefix,
        "CsmSums 6 DOF (96 B)",
        Packet {
            header: header(),
            payload: Payload::CsmSums(sums(7)),
        },
    );
    bench_pair(
        c,
        prefix,
        "WaveIntegral 6 DOF (144 B)",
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
        prefix,
        "Tdpa 6 DOF (104 B)",
        Packet {
            header: header(),
            payload: Payload::Tdpa {
                value: [0.25, -1.5, 3.0, 0.0, 1e-3, 42.0],
                energy: 21.0,
            },
        },
    );
    let data = [0xA5u8; 140];
    c.bench_function(&format!("{prefix}crc32c 140 B (dispatch)"), |b| {
        b.iter(|| crc32c::checksum(black_box(&data)))
    });
    c.bench_function(
        &format!("{prefix}crc32c 140 B (portable slicing-by-8)"),
        |b| b.iter(|| crc32c::checksum_portable(black_box(&data))),
    );
}

/// CPU time consumed by the calling thread (`CLOCK_THREAD_CPUTIME_ID`).
struct ThreadCpuTime;

fn thread_cpu_now() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

static WALL: WallTime = WallTime;

impl Measurement for ThreadCpuTime {
    type Intermediate = Duration;
    type Value = Duration;
    fn start(&self) -> Duration {
        thread_cpu_now()
    }
    fn end(&self, start: Duration) -> Duration {
        thread_cpu_now().saturating_sub(start)
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

fn wire_wall(c: &mut Criterion) {
    wire(c, "");
}

fn wire_cpu(c: &mut Criterion<ThreadCpuTime>) {
    wire(c, "cpu/");
}

criterion_group!(benches, wire_wall);
criterion_group! {
    name = cpu_benches;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = wire_cpu
}
criterion_main!(benches, cpu_benches);
