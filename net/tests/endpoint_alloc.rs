//! The endpoints allocate nothing per tick: a counting global allocator sees zero
//! allocations while every transmission runs sender → link emulator → receiver
//! over a lossy, jittery, duplicating, reordering, corrupting link (so every
//! refusal path is taken too).

use std::time::Duration;

use teleop_core::channel::Sample;
use teleop_net::csm::CsmConfig;
use teleop_net::emulator::{LinkConfig, LinkEmulator};
use teleop_net::endpoint::{
    EndpointConfig, PlainPayload, ReceiveEndpoint, SendEndpoint, Transmission,
};
use teleop_net::wave_integral::WaveIntegralConfig;
use teleop_net::wire::MAX_PACKET_LEN;

// The per-thread counting allocator of teleop-core's allocation tests: the test
// harness's own threads allocate on their own schedule and must not count.
#[path = "../../core/tests/common/mod.rs"]
mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn endpoints_allocate_nothing_per_tick_on_any_transmission() {
    let t = 1e-3;
    let transmissions = [
        Transmission::Plain(PlainPayload::Wave),
        Transmission::Plain(PlainPayload::Tdpa),
        Transmission::PlainHold(PlainPayload::Force),
        Transmission::Csm(CsmConfig {
            sample_period: t,
            ..CsmConfig::default()
        }),
        Transmission::WaveIntegral(WaveIntegralConfig {
            sample_period: t,
            ..WaveIntegralConfig::default()
        }),
    ];
    for (seed, tr) in transmissions.into_iter().enumerate() {
        let cfg = EndpointConfig {
            session: 77,
            transmission: tr,
        };
        let mut tx = SendEndpoint::new(&cfg).unwrap();
        let mut rx = ReceiveEndpoint::new(&cfg).unwrap();
        let mut emu =
            LinkEmulator::new(LinkConfig::profile("lossy-ci").unwrap(), seed as u64).unwrap();
        let mut txb = [0u8; MAX_PACKET_LEN];
        let mut rxb = [0u8; 1500];
        let before = allocations();
        let mut outputs = 0u64;
        for k in 0..20_000u64 {
            let now_us = k * 1000;
            let s = Sample {
                value: core::array::from_fn(|d| ((k as f64) * 0.01 + d as f64).sin()),
                energy: k as f64 * 1e-3,
                ..Sample::default()
            };
            let echo = rx.echo(now_us);
            let n = tx.encode(k, now_us, &s, echo, &mut txb).unwrap();
            emu.send(Duration::from_micros(now_us), &txb[..n]);
            while let Some(n) = emu.poll(Duration::from_micros(now_us), &mut rxb) {
                rx.on_datagram(now_us, &rxb[..n]);
            }
            outputs += u64::from(rx.tick(k).is_some());
        }
        assert_eq!(allocations() - before, 0, "{tr:?} allocated per tick");
        // The run did something: samples came out, and datagrams were refused.
        assert!(outputs > 1_000, "{tr:?}: {outputs}");
        assert!(
            rx.stats().crc_rejected > 0 && rx.stats().stale > 0,
            "{tr:?}"
        );
    }
    // The counter does count this thread's allocations (the check above can fail).
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    assert_eq!(allocations(), before + 1);
    drop(v);
}
