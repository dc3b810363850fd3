//! The link emulator's statistics match its settings over large seeded samples, and
//! its deterministic behaviours (constant delay, blackouts, trace replay, reorder
//! gap, FIFO order, rate limit) hold exactly.

use std::time::Duration;

use teleop_net::emulator::{
    Blackout, Chance, DelayConfig, DelayDistribution, DeliveryOrder, LinkConfig, LinkEmulator,
    LossConfig, RateConfig, ReorderConfig, TraceConfig, TraceEnd,
};

#[path = "support/emulator.rs"]
mod support;
use support::{Delivery, drain_until, payload, run};

fn with_loss(loss: LossConfig) -> LinkConfig {
    LinkConfig {
        loss,
        ..LinkConfig::default()
    }
}

fn lost_flags(n: u64, deliveries: &[Delivery]) -> Vec<bool> {
    let mut lost = vec![true; n as usize];
    for d in deliveries {
        lost[d.index as usize] = false;
    }
    lost
}

#[test]
fn bernoulli_loss_rate_is_within_one_percent_absolute_over_200k_packets() {
    const N: u64 = 200_000;
    for (p, seed) in [(0.01, 1), (0.1, 2), (0.3, 3), (0.5, 4)] {
        let mut link = LinkEmulator::new(
            with_loss(LossConfig::Bernoulli {
                p,
                correlation: 0.0,
            }),
            seed,
        )
        .unwrap();
        let d = run(&mut link, N, Duration::from_micros(100), 20);
        let rate = 1.0 - d.len() as f64 / N as f64;
        assert!((rate - p).abs() < 0.01, "p {p}: measured {rate}");
        assert_eq!(link.stats().lost.random, N - d.len() as u64);
        assert!((link.stats().loss_rate() - rate).abs() < 1e-12);
    }
}

/// Mean length of runs of consecutive losses.
fn mean_burst(lost: &[bool]) -> f64 {
    let (mut bursts, mut losses, mut prev) = (0u64, 0u64, false);
    for &l in lost {
        if l {
            losses += 1;
            if !prev {
                bursts += 1;
            }
        }
        prev = l;
    }
    losses as f64 / bursts as f64
}

#[test]
fn gilbert_elliott_burst_length_and_stationary_loss_match_theory_within_3_percent() {
    const N: u64 = 1_000_000;
    // Simple Gilbert (1−h = 1, 1−k = 0): loss rate p/(p+r), bursts of mean 1/r.
    for (p, r, seed) in [(0.02, 0.25, 11), (0.05, 0.5, 12), (0.01, 0.1, 13)] {
        let cfg = with_loss(LossConfig::GilbertElliott {
            p,
            r: Some(r),
            one_minus_h: 1.0,
            one_minus_k: 0.0,
        });
        let mut link = LinkEmulator::new(cfg, seed).unwrap();
        let d = run(&mut link, N, Duration::from_micros(10), 8);
        let lost = lost_flags(N, &d);
        let rate = 1.0 - d.len() as f64 / N as f64;
        let want_rate = p / (p + r);
        assert!(
            ((rate - want_rate) / want_rate).abs() < 0.03,
            "p {p} r {r}: rate {rate} vs {want_rate}"
        );
        let burst = mean_burst(&lost);
        assert!(
            ((burst - 1.0 / r) * r).abs() < 0.03,
            "p {p} r {r}: burst {burst} vs {}",
            1.0 / r
        );
        assert_eq!(link.stats().lost.burst, N - d.len() as u64);
        assert_eq!(link.stats().lost.random, 0);
    }
    // Full Gilbert–Elliott: loss rate π_G(1−k) + π_B(1−h).
    let cfg = LossConfig::GilbertElliott {
        p: 0.05,
        r: Some(0.3),
        one_minus_h: 0.7,
        one_minus_k: 0.02,
    };
    let want = cfg.stationary_loss_rate();
    let pi_b: f64 = 0.05 / 0.35;
    assert!((want - ((1.0 - pi_b) * 0.02 + pi_b * 0.7)).abs() < 1e-12);
    let mut link = LinkEmulator::new(with_loss(cfg), 14).unwrap();
    let d = run(&mut link, N, Duration::from_micros(10), 8);
    let rate = 1.0 - d.len() as f64 / N as f64;
    assert!(((rate - want) / want).abs() < 0.03, "rate {rate} vs {want}");
    assert!(link.stats().lost.random > 0 && link.stats().lost.burst > 0);
}

/// Φ⁻¹(q) for the quantiles used below (tabulated values).
const QUANTILES: [(f64, f64); 7] = [
    (0.01, -2.326_347_874),
    (0.1, -1.281_551_566),
    (0.25, -0.674_489_750),
    (0.5, 0.0),
    (0.75, 0.674_489_750),
    (0.9, 1.281_551_566),
    (0.95, 1.644_853_627),
];

/// Standardized quantile `Y(q, Φ⁻¹(q))` of a jitter distribution.
type UnitQuantile = fn(f64, f64) -> f64;

fn pareto_unit(q: f64) -> f64 {
    4.0 / 3.0 * ((1.0 - q).powf(-1.0 / 3.0) - 1.5)
}

/// Sample quantiles of 200 k delays are within 1 % (relative, histogram buckets and
/// sampling) + 0.03 σ (sampling) of the distribution's quantiles.
#[test]
fn delay_quantiles_match_uniform_normal_pareto_and_pareto_normal_distributions() {
    const N: u64 = 200_000;
    let (mu, sigma) = (100.0, 20.0);
    let cases: [(DelayDistribution, UnitQuantile); 4] = [
        (DelayDistribution::Uniform, |q, _z| 2.0 * q - 1.0),
        (DelayDistribution::Normal, |_q, z| z),
        (DelayDistribution::Pareto, |q, _z| pareto_unit(q)),
        (DelayDistribution::ParetoNormal, |q, z| {
            0.25 * z + 0.75 * pareto_unit(q)
        }),
    ];
    for (seed, (dist, unit)) in cases.into_iter().enumerate() {
        let cfg = LinkConfig {
            delay: DelayConfig {
                mean_ms: mu,
                jitter_ms: sigma,
                distribution: dist,
                ..DelayConfig::default()
            },
            queue_capacity: 8192,
            ..LinkConfig::default()
        };
        let mut link = LinkEmulator::new(cfg, 100 + seed as u64).unwrap();
        let d = run(&mut link, N, Duration::from_micros(50), 8);
        assert_eq!(d.len() as u64, N);
        let h = &link.stats().delay;
        assert_eq!(h.count(), N);
        for (q, z) in QUANTILES {
            let want = mu + sigma * unit(q, z);
            let got = h.quantile(q).unwrap().as_secs_f64() * 1e3;
            let tol = 0.01 * want + 0.03 * sigma;
            assert!(
                (got - want).abs() < tol,
                "{dist:?} q {q}: {got} ms vs {want} ms (±{tol})"
            );
        }
    }
}

#[test]
fn normal_delay_mean_and_spread_match_settings_within_one_percent() {
    const N: u64 = 200_000;
    let cfg = LinkConfig {
        delay: DelayConfig {
            mean_ms: 50.0,
            jitter_ms: 10.0,
            distribution: DelayDistribution::Normal,
            ..DelayConfig::default()
        },
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 5).unwrap();
    let mut sends = Vec::new();
    let mut out = Vec::new();
    for i in 0..N {
        let t = Duration::from_micros(100) * i as u32;
        drain_until(&mut link, Some(t), &mut out);
        link.send(t, &payload(i, 8));
        sends.push(t);
    }
    drain_until(&mut link, None, &mut out);
    let delays: Vec<f64> = out
        .iter()
        .map(|d| (d.at - sends[d.index as usize]).as_secs_f64() * 1e3)
        .collect();
    let mean = delays.iter().sum::<f64>() / N as f64;
    let sd = (delays.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / N as f64).sqrt();
    assert!((mean - 50.0).abs() < 0.5, "mean {mean}");
    assert!((sd - 10.0).abs() < 0.1, "sd {sd}");
    let hist_mean = link.stats().delay.mean().unwrap().as_secs_f64() * 1e3;
    assert!(
        (hist_mean - mean).abs() < 1e-3,
        "histogram mean {hist_mean} vs {mean}"
    );
}

#[test]
fn constant_delay_delivers_exactly_at_send_plus_delay() {
    let cfg = LinkConfig {
        delay: DelayConfig {
            mean_ms: 37.5,
            ..DelayConfig::default()
        },
        queue_capacity: 16_384,
        ..LinkConfig::default()
    };
    let delay = Duration::from_micros(37_500);
    let mut probe = LinkEmulator::new(cfg.clone(), 9).unwrap();
    let mut buf = [0u8; 64];
    probe.send(Duration::from_nanos(5), b"x");
    assert_eq!(
        probe.next_event(Duration::from_nanos(5)),
        Some(delay + Duration::from_nanos(5))
    );
    // Asked later than the due time, the event is now.
    let late = delay + Duration::from_millis(1);
    assert_eq!(probe.next_event(late), Some(late));
    assert_eq!(probe.poll(delay + Duration::from_nanos(4), &mut buf), None);
    assert_eq!(
        probe.poll(delay + Duration::from_nanos(5), &mut buf),
        Some(1)
    );
    let mut sends = Vec::new();
    let mut link = LinkEmulator::new(cfg, 9).unwrap();
    let mut t = Duration::ZERO;
    for i in 0..10_000u64 {
        t += Duration::from_nanos(1 + (i * 7919) % 3_000_000);
        sends.push(t);
        link.send(t, &payload(i, 16));
    }
    let mut out = Vec::new();
    drain_until(&mut link, None, &mut out);
    assert_eq!(out.len(), 10_000);
    for (k, d) in out.iter().enumerate() {
        assert_eq!(d.index, k as u64, "constant delay keeps order");
        assert_eq!(d.at, sends[k] + delay, "datagram {k}");
        assert_eq!(d.bytes, payload(k as u64, 16));
    }
    assert_eq!(link.stats().delay.min(), Some(delay));
    assert_eq!(link.stats().delay.max(), Some(delay));
}

#[test]
fn rate_limit_throughput_matches_configured_rate_and_excess_is_tail_dropped() {
    // 1000-byte datagrams offered at 2 MB/s into a 1 MB/s link with a 50 kB queue.
    let rate = 1.0e6;
    let cfg = LinkConfig {
        delay: DelayConfig {
            mean_ms: 10.0,
            ..DelayConfig::default()
        },
        rate: Some(RateConfig {
            bytes_per_s: rate,
            queue_bytes: 50_000,
        }),
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 21).unwrap();
    let n = 20_000; // 10 s of offered load
    let d = run(&mut link, n, Duration::from_micros(500), 1000);
    let span = (d.last().unwrap().at - d.first().unwrap().at).as_secs_f64();
    let throughput = (d.len() - 1) as f64 * 1000.0 / span;
    assert!(
        ((throughput - rate) / rate).abs() < 0.005,
        "throughput {throughput} B/s"
    );
    // Back-to-back deliveries 1 ms apart once the queue is busy.
    for w in d[100..].windows(2) {
        assert_eq!(w[1].at - w[0].at, Duration::from_millis(1));
    }
    let s = link.stats();
    assert!(
        s.lost.queue_overflow > 9_000,
        "overflow {}",
        s.lost.queue_overflow
    );
    assert_eq!(s.sent, s.delivered + s.lost.total());
    // Queueing delay is bounded by the queue: 50 kB at 1 MB/s = 50 ms, + 10 ms path.
    assert!(s.delay.max().unwrap() <= Duration::from_millis(61));
}

#[test]
fn blackouts_lose_exactly_what_is_sent_inside_their_windows() {
    let cfg = LinkConfig {
        delay: DelayConfig {
            mean_ms: 5.0,
            ..DelayConfig::default()
        },
        blackouts: vec![
            Blackout {
                start_s: 1.0,
                end_s: 2.0,
            },
            Blackout {
                start_s: 3.5,
                end_s: 3.75,
            },
        ],
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 3).unwrap();
    let n = 5_000; // one per ms for 5 s
    let d = run(&mut link, n, Duration::from_millis(1), 8);
    let lost = lost_flags(n, &d);
    for (i, &l) in lost.iter().enumerate() {
        let inside = (1000..2000).contains(&i) || (3500..3750).contains(&i);
        assert_eq!(l, inside, "datagram {i} sent at {i} ms");
    }
    assert_eq!(link.stats().lost.blackout, 1250);
    assert_eq!(link.stats().lost.total(), 1250);
}

#[test]
fn duplication_and_corruption_rates_match_settings_and_corruption_flips_one_bit() {
    const N: u64 = 200_000;
    let cfg = LinkConfig {
        duplicate: Chance {
            probability: 0.05,
            correlation: 0.0,
        },
        corrupt: Chance {
            probability: 0.03,
            correlation: 0.0,
        },
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 77).unwrap();
    // All-zero payloads: every set bit on arrival is a flip.
    let zeros = [0u8; 64];
    let mut buf = [0u8; 1500];
    let (mut delivered, mut flipped_total) = (0u64, 0u64);
    for i in 0..N {
        let t = Duration::from_micros(20) * i as u32;
        link.send(t, &zeros);
        while let Some(n) = link.poll(t, &mut buf) {
            assert_eq!(n, 64);
            let flipped: u32 = buf[..n].iter().map(|b| b.count_ones()).sum();
            assert!(flipped <= 1, "datagram {i}: {flipped} bits flipped");
            flipped_total += u64::from(flipped);
            delivered += 1;
        }
    }
    let s = link.stats();
    let dup_rate = s.duplicated as f64 / N as f64;
    assert!((dup_rate - 0.05).abs() < 0.002, "duplication {dup_rate}");
    assert_eq!(delivered, N + s.duplicated);
    let corrupt_rate = s.corrupted as f64 / delivered as f64;
    assert!(
        (corrupt_rate - 0.03).abs() < 0.002,
        "corruption {corrupt_rate}"
    );
    assert_eq!(flipped_total, s.corrupted);
}

#[test]
fn per_packet_trace_replay_reproduces_the_trace_delays_and_losses() {
    let csv = "# recorded path\ndelay_ms,lost\n10,0\n12.5,0\n30,1\n11,0\n0.25,false\n40,true\n";
    let rows = [
        (10.0, false),
        (12.5, false),
        (30.0, true),
        (11.0, false),
        (0.25, false),
        (40.0, true),
    ];
    for end in [TraceEnd::Loop, TraceEnd::Hold] {
        let cfg = LinkConfig {
            trace: Some(TraceConfig::inline(csv, end)),
            ..LinkConfig::default()
        };
        let mut link = LinkEmulator::new(cfg, 1).unwrap();
        let n = 60u64;
        let dt = Duration::from_millis(100); // larger than any delay: no overtaking
        let d = run(&mut link, n, dt, 8);
        let lost = lost_flags(n, &d);
        for (i, &l) in lost.iter().enumerate() {
            let row = match end {
                TraceEnd::Loop => i % rows.len(),
                TraceEnd::Hold => i.min(rows.len() - 1),
            };
            assert_eq!(l, rows[row].1, "{end:?} datagram {i}");
        }
        for x in &d {
            let i = x.index as usize;
            let row = if end == TraceEnd::Loop {
                i % rows.len()
            } else {
                i.min(rows.len() - 1)
            };
            let want = dt * i as u32 + Duration::from_nanos((rows[row].0 * 1e6) as u64);
            assert_eq!(x.at, want, "{end:?} datagram {i}");
        }
        assert_eq!(
            link.stats().lost.trace,
            lost.iter().filter(|&&l| l).count() as u64
        );
    }
}

#[test]
fn shipped_time_indexed_trace_file_replays_its_rows_by_send_time() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("traces/handover.csv");
    let cfg = LinkConfig {
        trace: Some(TraceConfig {
            path: Some(path),
            csv: None,
            end: TraceEnd::Hold,
        }),
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 1).unwrap();
    // Datagrams every 10 ms for 12 s; the file: 40 ms until 4 s, outage [4, 4.5),
    // 120 ms until 6 s, then 45 ms (held).
    let d = run(&mut link, 1200, Duration::from_millis(10), 8);
    let lost = lost_flags(1200, &d);
    for (i, &l) in lost.iter().enumerate() {
        assert_eq!(l, (400..450).contains(&i), "datagram {i}");
    }
    for x in &d {
        let t = x.index * 10;
        let delay = match t {
            0..4000 => 40,
            4500..6000 => 120,
            _ => 45,
        };
        assert_eq!(
            x.at,
            Duration::from_millis(t + delay),
            "datagram {}",
            x.index
        );
    }
}

fn jittery(order: DeliveryOrder) -> LinkConfig {
    LinkConfig {
        delay: DelayConfig {
            mean_ms: 50.0,
            jitter_ms: 20.0,
            distribution: DelayDistribution::Normal,
            order,
            ..DelayConfig::default()
        },
        ..LinkConfig::default()
    }
}

#[test]
fn jitter_reorders_by_default_and_fifo_order_never_does() {
    let mut link = LinkEmulator::new(jittery(DeliveryOrder::Jitter), 4).unwrap();
    let d = run(&mut link, 20_000, Duration::from_millis(1), 8);
    assert!(
        link.stats().reordered > 1000,
        "reordered {}",
        link.stats().reordered
    );
    let measured = d
        .iter()
        .scan(None, |max: &mut Option<u64>, x| {
            let late = max.is_some_and(|m| x.index < m);
            *max = Some(max.map_or(x.index, |m| m.max(x.index)));
            Some(late)
        })
        .filter(|&l| l)
        .count() as u64;
    assert_eq!(measured, link.stats().reordered);

    let mut link = LinkEmulator::new(jittery(DeliveryOrder::Fifo), 4).unwrap();
    let d = run(&mut link, 20_000, Duration::from_millis(1), 8);
    assert_eq!(link.stats().reordered, 0);
    assert!(
        d.windows(2)
            .all(|w| w[0].index < w[1].index && w[0].at <= w[1].at)
    );
}

#[test]
fn netem_reorder_gap_sends_every_gapth_datagram_immediately_at_probability_one() {
    let cfg = LinkConfig {
        delay: DelayConfig {
            mean_ms: 10.0,
            ..DelayConfig::default()
        },
        reorder: ReorderConfig {
            probability: 1.0,
            correlation: 0.0,
            gap: 3,
        },
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 8).unwrap();
    let dt = Duration::from_millis(1);
    let d = run(&mut link, 300, dt, 8);
    for x in &d {
        let sent = dt * x.index as u32;
        let immediate = x.index % 3 == 2;
        let want = if immediate {
            sent
        } else {
            sent + Duration::from_millis(10)
        };
        assert_eq!(x.at, want, "datagram {}", x.index);
    }
    assert!(
        link.stats().reordered >= 90,
        "reordered {}",
        link.stats().reordered
    );
}

#[test]
fn reorder_probability_sends_that_share_immediately() {
    let cfg = LinkConfig {
        delay: DelayConfig {
            mean_ms: 10.0,
            ..DelayConfig::default()
        },
        reorder: ReorderConfig {
            probability: 0.25,
            correlation: 0.0,
            gap: 1,
        },
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 8).unwrap();
    let n = 100_000;
    let dt = Duration::from_micros(100);
    let d = run(&mut link, n, dt, 8);
    let immediate = d.iter().filter(|x| x.at == dt * x.index as u32).count() as f64;
    assert!(
        (immediate / n as f64 - 0.25).abs() < 0.01,
        "immediate share {}",
        immediate / n as f64
    );
}

fn fingerprint(seed: u64) -> (Vec<Delivery>, u64) {
    let mut cfg = LinkConfig::profile("lossy-ci").unwrap();
    cfg.rate = Some(RateConfig {
        bytes_per_s: 2.0e6,
        queue_bytes: 20_000,
    });
    let mut link = LinkEmulator::new(cfg, seed).unwrap();
    let d = run(&mut link, 20_000, Duration::from_micros(300), 100);
    (d, link.stats().lost.total())
}

#[test]
fn same_seed_gives_identical_deliveries_and_another_seed_does_not() {
    let (a, lost_a) = fingerprint(42);
    let (b, lost_b) = fingerprint(42);
    assert_eq!(a, b);
    assert_eq!(lost_a, lost_b);
    let (c, _) = fingerprint(43);
    assert_ne!(a, c);
}

#[test]
fn counters_balance_and_delays_are_bounded_under_every_profile() {
    for name in teleop_net::emulator::PROFILE_NAMES {
        let mut cfg = LinkConfig::profile(name).unwrap();
        cfg.queue_capacity = 64; // force in-flight overflow on the long paths
        let mut link = LinkEmulator::new(cfg, 5).unwrap();
        let n = 20_000u64;
        let mut out = Vec::new();
        for i in 0..n {
            let t = Duration::from_micros(250) * i as u32;
            drain_until(&mut link, Some(t), &mut out);
            link.send(t, &payload(i, 200));
            let s = link.stats();
            assert_eq!(
                s.sent + s.duplicated,
                s.delivered + s.lost.total() + link.in_flight() as u64,
                "{name} after {i}"
            );
        }
        drain_until(&mut link, None, &mut out);
        let s = link.stats();
        assert_eq!(
            s.sent + s.duplicated,
            s.delivered + s.lost.total(),
            "{name}"
        );
        assert_eq!(s.delivered, out.len() as u64);
        assert!(
            s.delay.max().unwrap_or_default() < Duration::from_secs(2),
            "{name}"
        );
    }
}

#[test]
fn oversize_datagrams_are_dropped_and_counted() {
    let cfg = LinkConfig {
        max_datagram: 100,
        ..LinkConfig::default()
    };
    let mut link = LinkEmulator::new(cfg, 0).unwrap();
    link.send(Duration::ZERO, &[1u8; 100]);
    link.send(Duration::ZERO, &[1u8; 101]);
    link.send(Duration::ZERO, &[]);
    let mut buf = [0u8; 200];
    assert_eq!(link.poll(Duration::ZERO, &mut buf), Some(100));
    assert_eq!(link.poll(Duration::ZERO, &mut buf), Some(0));
    assert_eq!(link.poll(Duration::ZERO, &mut buf), None);
    assert_eq!(link.stats().lost.oversize, 1);
    // A short buffer gets a prefix and the delivery is counted as truncated.
    link.send(Duration::ZERO, &[7u8; 50]);
    let mut small = [0u8; 10];
    assert_eq!(link.poll(Duration::ZERO, &mut small), Some(10));
    assert_eq!(small, [7u8; 10]);
    assert_eq!(link.stats().truncated, 1);
}

/// netem's correlated uniform `u_n = (1 − ρ)U_n + ρu_{n−1}` is an AR(1) process:
/// with uniform jitter (delay linear in u) the lag-1 autocorrelation of delays is ρ
/// and the standard deviation shrinks to σ/√3 · √((1 − ρ)/(1 + ρ)). Checked within
/// 0.02 (correlation) and 2 % (spread) over 200 k datagrams sent in order.
#[test]
fn delay_correlation_gives_netem_ar1_autocorrelation_and_spread() {
    const N: usize = 200_000;
    for (rho, seed) in [(0.0, 31), (0.25, 32), (0.75, 33)] {
        let cfg = LinkConfig {
            delay: DelayConfig {
                mean_ms: 100.0,
                jitter_ms: 30.0,
                correlation: rho,
                distribution: DelayDistribution::Uniform,
                order: DeliveryOrder::Jitter,
            },
            queue_capacity: N,
            ..LinkConfig::default()
        };
        let mut link = LinkEmulator::new(cfg, seed).unwrap();
        for i in 0..N as u64 {
            link.send(Duration::ZERO, &i.to_le_bytes());
        }
        let mut delays = vec![0.0f64; N];
        let mut buf = [0u8; 8];
        while let Some(e) = link.next_event(Duration::ZERO) {
            link.poll(e, &mut buf).unwrap();
            delays[u64::from_le_bytes(buf) as usize] = e.as_secs_f64() * 1e3;
        }
        let mean = delays.iter().sum::<f64>() / N as f64;
        let var = delays.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / N as f64;
        let lag1 = delays
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (N - 1) as f64
            / var;
        assert!(
            (lag1 - rho).abs() < 0.02,
            "ρ {rho}: lag-1 autocorrelation {lag1}"
        );
        let want_sd = 30.0 / 3f64.sqrt() * ((1.0 - rho) / (1.0 + rho)).sqrt();
        let sd = var.sqrt();
        assert!(
            ((sd - want_sd) / want_sd).abs() < 0.02,
            "ρ {rho}: sd {sd} vs {want_sd}"
        );
        assert!((mean - 100.0).abs() < 0.2, "ρ {rho}: mean {mean}");
    }
}
