//! No allocation per tick after construction: CSM sender + receiver, wave-integral
//! sender + receiver + energy filter, and the energy observer, under a counting
//! global allocator.

use teleop_core::rng::Rng;
use teleop_net::csm::{CsmConfig, CsmMode, CsmReceiver, CsmSender};
use teleop_net::energy::{ChannelEnergy, PortEnergy};
use teleop_net::wave_integral::{WaveIntegralConfig, WaveIntegralReceiver, WaveIntegralSender};

// The per-thread counting allocator of teleop-core's allocation tests: the test
// harness's own threads allocate on their own schedule and must not count.
#[path = "../../core/tests/common/mod.rs"]
mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn channel_ticks_allocate_nothing_after_construction() {
    let mut csm_tx = CsmSender::<6>::new();
    let mut receivers: Vec<CsmReceiver<6>> = [CsmMode::OnOff, CsmMode::Smooth, CsmMode::Fifo]
        .into_iter()
        .flat_map(|mode| {
            [false, true].map(|reservoir| {
                CsmReceiver::new(CsmConfig {
                    mode,
                    reservoir,
                    buffer_len: 64,
                    ..CsmConfig::default()
                })
                .unwrap()
            })
        })
        .collect();
    let wi_cfg = WaveIntegralConfig {
        tau_f: 0.01,
        ..WaveIntegralConfig::default()
    };
    let mut wi_tx = WaveIntegralSender::<6>::new(wi_cfg).unwrap();
    let mut wi_rx = WaveIntegralReceiver::<6>::new(wi_cfg).unwrap();
    let mut pm = PortEnergy::new(1e-3);
    let mut ps = PortEnergy::new(1e-3);
    let mut obs = ChannelEnergy::default();
    let mut rng = Rng::new(7);
    // Delayed, lossy, bursty delivery from a small fixed array (no queues).
    let mut held = [csm_tx.packet(); 8];
    let mut held_wi = [wi_tx.packet(); 8];
    let before = allocations() as u64;
    let mut sink = 0.0;
    for k in 1..=50_000u64 {
        let mut u = [0.0; 6];
        for x in u.iter_mut() {
            *x = 3.0 * (2.0 * rng.uniform() - 1.0);
        }
        let p = csm_tx.push(&u, None);
        let q = wi_tx.push(&u, None);
        held[(k % 8) as usize] = p;
        held_wi[(k % 8) as usize] = q;
        // Deliver a random held packet (old, new, or repeated) with probability 0.7.
        if rng.bernoulli(0.7) {
            let i = rng.below(8) as usize;
            for rx in receivers.iter_mut() {
                let _ = rx.on_packet(held[i].index, &held[i].sums);
            }
            let _ = wi_rx.on_packet(held_wi[i].index, &held_wi[i].u_sum, &held_wi[i].e_sum);
        }
        let mut v = [0.0; 6];
        for rx in receivers.iter_mut() {
            v = rx.pull(k);
        }
        let w = wi_rx.tick();
        pm.record(&u, &w);
        ps.record(&[0.0; 6], &v);
        sink += obs.observe(&pm, &ps);
    }
    let after = allocations() as u64;
    assert!(sink.is_finite());
    assert!(receivers.iter().all(|r| r.accepted() > 0));
    assert_eq!(after - before, 0, "allocations during 50 000 ticks");
}
