//! Property tests: for random settings (up to 500 ms delay, jitter up to the delay,
//! 50 % iid or bursty loss, reordering, duplication, corruption, rate limits,
//! blackouts) and random, even non-monotonic, send times and sizes, the emulator
//! never panics, its counters balance, `next_event` is exact and every datagram
//! comes out whole; arbitrary (also invalid) numbers are refused, never a panic.

use std::time::Duration;

use proptest::prelude::*;
use teleop_net::emulator::{
    Blackout, Chance, DelayConfig, DeliveryOrder, LinkConfig, LinkEmulator, LossConfig, RateConfig,
    ReorderConfig,
};

#[path = "support/emulator.rs"]
mod support;
use support::distribution;

prop_compose! {
    fn config()(
        mean_ms in 0.0..500.0f64,
        jitter_frac in 0.0..1.0f64,
        correlation in 0.0..0.9f64,
        distribution in distribution(),
        fifo in any::<bool>(),
        loss_p in 0.0..0.5f64,
        bursty in any::<bool>(),
        dup in 0.0..0.3f64,
        corrupt in 0.0..0.3f64,
        reorder in 0.0..0.5f64,
        gap in 1u32..5,
        rate in prop::option::of(1e4..1e7f64),
        blackout in prop::option::of((0.0..2.0f64, 0.001..1.0f64)),
        capacity in 1usize..512,
    ) -> LinkConfig {
        LinkConfig {
            delay: DelayConfig {
                mean_ms,
                jitter_ms: mean_ms * jitter_frac,
                correlation,
                distribution,
                order: if fifo { DeliveryOrder::Fifo } else { DeliveryOrder::Jitter },
            },
            loss: if bursty {
                LossConfig::bursty(loss_p, 4.0)
            } else {
                LossConfig::Bernoulli { p: loss_p, correlation: 0.0 }
            },
            duplicate: Chance { probability: dup, correlation: 0.0 },
            corrupt: Chance { probability: corrupt, correlation: 0.0 },
            reorder: ReorderConfig { probability: reorder, correlation: 0.0, gap },
            rate: rate.map(|bytes_per_s| RateConfig { bytes_per_s, queue_bytes: 20_000 }),
            blackouts: blackout
                .map(|(start_s, len)| vec![Blackout { start_s, end_s: start_s + len }])
                .unwrap_or_default(),
            queue_capacity: capacity,
            ..LinkConfig::default()
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_settings_and_traffic_keep_counters_balanced_and_deliveries_whole(
        cfg in config(),
        seed in any::<u64>(),
        sends in prop::collection::vec((0u64..3_000_000_000, 0usize..1600), 1..400),
    ) {
        let mut link = LinkEmulator::new(cfg, seed).unwrap();
        let mut out = [0u8; 1500];
        let mut delivered = 0u64;
        for &(t_ns, len) in &sends {
            let t = Duration::from_nanos(t_ns);
            link.send(t, &vec![0u8; len]);
            while let Some(n) = link.poll(t, &mut out) {
                prop_assert!(n <= 1500);
                prop_assert!(out[..n].iter().map(|b| b.count_ones()).sum::<u32>() <= 1);
                delivered += 1;
            }
            let s = link.stats();
            prop_assert_eq!(s.sent + s.duplicated, s.delivered + s.lost.total() + link.in_flight() as u64);
        }
        let mut now = Duration::ZERO;
        while let Some(e) = link.next_event(now) {
            prop_assert!(e >= now, "next_event {:?} before now {:?}", e, now);
            now = e;
            prop_assert!(link.poll(e, &mut out).is_some(), "next_event {:?} had nothing", e);
            delivered += 1;
        }
        let s = link.stats();
        prop_assert_eq!(s.delivered, delivered);
        prop_assert_eq!(s.sent + s.duplicated, s.delivered + s.lost.total());
        prop_assert!(s.loss_rate().is_finite());
        if let Some(q) = s.delay.quantile(0.5) {
            prop_assert!(q <= s.delay.max().unwrap() && q >= s.delay.min().unwrap());
        }
    }

    #[test]
    fn arbitrary_numbers_are_validated_without_panic(
        mean in any::<f64>(), jitter in any::<f64>(), corr in any::<f64>(),
        p in any::<f64>(), r in any::<f64>(), dup in any::<f64>(),
        rate in any::<f64>(), start in any::<f64>(), end in any::<f64>(),
        max_datagram in 0usize..100_000, capacity in 0usize..2_000_000,
    ) {
        let cfg = LinkConfig {
            delay: DelayConfig { mean_ms: mean, jitter_ms: jitter, correlation: corr, ..DelayConfig::default() },
            loss: LossConfig::GilbertElliott { p, r: Some(r), one_minus_h: 1.0, one_minus_k: 0.0 },
            duplicate: Chance { probability: dup, correlation: 0.0 },
            rate: Some(RateConfig { bytes_per_s: rate, queue_bytes: 100_000 }),
            blackouts: vec![Blackout { start_s: start, end_s: end }],
            max_datagram,
            queue_capacity: capacity.min(4096),
            ..LinkConfig::default()
        };
        if let Ok(mut link) = LinkEmulator::new(cfg, 1) {
            link.send(Duration::from_secs(1), &[1, 2, 3]);
            let mut out = [0u8; 4];
            while let Some(e) = link.next_event(Duration::from_secs(1)) {
                prop_assert!(link.poll(e, &mut out).is_some());
            }
        }
    }
}
