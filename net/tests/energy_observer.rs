//! The channel energy observer S(k), and the negative control: holding the last
//! sample on loss delivers energy twice and breaks passivity where the CSM and the
//! wave integral, over the same links and signals, do not.

mod common;

use common::{Channel, LinkConfig, Loss, N, Signal, run_both_directions};
use teleop_core::rng::Rng;
use teleop_net::csm::{CsmConfig, CsmReceiver, CsmSender};
use teleop_net::energy::{ChannelEnergy, PortEnergy};
use teleop_net::wave_integral::WaveIntegralConfig;

const T: f64 = common::T;

#[test]
fn constant_delay_keeps_s_equal_to_energy_in_flight() {
    // One direction through a d-tick FIFO: S(k) = (T/2) Σ_{k−d<j≤k} u(j)².
    let d = 37usize;
    let mut rng = Rng::new(8);
    let mut sig = Signal::random_sines(&mut rng);
    let mut master = PortEnergy::new(T);
    let mut slave = PortEnergy::new(T);
    let mut obs = ChannelEnergy::default();
    let mut line: Vec<[f64; N]> = vec![[0.0; N]; d];
    let mut hist: Vec<f64> = Vec::new();
    for k in 1..=5_000u64 {
        let u = sig.sample(k);
        line.push(u);
        let v = line.remove(0);
        master.record(&u, &[0.0; N]);
        slave.record(&[0.0; N], &v);
        let s = obs.observe(&master, &slave);
        hist.push(u.iter().map(|x| x * x).sum::<f64>());
        let from = hist.len().saturating_sub(d);
        let in_flight: f64 = 0.5 * T * hist[from..].iter().sum::<f64>();
        assert!(
            (s - in_flight).abs() < 1e-9,
            "tick {k}: S {s} vs {in_flight}"
        );
    }
    assert!(obs.min() >= 0.0);
}

#[test]
fn holding_last_sample_delivers_a_lost_stretch_twice_but_csm_does_not() {
    // A pulse of amplitude 3 then silence; packets 2..=5 are lost.
    let a = 3.0;
    let lost = |k: u64| (2..=5).contains(&k);
    // Plain stream, hold on loss: the pulse comes out five times.
    let (mut pm, mut ps) = (PortEnergy::new(T), PortEnergy::new(T));
    let mut held = 0.0;
    for k in 1..=10u64 {
        let u = if k == 1 { a } else { 0.0 };
        if !lost(k) {
            held = u;
        }
        pm.record(&[u], &[0.0]);
        ps.record(&[0.0], &[held]);
    }
    let s_hold = pm.net() + ps.net();
    assert!((s_hold - 0.5 * T * (a * a - 5.0 * a * a)).abs() < 1e-12);
    assert!(s_hold < 0.0);
    // CSM: the lost stretch is averaged, never repeated.
    let (mut pm, mut ps) = (PortEnergy::new(T), PortEnergy::new(T));
    let mut tx = CsmSender::<1>::new();
    let mut rx = CsmReceiver::<1>::new(CsmConfig::default()).unwrap();
    for k in 1..=10u64 {
        let u = if k == 1 { a } else { 0.0 };
        let p = tx.push(&[u], None);
        if !lost(k) {
            rx.on_packet(p.index, &p.sums).unwrap();
        }
        let v = rx.pull(k);
        pm.record(&[u], &[0.0]);
        ps.record(&[0.0], &v);
        assert!(pm.net() + ps.net() >= -1e-12);
    }
}

/// Over the same kind of random links (delay ≤ 500 ms, jitter, 10–50 % iid or
/// bursty loss, reordering, duplication) and broadband burst signals, holding the
/// last sample drives S(k) below zero in most runs; replacing a lost sample by zero,
/// the CSM and the wave integral never do.
#[test]
fn holding_last_sample_breaks_passivity_under_random_loss() {
    let runs = 16;
    let mut broken = 0;
    for seed in 0..runs {
        let mut rng = Rng::new(1000 + seed);
        let mut link = || {
            let mut l = LinkConfig::random(&mut rng);
            if matches!(l.loss, Loss::None) {
                l.loss = Loss::Iid(0.1);
            }
            l
        };
        let links = (link(), link());
        let signals = || {
            (
                Signal::noise_bursts(5.0, 100, 900, seed),
                Signal::noise_bursts(5.0, 100, 900, !seed),
            )
        };
        let ticks = 60_000;
        let drain = 1_000;
        let (mut a, mut b) = signals();
        let hold = run_both_directions(
            Channel::Plain { hold: true },
            links,
            (&mut a, &mut b),
            ticks,
            drain,
            seed,
        );
        if hold.min_s < -1e-9 {
            broken += 1;
        }
        let (mut a, mut b) = signals();
        let zero = run_both_directions(
            Channel::Plain { hold: false },
            links,
            (&mut a, &mut b),
            ticks,
            drain,
            seed,
        );
        assert!(
            zero.min_s >= -1e-9,
            "zero-on-loss S = {} ({links:?})",
            zero.min_s
        );
        let (mut a, mut b) = signals();
        let csm = run_both_directions(
            Channel::Csm(CsmConfig::default()),
            links,
            (&mut a, &mut b),
            ticks,
            drain,
            seed,
        );
        assert!(csm.min_s >= -1e-9, "CSM S = {} ({links:?})", csm.min_s);
        let (mut a, mut b) = signals();
        let wi = run_both_directions(
            Channel::WaveIntegral(WaveIntegralConfig::default()),
            links,
            (&mut a, &mut b),
            ticks,
            drain,
            seed,
        );
        assert!(
            wi.min_s >= -1e-9,
            "wave integral S = {} ({links:?})",
            wi.min_s
        );
    }
    eprintln!("hold-last broke passivity in {broken} of {runs} runs");
    assert!(
        broken * 4 >= runs * 3,
        "hold-last broke passivity in only {broken} of {runs} runs"
    );
}

#[test]
fn compensated_sums_keep_s_exact_over_long_runs() {
    // 10⁷ ticks of equal in and out energy: S must stay exactly 0 (a naive sum of
    // the difference would too; a naive in − out of two large totals would not).
    let mut m = PortEnergy::new(T);
    let mut s = PortEnergy::new(T);
    let mut rng = Rng::new(1);
    for _ in 0..1_000_000 {
        let u = 10.0 * rng.uniform();
        m.record(&[u], &[0.0]);
        s.record(&[0.0], &[u]);
    }
    assert!((m.net() + s.net()).abs() < 1e-9);
    assert!(m.into_channel() > 1000.0);
}
