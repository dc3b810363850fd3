//! The CSM channel never generates energy: S(k) ≥ −1e-9 at every tick, both
//! directions, for random links up to 500 ms delay, ±50 % jitter, 50 % loss (iid
//! and bursty), reordering and duplication, in every mode.

mod common;

use common::{Channel, LinkConfig, Signal, run_both_directions};
use proptest::prelude::*;
use teleop_core::rng::Rng;
use teleop_net::csm::{CsmConfig, CsmMode};

fn random_csm(rng: &mut Rng) -> CsmConfig {
    CsmConfig {
        buffer_len: 20 + rng.below(600) as usize,
        factor: 2 + rng.below(3) as usize,
        mode: match rng.below(3) {
            0 => CsmMode::OnOff,
            1 => CsmMode::Smooth,
            _ => CsmMode::Fifo,
        },
        reservoir: rng.bernoulli(0.5),
        ..CsmConfig::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn csm_channel_never_generates_energy_under_delay_jitter_loss_reordering(seed in any::<u64>()) {
        let mut rng = Rng::new(seed);
        let cfg = random_csm(&mut rng);
        let links = (LinkConfig::random(&mut rng), LinkConfig::random(&mut rng));
        let (mut sm, mut ss) = if rng.bernoulli(0.5) {
            (Signal::random_sines(&mut rng), Signal::random_sines(&mut rng))
        } else {
            (
                Signal::noise_bursts(8.0, 50 + rng.below(400), 50 + rng.below(900), seed),
                Signal::noise_bursts(8.0, 50 + rng.below(400), 50 + rng.below(900), !seed),
            )
        };
        let r = run_both_directions(Channel::Csm(cfg), links, (&mut sm, &mut ss), 8_000, 2_000, seed);
        prop_assert!(r.energy_in > 0.0);
        prop_assert!(
            r.min_s >= -1e-9,
            "S = {} at tick {} with {:?} {:?}", r.min_s, r.min_at, cfg, links
        );
    }
}
