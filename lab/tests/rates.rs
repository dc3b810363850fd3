//! The fast-loop rate is a parameter (thesis 4.1.1: 1 kHz, Jacobians at 200 Hz; the
//! controllers must also run at 2–10 kHz). The shipped free-motion scenarios of
//! experiment 5.3 (50 ms one-way delay, full devices: the simulated pantograph and
//! A465, the scripted operator with its clutch) are run with `rate_hz` = 1000,
//! 2000 and 10000 for KFB, PEB, waves and TDPA: every run stays stable, the
//! passive schemes keep E(k) ≥ 0, and the tracking error stays close to the
//! 1 kHz run's. Run in release for speed:
//! `cargo test -p teleop-lab --release --test rates`.

use std::path::Path;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::{LoadedScenario, pieces, runner};

/// Free motion as in experiment 5.3 (the `free-sinusoid` operator with its clutch,
/// force scale ¼ as in the shipped set) for `scheme` at one-way delay `delay_ms`,
/// with the scenario key `rate_hz = rate`.
fn run_at(scheme: &str, delay_ms: u32, rate: f64) -> Summary {
    let source = format!(
        r#"
name = "rate-{scheme}-{delay_ms}ms-{rate}"
duration_s = 14.0
rate_hz = {rate:.1}
[scheme]
kind = "{scheme}"
[supervisor]
force_scale = 0.25
[environment]
kind = "free_space"
[operator]
preset = "free-sinusoid"
amplitude_cm = 3.0
[link]
delay_ms = {delay_ms}
"#
    );
    let l = LoadedScenario::from_source(Path::new("rates.toml"), source).expect("valid");
    assert_eq!(l.scenario.rate_hz, rate);
    let (mut rig, mut info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    info.link_stats = rig.link_summary();
    let s = summarize(&l.scenario, &info, &rec);
    assert_eq!(s.ticks, (l.scenario.duration_s * rate).round() as u64);
    s
}

/// FK tracking RMSE (translation, cm) of a run.
fn rmse(s: &Summary) -> f64 {
    s.rmse_fk.position_norm()
}

/// `scheme` on free motion at `delay_ms`, at 2 and 10 kHz against its own 1 kHz
/// run: stable, not oscillating, E(k) ≥ −1e-9 J where `passive`, and the FK
/// tracking RMSE no more than 25 % (+ 0.05 cm of encoder quantization) worse than
/// at 1 kHz and not less than half of it (the same behaviour, not a different one).
fn holds_across_rates(scheme: &str, delay_ms: u32, passive: bool) {
    let base = run_at(scheme, delay_ms, 1000.0);
    assert!(base.stable && !base.oscillating, "1 kHz baseline: {base:?}");
    let r1 = rmse(&base);
    // The slave really moved with the master: a finite, non-zero error.
    assert!(r1.is_finite() && r1 > 0.0, "{base:?}");
    for rate in [2000.0, 10000.0] {
        let s = run_at(scheme, delay_ms, rate);
        eprintln!(
            "{scheme} {delay_ms} ms: FK RMSE 1 kHz {r1:.4} cm, {rate} Hz {:.4} cm; min E {:.3e} J",
            rmse(&s),
            s.min_channel_energy_j
        );
        assert!(
            s.stable,
            "{scheme} at {rate} Hz unstable: {:?}",
            s.instability
        );
        assert!(
            !s.oscillating,
            "{scheme} at {rate} Hz oscillates: {:?} {:?}",
            s.oscillation_force, s.oscillation_error
        );
        if passive {
            assert!(
                s.min_channel_energy_j >= -1e-9,
                "{scheme} at {rate} Hz: E(k) reached {} J at {} s",
                s.min_channel_energy_j,
                s.min_channel_energy_t_s
            );
        }
        let r = rmse(&s);
        assert!(
            r <= 1.25 * r1 + 0.05 && r >= 0.5 * r1,
            "{scheme} at {rate} Hz: FK RMSE {r:.4} cm vs {r1:.4} cm at 1 kHz"
        );
    }
}

/// KFB with 50 ms delay (5.3).
#[test]
fn kfb_free_motion_is_stable_and_tracks_alike_at_2_and_10_khz() {
    holds_across_rates("kfb", 50, false);
}

/// PEB without delay: with 50 ms its free motion already oscillates at 1 kHz (the
/// position error of figure 5.4 swings), so the rate comparison is made at 0 ms.
#[test]
fn peb_free_motion_is_stable_and_tracks_alike_at_2_and_10_khz() {
    holds_across_rates("peb", 0, false);
}

/// Waves with 50 ms delay (5.3): passive at every rate.
#[test]
fn wave_free_motion_is_stable_passive_and_tracks_alike_at_2_and_10_khz() {
    holds_across_rates("wave", 50, true);
}

/// TDPA with 50 ms delay (5.3): passive at every rate.
#[test]
fn tdpa_free_motion_is_stable_passive_and_tracks_alike_at_2_and_10_khz() {
    holds_across_rates("tdpa", 50, true);
}
