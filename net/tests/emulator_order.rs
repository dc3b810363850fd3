//! Delivery order: `fifo` (a FIFO after the jitter) never lets jitter reorder, only
//! raises delays (never shortens one) and delivers exactly what `jitter` order
//! delivers; `jitter` order, the default, reorders as it always did.

use std::time::Duration;

use proptest::prelude::*;
use teleop_net::emulator::{
    Blackout, Chance, DelayConfig, DelayDistribution, DeliveryOrder, LinkConfig, LinkEmulator,
    LossConfig, RateConfig, ReorderConfig,
};

#[path = "support/emulator.rs"]
mod support;
use support::{Delivery, distribution, drain_until, payload, run};

/// The lab's internet link: 100 ± 30 ms normal jitter, optionally 10 % bursty loss.
fn internet(order: DeliveryOrder, lossy: bool) -> LinkConfig {
    LinkConfig {
        delay: DelayConfig {
            mean_ms: 100.0,
            jitter_ms: 30.0,
            distribution: DelayDistribution::Normal,
            order,
            ..DelayConfig::default()
        },
        loss: if lossy {
            LossConfig::GilbertElliott {
                p: 0.027778,
                r: Some(0.25),
                one_minus_h: 1.0,
                one_minus_k: 0.0,
            }
        } else {
            LossConfig::None
        },
        ..LinkConfig::default()
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

#[test]
fn fifo_order_with_30ms_jitter_never_reorders_and_delivery_times_never_decrease() {
    const N: u64 = 200_000;
    let mut link = LinkEmulator::new(internet(DeliveryOrder::Fifo, true), 7).unwrap();
    let d = run(&mut link, N, Duration::from_millis(1), 8);
    let s = link.stats();
    assert_eq!(s.reordered, 0);
    assert!(
        d.windows(2)
            .all(|w| w[0].index < w[1].index && w[0].at <= w[1].at),
        "out of order or time going back"
    );
    // Losses and deliveries are those of the jitter order with the same seed.
    let mut jitter = LinkEmulator::new(internet(DeliveryOrder::Jitter, true), 7).unwrap();
    let dj = run(&mut jitter, N, Duration::from_millis(1), 8);
    assert!(
        jitter.stats().reordered > N / 2,
        "{}",
        jitter.stats().reordered
    );
    assert_eq!(s.lost, jitter.stats().lost);
    assert_eq!(d.len(), dj.len());
    assert!(s.lost.burst > N / 20, "loss on: {:?}", s.lost);
}

/// The property: in FIFO order each datagram's delay is its own draw raised to what
/// the queue ahead of it imposes, never lowered. So, for the same seed, each
/// datagram arrives no earlier than in jitter order; every quantile of the delay is
/// at least jitter order's; the maximum is the same (a datagram's FIFO delay is
/// `max over k ≤ n of (t_k + D_k) − t_n ≤ max D`, and the largest draw itself is
/// reached); the mean grows. The first datagram has nothing ahead and keeps its draw. When datagrams are further apart than the whole
/// jitter range nothing is held back and every delivery is identical.
#[test]
fn fifo_never_shortens_a_delay_so_quantiles_stay_or_rise_max_is_kept_and_the_mean_grows() {
    const N: u64 = 100_000;
    let dt = Duration::from_millis(1);
    let mut jl = LinkEmulator::new(internet(DeliveryOrder::Jitter, false), 3).unwrap();
    let mut fl = LinkEmulator::new(internet(DeliveryOrder::Fifo, false), 3).unwrap();
    let mut dj = run(&mut jl, N, dt, 8);
    let mut df = run(&mut fl, N, dt, 8);
    dj.sort_by_key(|d| d.index);
    df.sort_by_key(|d| d.index);
    assert_eq!(dj.len(), N as usize);
    assert_eq!(df.len(), N as usize);
    for (j, f) in dj.iter().zip(&df) {
        assert_eq!(j.index, f.index);
        assert!(f.at >= j.at, "datagram {} sped up by fifo", j.index);
    }
    // Datagram 0 has nothing ahead of it.
    assert_eq!(dj[0].at, df[0].at);
    let (hj, hf) = (&jl.stats().delay, &fl.stats().delay);
    for q in [
        0.0, 0.001, 0.01, 0.1, 0.25, 0.5, 0.75, 0.9, 0.99, 0.999, 1.0,
    ] {
        let (a, b) = (hj.quantile(q).unwrap(), hf.quantile(q).unwrap());
        eprintln!("q {q}: jitter {:.2} ms, fifo {:.2} ms", ms(a), ms(b));
        assert!(b >= a, "quantile {q}: fifo {b:?} < jitter {a:?}");
    }
    let max_delay = |d: &[Delivery]| d.iter().map(|x| x.at - dt * x.index as u32).max().unwrap();
    assert_eq!(max_delay(&dj), max_delay(&df));
    let (mj, mf) = (hj.mean().unwrap(), hf.mean().unwrap());
    eprintln!("mean: jitter {:.2} ms, fifo {:.2} ms", ms(mj), ms(mf));
    assert!((ms(mj) - 100.0).abs() < 1.0, "jitter mean {mj:?}");
    assert!(mf > mj + Duration::from_millis(10), "fifo mean {mf:?}");

    // Spacing 11 ms > the 10 ms range of ±5 ms uniform jitter: nothing waits.
    let spaced = |order| LinkConfig {
        delay: DelayConfig {
            mean_ms: 20.0,
            jitter_ms: 5.0,
            distribution: DelayDistribution::Uniform,
            order,
            ..DelayConfig::default()
        },
        ..LinkConfig::default()
    };
    let mut jl = LinkEmulator::new(spaced(DeliveryOrder::Jitter), 5).unwrap();
    let mut fl = LinkEmulator::new(spaced(DeliveryOrder::Fifo), 5).unwrap();
    let dt = Duration::from_millis(11);
    let (dj, df) = (run(&mut jl, 20_000, dt, 8), run(&mut fl, 20_000, dt, 8));
    assert_eq!(dj, df);
    assert_eq!(jl.stats(), fl.stats());
}

#[test]
fn jitter_order_is_the_default_and_still_reorders_as_before() {
    assert_eq!(DelayConfig::default().order, DeliveryOrder::Jitter);
    let omitted: LinkConfig = serde_json::from_str(
        r#"{ "delay": { "mean_ms": 100, "jitter_ms": 30, "distribution": "normal" } }"#,
    )
    .unwrap();
    let explicit: LinkConfig = serde_json::from_str(
        r#"{ "delay": { "mean_ms": 100, "jitter_ms": 30, "distribution": "normal", "order": "jitter" } }"#,
    )
    .unwrap();
    assert_eq!(omitted, explicit);
    assert_eq!(omitted, internet(DeliveryOrder::Jitter, false));
    let mut a = LinkEmulator::new(omitted, 1).unwrap();
    let mut b = LinkEmulator::new(internet(DeliveryOrder::Jitter, false), 1).unwrap();
    let (da, db) = (
        run(&mut a, 50_000, Duration::from_millis(1), 8),
        run(&mut b, 50_000, Duration::from_millis(1), 8),
    );
    assert_eq!(da, db);
    // Pinned figures of the jitter order (seed 1, 50 000 datagrams 1 ms apart): any
    // change to the default behaviour changes them.
    let s = a.stats();
    assert_eq!(s.delivered, 50_000);
    assert_eq!(s.reordered, PINNED_REORDERED);
    assert_eq!(
        s.delay.mean().unwrap().as_nanos(),
        PINNED_MEAN_NS,
        "mean delay"
    );
}

const PINNED_REORDERED: u64 = 46_545;
const PINNED_MEAN_NS: u128 = 99_940_282;

prop_compose! {
    /// Settings with every impairment, in jitter order, with room for all traffic
    /// in flight (so the queue capacity never drops, in either order).
    fn config()(
        mean_ms in 0.0..300.0f64,
        jitter_frac in 0.0..1.0f64,
        correlation in 0.0..0.9f64,
        distribution in distribution(),
        loss_p in 0.0..0.5f64,
        bursty in any::<bool>(),
        dup in 0.0..0.3f64,
        corrupt in 0.0..0.3f64,
        reorder in prop_oneof![Just(0.0), 0.0..0.5f64],
        gap in 1u32..5,
        rate in prop::option::of(1e4..1e7f64),
        blackout in prop::option::of((0.0..0.3f64, 0.001..0.1f64)),
    ) -> LinkConfig {
        LinkConfig {
            delay: DelayConfig {
                mean_ms,
                jitter_ms: mean_ms * jitter_frac,
                correlation,
                distribution,
                order: DeliveryOrder::Jitter,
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
            queue_capacity: 4096,
            ..LinkConfig::default()
        }
    }
}

/// Sends `(time, len)` pairs (times may go back), polling at each send time, then
/// drains; returns the deliveries in delivery order.
fn run_sends(link: &mut LinkEmulator, sends: &[(u64, usize)]) -> Vec<Delivery> {
    let mut out = Vec::new();
    for (i, &(t_ns, len)) in sends.iter().enumerate() {
        let t = Duration::from_nanos(t_ns);
        drain_until(link, Some(t), &mut out);
        link.send(t, &payload(i as u64, len));
    }
    drain_until(link, None, &mut out);
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// FIFO order only retimes: for the same settings and seed it loses, duplicates
    /// and corrupts exactly what jitter order does, so the multiset of delivered
    /// (index, payload) is the same; without `reorder` nothing comes out of order.
    #[test]
    fn fifo_order_delivers_exactly_what_jitter_order_does_only_retimed(
        cfg in config(),
        seed in any::<u64>(),
        monotonic in any::<bool>(),
        sends in prop::collection::vec((0u64..500_000_000, 0usize..1600), 1..600),
    ) {
        let mut sends = sends;
        if monotonic {
            sends.sort_unstable();
        }
        let fifo_cfg = LinkConfig {
            delay: DelayConfig { order: DeliveryOrder::Fifo, ..cfg.delay.clone() },
            ..cfg.clone()
        };
        let mut j = LinkEmulator::new(cfg.clone(), seed).unwrap();
        let mut f = LinkEmulator::new(fifo_cfg, seed).unwrap();
        let mut dj = run_sends(&mut j, &sends);
        let mut df = run_sends(&mut f, &sends);
        let (sj, sf) = (j.stats(), f.stats());
        prop_assert_eq!(sj.sent, sf.sent);
        prop_assert_eq!(sj.lost, sf.lost);
        prop_assert_eq!(sj.duplicated, sf.duplicated);
        prop_assert_eq!(sj.corrupted, sf.corrupted);
        prop_assert_eq!(sj.delivered, sf.delivered);
        prop_assert_eq!(sf.sent + sf.duplicated, sf.delivered + sf.lost.total());
        if cfg.reorder.probability == 0.0 {
            prop_assert_eq!(sf.reordered, 0);
            prop_assert!(df.windows(2).all(|w| w[0].at <= w[1].at));
            // (A corrupted copy may carry a flipped index.)
            if cfg.corrupt.probability == 0.0 {
                prop_assert!(df.windows(2).all(|w| w[0].index <= w[1].index));
            }
        }
        let key = |d: &Delivery| (d.index, d.bytes.clone());
        dj.sort_by_key(key);
        df.sort_by_key(key);
        let strip = |d: Vec<Delivery>| d.into_iter().map(|x| (x.index, x.bytes)).collect::<Vec<_>>();
        prop_assert_eq!(strip(dj), strip(df));
    }
}
