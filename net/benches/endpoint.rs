//! Speed of one tick through both endpoints, without a link: the sender builds the
//! 6-DOF packet (payload, running sums, header, CRC-32C), the receiver decodes and
//! checks it, feeds the block and gives the tick's sample.
//!
//! Run: `cargo bench -p teleop-net --bench endpoint -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use teleop_core::channel::Sample;
use teleop_net::csm::CsmConfig;
use teleop_net::endpoint::{
    EndpointConfig, PlainPayload, ReceiveEndpoint, SendEndpoint, Transmission,
};
use teleop_net::wave_integral::WaveIntegralConfig;
use teleop_net::wire::MAX_PACKET_LEN;

fn one_tick(c: &mut Criterion, name: &str, transmission: Transmission) {
    let cfg = EndpointConfig {
        session: 0xDEAD_BEEF,
        transmission,
    };
    let mut tx = SendEndpoint::new(&cfg).unwrap();
    let mut rx = ReceiveEndpoint::new(&cfg).unwrap();
    let mut buf = [0u8; MAX_PACKET_LEN];
    let mut k = 0u64;
    c.bench_function(&format!("endpoint/{name}/encode+receive+tick"), |b| {
        b.iter(|| {
            let s = Sample {
                value: core::array::from_fn(|d| ((k + d as u64) % 97) as f64 * 0.01 - 0.5),
                energy: k as f64 * 1e-3,
                ..Sample::default()
            };
            let n = tx
                .encode(k, k * 1000, black_box(&s), None, &mut buf)
                .unwrap_or(0);
            rx.on_datagram(k * 1000, black_box(&buf[..n]));
            let out = rx.tick(k);
            k += 1;
            out
        })
    });
}

fn endpoints(c: &mut Criterion) {
    one_tick(c, "plain-wave", Transmission::Plain(PlainPayload::Wave));
    one_tick(
        c,
        "csm",
        Transmission::Csm(CsmConfig {
            sample_period: 1e-3,
            ..CsmConfig::default()
        }),
    );
    one_tick(
        c,
        "wave-integral",
        Transmission::WaveIntegral(WaveIntegralConfig {
            sample_period: 1e-3,
            ..WaveIntegralConfig::default()
        }),
    );
}

criterion_group!(benches, endpoints);
criterion_main!(benches);
