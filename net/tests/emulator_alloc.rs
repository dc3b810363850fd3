//! The link emulator allocates nothing at steady state: after construction and a
//! warm-up, send + poll under a fully impaired profile with a rate limit, blackouts,
//! trace replay and queue overflow runs with zero heap allocations.

use std::time::Duration;

use teleop_net::emulator::{Blackout, LinkConfig, LinkEmulator, RateConfig, TraceConfig, TraceEnd};

// The per-thread counting allocator of teleop-core's allocation tests: the test
// harness's own threads allocate on their own schedule and must not count.
#[path = "../../core/tests/common/mod.rs"]
mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn drive(link: &mut LinkEmulator, from: u64, to: u64) -> u64 {
    let packet = [0xa5u8; 100];
    let mut out = [0u8; 1500];
    let mut delivered = 0;
    for i in from..to {
        let t = Duration::from_micros(50) * i as u32;
        link.send(t, &packet);
        while let Some(n) = link.poll(t, &mut out) {
            assert_eq!(n, 100);
            delivered += 1;
        }
    }
    delivered
}

#[test]
fn send_and_poll_allocate_nothing_at_steady_state() {
    let mut impaired = LinkConfig::profile("lossy-ci").unwrap();
    impaired.rate = Some(RateConfig {
        bytes_per_s: 1.5e6,
        queue_bytes: 30_000,
    });
    impaired.blackouts = vec![Blackout {
        start_s: 3.0,
        end_s: 3.5,
    }];
    impaired.queue_capacity = 256;
    let mut traced = LinkConfig::profile("mobile-bad").unwrap();
    traced.trace = Some(TraceConfig::inline(
        "t_s,delay_ms,lost\n0,30,0\n1,80,0.2\n2,40,1\n",
        TraceEnd::Loop,
    ));
    for config in [impaired, traced] {
        let mut link = LinkEmulator::new(config, 99).unwrap();
        let warm = drive(&mut link, 0, 20_000);
        let before = allocations();
        let delivered = drive(&mut link, 20_000, 220_000);
        let after = allocations();
        assert!(
            warm > 0 && delivered > 5_000,
            "link carried traffic: {warm}, {delivered}"
        );
        assert!(link.stats().lost.queue_overflow > 0 || link.stats().lost.trace > 0);
        assert_eq!(after - before, 0, "allocations during 200 k send+poll");
    }
    // The counter does count this thread's allocations (the check above can fail).
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    assert_eq!(allocations(), before + 1);
    drop(v);
}
