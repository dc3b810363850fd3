//! CSM integral, precision, packet-handling and configuration properties.

mod common;

use common::{LinkConfig, N, Signal, TestLink, at, decode_sums, encode_sums};
use proptest::prelude::*;
use std::time::Duration;
use teleop_core::rng::Rng;
use teleop_net::csm::{CsmConfig, CsmConfigError, CsmMode, CsmReceiver, CsmSender, PacketRejected};
use teleop_net::fixed::FixedSum;

fn fifo(buffer_len: usize) -> CsmConfig {
    CsmConfig {
        mode: CsmMode::Fifo,
        buffer_len,
        ..CsmConfig::default()
    }
}

/// Σ of the samples as they entered, per DOF; the receiver; inputs; outputs.
type OneDirection = ([f64; N], CsmReceiver<N>, Vec<[f64; N]>, Vec<[f64; N]>);

/// Runs one direction over `link`.
fn run_one_direction(
    cfg: CsmConfig,
    link: LinkConfig,
    ticks: u64,
    drain: u64,
    seed: u64,
) -> OneDirection {
    let mut rng = Rng::new(seed);
    let mut sig = Signal::random_sines(&mut rng);
    let mut tx = CsmSender::<N>::new();
    let mut rx = CsmReceiver::<N>::new(cfg).unwrap();
    let mut net = TestLink::new(link, seed ^ 1);
    let mut buf = Vec::new();
    let mut rbuf = [0u8; 128];
    let mut sum_in = [0.0; N];
    let mut ins = Vec::new();
    let mut outs = Vec::new();
    for k in 1..=ticks + drain {
        let u = if k <= ticks { sig.sample(k) } else { [0.0; N] };
        let mut entered = [0.0; N];
        let p = tx.push(&u, Some(&mut entered));
        for d in 0..N {
            sum_in[d] += entered[d];
        }
        ins.push(entered);
        encode_sums(p.index, &p.sums, None, &mut buf);
        net.send(at(k), &buf);
        while let Some(n) = net.poll(at(k), &mut rbuf) {
            let (i, s, _) = decode_sums(&rbuf[..n]);
            let _ = rx.on_packet(i, &s);
        }
        outs.push(rx.pull(k));
    }
    // After a drain, only pull until what is waiting has come out.
    let mut k = ticks + drain;
    while drain > 0 && rx.occupancy() > 0 && k < ticks + drain + (1 << 17) {
        k += 1;
        outs.push(rx.pull(k));
    }
    (sum_in, rx, ins, outs)
}

#[test]
fn lossless_in_order_csm_fifo_reproduces_input_delayed() {
    let delay = 40;
    let (sum_in, rx, ins, outs) = run_one_direction(
        fifo(200),
        LinkConfig::constant(Duration::from_millis(delay)),
        5_000,
        200,
        3,
    );
    for k in delay as usize..ins.len() {
        assert_eq!(outs[k], ins[k - delay as usize], "tick {k}");
    }
    let r = rx.report();
    for (d, s) in sum_in.iter().enumerate() {
        assert!((r.integral_out[d] - s).abs() < 1e-9, "DOF {d}");
        assert_eq!(r.drift[d], 0.0);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// The interpolator (1.14) keeps the integral to 1e-9 (in fact exactly, on the
    /// 2⁻³² grid) whatever the link loses, reorders or duplicates.
    #[test]
    fn interpolator_keeps_integral_under_loss_reordering_and_duplication(seed in any::<u64>()) {
        let mut rng = Rng::new(seed);
        let link = LinkConfig::random(&mut rng);
        let (sum_in, rx, _, _) = run_one_direction(fifo(1 << 16), link, 4_000, 1_500, seed);
        let r = rx.report();
        prop_assert_eq!(r.squeezes + r.merges, 0);
        prop_assert_eq!(r.occupancy, 0);
        for d in 0..N {
            // Everything up to the last accepted packet came out, exactly.
            prop_assert!((r.integral_out[d] - r.integral_in[d]).abs() < 1e-9);
            prop_assert_eq!(r.drift[d], 0.0);
        }
        // The drain's packets carry the full sums: all the input came out.
        for (out, s) in r.integral_out.iter().zip(&sum_in) {
            prop_assert!((out - s).abs() < 1e-9);
        }
    }
}

#[test]
fn compressor_and_expander_drift_is_measured_and_reservoir_reduces_it() {
    let mut rng = Rng::new(11);
    let mut link = LinkConfig::random(&mut rng);
    link.delay = Duration::from_millis(100);
    link.jitter = 0.5;
    link.loss = common::Loss::Iid(0.2);
    let plain = CsmConfig::default();
    let banked = CsmConfig {
        reservoir: true,
        ..CsmConfig::default()
    };
    let (_, rx_plain, _, _) = run_one_direction(plain, link, 10_000, 1_000, 5);
    let (_, rx_bank, _, _) = run_one_direction(banked, link, 10_000, 1_000, 5);
    let a = rx_plain.report();
    let b = rx_bank.report();
    assert!(
        a.compressions + a.expansions > 0,
        "the compander acted: {a:?}"
    );
    let da: f64 = a.drift.iter().map(|x| x.abs()).sum();
    let db: f64 = b.drift.iter().map(|x| x.abs()).sum();
    assert!(da > 1e-6, "(1.15)/(1.16) drift is visible: {da}");
    assert!(db < da, "reservoir drift {db} < plain drift {da}");
    // The drift identity: in − out − buffered.
    for d in 0..N {
        let id = a.integral_in[d] - a.integral_out[d] - a.buffered[d];
        assert!((id - a.drift[d]).abs() < 1e-6);
    }
}

#[test]
fn compander_steers_fill_to_target_and_reports_added_latency() {
    for mode in [CsmMode::OnOff, CsmMode::Smooth] {
        for reservoir in [false, true] {
            let cfg = CsmConfig {
                mode,
                reservoir,
                ..CsmConfig::default()
            };
            let link = LinkConfig::constant(Duration::from_millis(30));
            let (_, rx, _, _) = run_one_direction(cfg, link, 3_000, 0, 1);
            let r = rx.report();
            assert!(r.expansions > 0, "{mode:?}: the expander filled the buffer");
            assert!(
                (0.25..=0.75).contains(&r.fill),
                "{mode:?}: fill {} settles between the thresholds",
                r.fill
            );
            assert!((r.added_latency - r.occupancy as f64 * 1e-3).abs() < 1e-12);
            assert!(r.added_latency >= 0.04, "{mode:?}: ≈ 100 samples waiting");
        }
    }
}

#[test]
fn overflow_is_squeezed_or_merged_passively_and_counted() {
    for reservoir in [false, true] {
        let cfg = CsmConfig {
            buffer_len: 8,
            reservoir,
            ..CsmConfig::default()
        };
        let mut tx = CsmSender::<1>::new();
        let mut rx = CsmReceiver::<1>::new(cfg).unwrap();
        let mut rng = Rng::new(21);
        let mut e_in = 0.0;
        let mut e_out = 0.0;
        let mut k = 0;
        for burst in [100u64, 3, 50] {
            // `burst` samples, one packet at the end: t̃ = burst.
            for _ in 0..burst {
                let mut u = [0.0];
                tx.push(&[4.0 * rng.uniform() - 1.0], Some(&mut u));
                e_in += u[0] * u[0];
            }
            let p = tx.packet();
            rx.on_packet(p.index, &p.sums).unwrap();
            if burst == 100 {
                continue; // the next packet finds the buffer full
            }
            k += 1;
            let v = rx.pull(k)[0];
            e_out += v * v;
            assert!(e_out <= e_in + 1e-12, "energy out {e_out} > in {e_in}");
        }
        while rx.occupancy() > 0 {
            k += 1;
            let v = rx.pull(k)[0];
            e_out += v * v;
            assert!(e_out <= e_in + 1e-12, "energy out {e_out} > in {e_in}");
        }
        let r = rx.report();
        assert!(r.squeezes >= 2, "{r:?}");
        assert!(r.merges >= 1, "{r:?}");
        assert!(r.drift[0].abs() > 0.0, "squeezing costs integral");
    }
}

#[test]
fn stale_and_duplicate_packets_are_counted_and_never_delivered_twice() {
    let mut tx = CsmSender::<N>::new();
    let mut rx = CsmReceiver::<N>::new(fifo(64)).unwrap();
    let p1 = tx.push(&[1.0; N], None);
    let p2 = tx.push(&[2.0; N], None);
    assert!(rx.on_packet(p2.index, &p2.sums).is_ok());
    assert_eq!(
        rx.on_packet(p2.index, &p2.sums),
        Err(PacketRejected::Stale { index: 2, last: 2 })
    );
    assert!(rx.on_packet(p1.index, &p1.sums).is_err());
    assert_eq!((rx.accepted(), rx.stale()), (1, 2));
    // p2 covered two samples: averaged over two ticks, total 3 per DOF.
    let a = rx.pull(1);
    let b = rx.pull(2);
    let c = rx.pull(3);
    assert_eq!(a[0] + b[0], 3.0);
    assert_eq!(c, [0.0; N], "empty buffer outputs zero");
    assert_eq!(rx.report().empty_ticks, 1);
    assert_eq!(rx.report().ticks_since_packet, 2);
}

#[test]
fn non_finite_and_huge_inputs_never_produce_nan() {
    let mut tx = CsmSender::<N>::new();
    let mut rx = CsmReceiver::<N>::new(CsmConfig::default()).unwrap();
    let bad = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e300,
        -1e300,
        0.5,
    ];
    for k in 1..=50 {
        let p = tx.push(&bad, None);
        rx.on_packet(p.index, &p.sums).unwrap();
        let out = rx.pull(k);
        assert!(out.iter().all(|x| x.is_finite()));
    }
    assert_eq!(tx.refused(), 50);
    // Arbitrary sums (as a corrupt but CRC-passing packet might carry) stay finite.
    let mut rng = Rng::new(9);
    for k in 0..1000u64 {
        let mut s = [FixedSum::default(); N];
        for x in s.iter_mut() {
            *x = FixedSum(rng.next_u64() as i64);
        }
        let _ = rx.on_packet(100 + k * (1 + rng.below(1000)), &s);
        assert!(rx.pull(k).iter().all(|x| x.is_finite()));
    }
}

#[test]
fn config_loads_with_defaults_and_rejects_bad_values_by_name() {
    let c: CsmConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(c, CsmConfig::default());
    assert_eq!((c.low, c.target, c.high, c.factor), (0.25, 0.5, 0.75, 2));
    let c: CsmConfig =
        serde_json::from_str(r#"{"buffer_len": 500, "mode": "smooth", "reservoir": true}"#)
            .unwrap();
    assert_eq!(
        (c.buffer_len, c.mode, c.reservoir),
        (500, CsmMode::Smooth, true)
    );
    assert!(serde_json::from_str::<CsmConfig>(r#"{"bufer_len": 5}"#).is_err());

    let bad = CsmConfig {
        low: 0.6,
        ..CsmConfig::default()
    };
    let e = CsmReceiver::<N>::new(bad).unwrap_err();
    assert!(matches!(e, CsmConfigError::Thresholds { .. }));
    assert!(e.to_string().contains("low=0.6"), "{e}");
    let bad = CsmConfig {
        factor: 1,
        ..CsmConfig::default()
    };
    assert!(
        CsmReceiver::<N>::new(bad)
            .unwrap_err()
            .to_string()
            .contains("got 1")
    );
    let bad = CsmConfig {
        buffer_len: 0,
        ..CsmConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(CsmConfigError::BufferLen { got: 0, .. })
    ));
    let bad = CsmConfig {
        sample_period: f64::NAN,
        ..CsmConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(CsmConfigError::SamplePeriod(_))
    ));
    let bad = CsmConfig {
        high: f64::NAN,
        ..CsmConfig::default()
    };
    assert!(bad.validate().is_err());
}

/// 86.4 M samples (24 h at 1 kHz) on 6 DOF through the CSM sums: the sender's sums
/// equal the exact i128 sum of the quantized samples (mod 2⁶⁴), every difference the
/// subtractor forms is exact, and the receiver outputs exactly the integral sent.
/// Takes a few seconds in release.
#[test]
#[cfg_attr(debug_assertions, ignore = "86.4 M samples: run with --release")]
fn day_of_samples_through_csm_sums_loses_no_precision() {
    const TICKS: u64 = 86_400_000;
    let mut rng = Rng::new(2024);
    let mut tx = CsmSender::<N>::new();
    let mut rx = CsmReceiver::<N>::new(fifo(4096)).unwrap();
    let mut exact = [0i128; N];
    let mut naive = [0.0f64; N];
    let mut out_exact = [0i128; N];
    let mut pending = 0u64;
    let mut last = tx.packet();
    for k in 1..=TICKS {
        // A slowly varying bias plus noise: the running sum grows to ~1e8 (f64
        // would keep only ~1e-8 of resolution per step there).
        let mut u = [0.0; N];
        let bits = rng.next_u64();
        for (d, x) in u.iter_mut().enumerate() {
            // Noise of 10 random bits per DOF, scaled to ±0.5, plus a bias.
            let noise = ((bits >> (10 * d)) & 1023) as f64 * (1.0 / 1023.0) - 0.5;
            *x = 1.5 * (d as f64 - 2.5) + noise;
        }
        let mut entered = [0.0; N];
        let p = tx.push(&u, Some(&mut entered));
        for d in 0..N {
            // `entered` lies on the 2⁻³² grid: scaling is exact, no rounding.
            exact[d] += (entered[d] * teleop_net::fixed::SCALE) as i64 as i128;
            naive[d] += entered[d];
        }
        // Deliver every 7th packet (6 of 7 lost): gaps of 7 samples.
        pending += 1;
        if pending == 7 || k == TICKS {
            pending = 0;
            rx.on_packet(p.index, &p.sums).unwrap();
            last = p;
        }
        let o = rx.pull(k);
        for d in 0..N {
            out_exact[d] += (o[d] * teleop_net::fixed::SCALE) as i64 as i128;
        }
    }
    for _ in 0..8 {
        let o = rx.pull(0);
        for d in 0..N {
            out_exact[d] += FixedSum::quantize(o[d]).unwrap() as i128;
        }
    }
    assert_eq!(last.index, TICKS);
    let r = rx.report();
    for d in 0..N {
        assert_eq!(last.sums[d].0, exact[d] as i64, "sender sum, DOF {d}");
        assert_eq!(out_exact[d], exact[d], "receiver output integral, DOF {d}");
        assert_eq!(r.drift[d], 0.0);
    }
    // The point of fixed point: a plain f64 running sum of the same samples drifts.
    let worst = (0..N)
        .map(|d| (naive[d] - exact[d] as f64 * teleop_net::fixed::LSB).abs())
        .fold(0.0, f64::max);
    assert!(worst > 1e-9, "f64 running-sum error {worst}");
}
