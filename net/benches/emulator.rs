//! Link emulator throughput in virtual time: one 100-byte datagram sent every 10 µs
//! through the `lossy-ci` profile (20 ± 10 ms normal jitter, bursty loss, duplication,
//! reordering, corruption), polling out everything due. Throughput is in datagrams
//! sent per second (criterion's elements/s).

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use teleop_net::emulator::{LinkConfig, LinkEmulator};

fn send_and_poll(c: &mut Criterion) {
    let mut group = c.benchmark_group("emulator");
    group.throughput(Throughput::Elements(1));
    for profile in ["lossy-ci", "transatlantic"] {
        let config = LinkConfig::profile(profile).expect("known profile");
        let mut link = LinkEmulator::new(config, 7).expect("valid profile");
        let packet = [0x5au8; 100];
        let mut out = [0u8; 1500];
        let mut t = Duration::ZERO;
        let step = Duration::from_micros(10);
        group.bench_function(format!("send_poll_100B/{profile}"), |b| {
            b.iter(|| {
                t += step;
                link.send(t, black_box(&packet));
                while let Some(n) = link.poll(t, &mut out) {
                    black_box(&out[..n]);
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, send_and_poll);
criterion_main!(benches);
