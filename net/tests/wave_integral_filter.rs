//! Wave-integral transmission with the energy filter (passivity notes §2).

mod common;

use common::{
    Channel, LinkConfig, N, Signal, TestLink, at, decode_sums, encode_sums, run_both_directions,
};
use proptest::prelude::*;
use std::time::Duration;
use teleop_core::rng::Rng;
use teleop_net::csm::PacketRejected;
use teleop_net::fixed::FixedSum;
use teleop_net::wave_integral::{
    WaveIntegralConfig, WaveIntegralConfigError, WaveIntegralReceiver, WaveIntegralSender,
};

#[test]
fn wave_integral_output_equals_input_when_lossless_in_order() {
    let cfg = WaveIntegralConfig::default();
    let mut tx = WaveIntegralSender::<N>::new(cfg).unwrap();
    let mut rx = WaveIntegralReceiver::<N>::new(cfg).unwrap();
    let mut net = TestLink::new(LinkConfig::constant(Duration::from_millis(25)), 1);
    let mut rng = Rng::new(4);
    let mut sig = Signal::random_sines(&mut rng);
    let (mut buf, mut rbuf) = (Vec::new(), [0u8; 256]);
    let mut ins = Vec::new();
    let mut worst: f64 = 0.0;
    for k in 1..=20_000u64 {
        let mut entered = [0.0; N];
        let p = tx.push(&sig.sample(k), Some(&mut entered));
        ins.push(entered);
        encode_sums(p.index, &p.u_sum, Some(&p.e_sum), &mut buf);
        net.send(at(k), &buf);
        while let Some(n) = net.poll(at(k), &mut rbuf) {
            let (i, a, b) = decode_sums(&rbuf[..n]);
            rx.on_packet(i, &a, &b).unwrap();
        }
        let out = rx.tick();
        if k > 25 {
            let want = ins[(k - 26) as usize];
            for d in 0..N {
                worst = worst.max((out[d] - want[d]).abs());
            }
        } else {
            assert_eq!(out, [0.0; N]);
        }
    }
    assert!(worst <= 1e-9, "largest |u_out − u_in| = {worst}");
}

#[test]
fn lost_packets_lose_nothing_but_time() {
    let cfg = WaveIntegralConfig::default();
    let mut tx = WaveIntegralSender::<N>::new(cfg).unwrap();
    let mut rx = WaveIntegralReceiver::<N>::new(cfg).unwrap();
    let mut total = 0.0;
    for k in 1..=100 {
        let u = [(k as f64 * 0.1).sin() + 1.2; N];
        let p = tx.push(&u, None);
        total += FixedSum::counts_to_value(FixedSum::quantize(u[0]).unwrap());
        if k % 10 == 0 {
            rx.on_packet(p.index, &p.u_sum, &p.e_sum).unwrap();
        }
    }
    let mut out = 0.0;
    for _ in 0..400 {
        out += rx.tick()[0];
    }
    assert!((out - total).abs() < 1e-6, "delivered {out} of {total}");
    assert!(rx.integral_error(0).abs() < 1e-6);
}

#[test]
fn smoothing_spreads_the_output_and_keeps_the_energy_bound() {
    let cfg = WaveIntegralConfig {
        tau_f: 0.02,
        ..WaveIntegralConfig::default()
    };
    let mut tx = WaveIntegralSender::<1>::new(cfg).unwrap();
    let mut rx = WaveIntegralReceiver::<1>::new(cfg).unwrap();
    // A single unit step lasting one tick: τ_f = 20 ticks spreads it.
    let p = tx.push(&[1.0], None);
    rx.on_packet(p.index, &p.u_sum, &p.e_sum).unwrap();
    let first = rx.tick()[0];
    assert!(first > 0.0 && first <= 1.0 / 20.0 + 1e-9, "u_o = {first}");
    let mut n = 1;
    while rx.tick()[0] > 0.0 && n < 10_000 {
        n += 1;
        assert!(rx.energy_margin_counts(0) >= 0);
    }
    assert!(n > 1);
}

#[test]
fn packets_whose_energy_decreased_are_rejected_and_counted() {
    let cfg = WaveIntegralConfig::default();
    let mut tx = WaveIntegralSender::<N>::new(cfg).unwrap();
    let mut rx = WaveIntegralReceiver::<N>::new(cfg).unwrap();
    let p = tx.push(&[1.0; N], None);
    rx.on_packet(p.index, &p.u_sum, &p.e_sum).unwrap();
    let mut forged = tx.push(&[1.0; N], None);
    forged.e_sum[3] = FixedSum(p.e_sum[3].0 - 5);
    assert!(matches!(
        rx.on_packet(forged.index, &forged.u_sum, &forged.e_sum),
        Err(PacketRejected::EnergyDecreased {
            dof: 3,
            decrease: 5,
            ..
        })
    ));
    assert!(matches!(
        rx.on_packet(p.index, &p.u_sum, &p.e_sum),
        Err(PacketRejected::Stale { .. })
    ));
    assert_eq!((rx.accepted(), rx.stale(), rx.invalid()), (1, 1, 1));
    // Arbitrary sums never yield NaN nor break E_o ≤ E_d.
    let mut rng = Rng::new(3);
    for k in 0..2000u64 {
        let mut a = [FixedSum::default(); N];
        let mut b = *rx.e_received_sums();
        for d in 0..N {
            a[d] = FixedSum(rng.next_u64() as i64);
            b[d].add_counts((rng.next_u64() >> 20) as i64);
        }
        let _ = rx.on_packet(10 + k, &a, &b);
        assert!(rx.tick().iter().all(|x| x.is_finite()));
        assert!((0..N).all(|d| rx.energy_margin_counts(d) >= 0));
    }
}

#[test]
fn config_loads_with_defaults_and_rejects_bad_values_by_name() {
    let c: WaveIntegralConfig = serde_json::from_str(r#"{"tau_f": 0.01}"#).unwrap();
    assert_eq!((c.sample_period, c.tau_f), (1e-3, 0.01));
    let e = WaveIntegralSender::<N>::new(WaveIntegralConfig { tau_f: -1.0, ..c }).unwrap_err();
    assert_eq!(e, WaveIntegralConfigError::TauF(-1.0));
    assert!(e.to_string().contains("-1"), "{e}");
    assert!(matches!(
        WaveIntegralConfig {
            sample_period: 0.0,
            ..c
        }
        .validate(),
        Err(WaveIntegralConfigError::SamplePeriod(_))
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// S(k) ≥ −1e-9 and E_out ≤ E_in at every tick, both directions.
    #[test]
    fn wave_integral_channel_never_generates_energy_and_never_spends_more_than_received(
        seed in any::<u64>(),
    ) {
        let mut rng = Rng::new(seed);
        let cfg = WaveIntegralConfig {
            tau_f: if rng.bernoulli(0.5) { 0.0 } else { 0.05 * rng.uniform() },
            ..WaveIntegralConfig::default()
        };
        let links = (LinkConfig::random(&mut rng), LinkConfig::random(&mut rng));
        let (mut sm, mut ss) = if rng.bernoulli(0.5) {
            (Signal::random_sines(&mut rng), Signal::random_sines(&mut rng))
        } else {
            (
                Signal::noise_bursts(8.0, 50 + rng.below(400), 50 + rng.below(900), seed),
                Signal::noise_bursts(8.0, 50 + rng.below(400), 50 + rng.below(900), !seed),
            )
        };
        let r = run_both_directions(
            Channel::WaveIntegral(cfg), links, (&mut sm, &mut ss), 8_000, 2_000, seed,
        );
        prop_assert!(r.energy_in > 0.0);
        prop_assert!(r.energy_bound_held, "E_out > E_in at some tick");
        prop_assert!(
            r.min_s >= -1e-9,
            "S = {} at tick {} with {:?} {:?}", r.min_s, r.min_at, cfg, links
        );
    }
}
