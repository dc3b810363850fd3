//! Per-tick cost of the CSM and the wave-integral channel, 6 DOF: sender and
//! receiver of one direction, one packet per tick (steady state), plus the
//! energy observer.
//!
//! Each is measured twice: `…/wall` with criterion's wall clock, and `…/cpu` with
//! the thread's CPU clock (`CLOCK_THREAD_CPUTIME_ID`), which does not count the
//! time the thread waits for a core on a shared machine.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;
use teleop_net::csm::{CsmConfig, CsmMode, CsmReceiver, CsmSender};
use teleop_net::energy::{ChannelEnergy, PortEnergy};
use teleop_net::wave_integral::{WaveIntegralConfig, WaveIntegralReceiver, WaveIntegralSender};

/// CPU time consumed by this thread so far.
fn thread_cpu_time() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a constant.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Benchmarks `step` under `name/wall` and `name/cpu`.
fn both_clocks(c: &mut Criterion, name: &str, mut step: impl FnMut()) {
    c.bench_function(&format!("{name}/wall"), |b| b.iter(&mut step));
    c.bench_function(&format!("{name}/cpu"), |b| {
        b.iter_custom(|iters| {
            let start = thread_cpu_time();
            for _ in 0..iters {
                step();
            }
            thread_cpu_time() - start
        })
    });
}

fn wave(k: u64) -> [f64; 6] {
    let t = k as f64 * 1e-3;
    let mut u = [0.0; 6];
    for (d, x) in u.iter_mut().enumerate() {
        *x = (t * (1.0 + d as f64)).sin() * 3.0;
    }
    u
}

fn bench_csm(c: &mut Criterion) {
    let inputs: Vec<[f64; 6]> = (0..4096).map(wave).collect();
    for (name, mode, reservoir) in [
        ("csm_tick_6dof_on_off", CsmMode::OnOff, false),
        ("csm_tick_6dof_smooth_reservoir", CsmMode::Smooth, true),
    ] {
        let mut tx = CsmSender::<6>::new();
        let mut rx = CsmReceiver::<6>::new(CsmConfig {
            mode,
            reservoir,
            ..CsmConfig::default()
        })
        .unwrap();
        let mut k = 0u64;
        both_clocks(c, name, || {
            k += 1;
            let p = tx.push(black_box(&inputs[(k & 4095) as usize]), None);
            let _ = rx.on_packet(p.index, &p.sums);
            black_box(rx.pull(k));
        });
    }
}

fn bench_wave_integral(c: &mut Criterion) {
    let inputs: Vec<[f64; 6]> = (0..4096).map(wave).collect();
    let cfg = WaveIntegralConfig {
        tau_f: 0.005,
        ..WaveIntegralConfig::default()
    };
    let mut tx = WaveIntegralSender::<6>::new(cfg).unwrap();
    let mut rx = WaveIntegralReceiver::<6>::new(cfg).unwrap();
    let mut k = 0u64;
    both_clocks(c, "wave_integral_tick_6dof", || {
        k += 1;
        let p = tx.push(black_box(&inputs[(k & 4095) as usize]), None);
        let _ = rx.on_packet(p.index, &p.u_sum, &p.e_sum);
        black_box(rx.tick());
    });
}

fn bench_energy(c: &mut Criterion) {
    let mut pm = PortEnergy::new(1e-3);
    let mut ps = PortEnergy::new(1e-3);
    let mut obs = ChannelEnergy::default();
    let u = wave(17);
    let v = wave(5);
    both_clocks(c, "energy_observer_tick_6dof", || {
        pm.record(black_box(&u), black_box(&v));
        ps.record(black_box(&v), black_box(&u));
        black_box(obs.observe(&pm, &ps));
    });
}

criterion_group!(benches, bench_csm, bench_wave_integral, bench_energy);
criterion_main!(benches);
