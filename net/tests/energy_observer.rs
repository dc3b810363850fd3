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
/// bursty loss, reordering, duplication) and broadband burst signals: replacing a
/// missing sample by zero, the CSM and the wave integral keep S(k) ≥ −1e-9 at every
/// tick; holding the last sample does not, and exactly when it must not.
///
/// When it must break: the hold channel and the zero-on-missing channel see the same
/// deliveries (same links, seeds and packets) and differ only on ticks without a
/// fresh sample (lost, late, or overtaken by a newer one), where the hold outputs
/// the held value again. So at every tick S_hold(k) = S_zero(k) − H(k), with H(k)
/// the energy (T/2)·|held|² the holds have output so far: energy that entered the
/// channel once and left it again. S_zero(k) ≥ 0 is what the link has swallowed or
/// holds in flight, so the hold breaks passivity exactly in the runs where the
/// repeated energy H(k) outruns it at some tick. Asserted per run: the identity at
/// every tick, H > 0 (the hold did repeat energy in every run), and min S_hold < 0
/// if and only if H(k) > S_zero(k) at some tick, and then at the tick where
/// H − S_zero is largest. (Of the 16 seeded runs here, 15 break; in the other one,
/// `seed` 1 (links from `Rng::new(1001)`), little was lost (4.9 % and 0.03 % iid);
/// the holds repeated 273 J, but the lost packets and those that jitter made stale
/// swallowed 280 J, more than the repeats at every tick.)
#[test]
fn holding_last_sample_breaks_passivity_exactly_when_the_repeats_outrun_what_was_lost() {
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
        assert_eq!(zero.held_energy, 0.0);
        // The identity S_hold = S_zero − H at every tick (rounding: sums of ~300 J).
        let tol = 1e-9 * (1.0 + hold.energy_in);
        let mut outrun = (f64::NEG_INFINITY, 0usize);
        for (k, (&(s_hold, h), &(s_zero, _))) in hold.trace.iter().zip(&zero.trace).enumerate() {
            assert!(
                (s_hold - (s_zero - h)).abs() <= tol,
                "seed {seed} tick {}: S_hold {s_hold} ≠ S_zero {s_zero} − H {h}",
                k + 1
            );
            if h - s_zero > outrun.0 {
                outrun = (h - s_zero, k);
            }
        }
        assert!(
            hold.held_energy > 0.0,
            "seed {seed}: the hold never repeated energy ({links:?})"
        );
        let breaks = hold.min_s < -1e-9;
        assert_eq!(
            breaks,
            outrun.0 > 1e-9,
            "seed {seed}: min S_hold {} vs largest H − S_zero {} ({links:?})",
            hold.min_s,
            outrun.0
        );
        if breaks {
            broken += 1;
            assert!(hold.trace[outrun.1].0 < -1e-9, "seed {seed}");
        }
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
    // Not vacuous: the criterion did fire (15 of these 16 seeds).
    assert!(broken > 0, "hold-last broke passivity in no run");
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
