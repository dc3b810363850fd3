//! The force displayed at the master is clean (issue 11 §3): in every shipped wave
//! run but plain waves over a 30 %-loss link (below) the displayed force (÷ force
//! scale) minus its 50 ms moving average stays within 0.3 N RMS on every force
//! axis (x y z; the moments are in `summary.json`), and the channel stays
//! passive. Run in
//! release: `cargo test -p teleop-lab --release --test chatter -- --nocapture`
//! prints the figures of every shipped run (KFB, PEB and TDPA beside the waves).

use std::path::Path;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

fn run(file: &str, text: &str) -> Summary {
    let l = LoadedScenario::from_source(Path::new(file), text.to_string()).expect("valid");
    let (mut rig, mut info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    info.link_stats = rig.link_summary();
    summarize(&l.scenario, &info, &rec)
}

/// The shipped case that holds the last sample on loss: it generates energy by
/// design (see chapter5.rs, `csm_and_wave_integral_stay_passive…`), so it is held
/// to the chatter bound only.
const HOLDS_ON_LOSS: &str = "internet-100ms-loss10-wave-plain-hold";

/// Plain waves over 300 ms with 30 % loss read every lost sample as a zero wave:
/// the displayed √(2b)·v_m drops to zero and back with the losses, so its chatter
/// is the channel's, not the encoders' (next test), and it is held to 0.7 N.
const ZERO_ON_LOSS: &str = "internet-300ms-loss30-wave-plain";

#[test]
fn every_shipped_wave_run_displays_under_0_3_n_of_chatter_and_stays_passive() {
    let mut waves = 0;
    let mut failures = Vec::new();
    eprintln!(
        "| scenario | scheme | chatter x/y/z (N) | max F (N) | force RMSE (N) | RMSE FK (cm) | min E (J) |"
    );
    for (file, text) in shipped::CHAPTER5 {
        let s = run(file, text);
        let c = s.display_chatter;
        eprintln!(
            "| {} | {} | {:.2}/{:.2}/{:.2} | {:.2} | {:.2} | {:.3} | {:.3e} |",
            s.scenario,
            s.scheme,
            c.x_n,
            c.y_n,
            c.z_n,
            s.max_contact_force_n,
            s.force_rmse_n,
            s.rmse_fk.position_norm(),
            s.min_channel_energy_j
        );
        if !s.scheme.starts_with("wave") {
            continue;
        }
        waves += 1;
        assert!(s.stable, "{}: {:?}", s.scenario, s.instability);
        let bound = if s.scenario == ZERO_ON_LOSS { 0.7 } else { 0.3 };
        if c.max_force_n() > bound {
            failures.push(format!("{}: chatter {c:?}", s.scenario));
        }
        if s.scenario != HOLDS_ON_LOSS && s.min_channel_energy_j < -1e-9 {
            failures.push(format!(
                "{}: min E {} J",
                s.scenario, s.min_channel_energy_j
            ));
        }
    }
    assert!(waves >= 21, "the shipped set has its wave runs: {waves}");
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The chatter that remains over the 30 %-loss plain channel is the channel's:
/// with an encoder a hundred thousand times finer it stays within 10 %.
#[test]
fn the_chatter_left_over_a_30_percent_loss_plain_channel_is_the_lost_samples() {
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{ZERO_ON_LOSS}.toml")))
        .expect("shipped");
    let fine = format!("{text}\n[devices.master.params]\nencoder_counts_per_rev = 1e8\n");
    let (coarse, fine) = (run(file, text), run(file, &fine));
    let (c, f) = (
        coarse.display_chatter.max_force_n(),
        fine.display_chatter.max_force_n(),
    );
    eprintln!("{ZERO_ON_LOSS}: chatter {c:.3} N with 1000 CPR, {f:.3} N with 10⁸ CPR");
    assert!(c > 0.3 && (c - f).abs() < 0.1 * c, "{c} N vs {f} N");
}

/// `master_velocity = "observer-damping"` (the observer's velocity in the wave
/// master's damping, the rate of its position estimate in the wave) keeps the
/// chatter bound and passivity of the observer on every shipped wave run, and its
/// slave, which follows p̂ without the payback's lag, tracks at least as well:
/// FK RMSE within 3 % of the observer's or below in every run (below in all but
/// `staircase-wave-200ms-fs1`, 0.463 against 0.452 cm, when measured).
#[test]
fn observer_damping_keeps_the_chatter_bound_and_passivity_and_tracks_at_least_as_well_as_the_observer()
 {
    let with = |text: &str, estimator: &str| {
        let mut t: toml::Table = text.parse().expect("TOML");
        t.entry("supervisor")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .expect("[supervisor]")
            .insert("master_velocity".into(), estimator.into());
        toml::to_string(&t).expect("writes")
    };
    let mut failures = Vec::new();
    let mut waves = 0;
    for (file, text) in shipped::CHAPTER5 {
        let observer = run(file, &with(text, "observer"));
        if !observer.scheme.starts_with("wave") {
            continue;
        }
        waves += 1;
        let d = run(file, &with(text, "observer-damping"));
        let (c, fk_o, fk_d) = (
            d.display_chatter.max_force_n(),
            observer.rmse_fk.position_norm(),
            d.rmse_fk.position_norm(),
        );
        eprintln!(
            "{}: chatter {:.3} N (observer {:.3}), FK RMSE {fk_d:.3} cm (observer {fk_o:.3}), force RMSE {:.2} N ({:.2}), min E {:.2e} J",
            d.scenario,
            c,
            observer.display_chatter.max_force_n(),
            d.force_rmse_n,
            observer.force_rmse_n,
            d.min_channel_energy_j
        );
        assert!(d.stable, "{}: {:?}", d.scenario, d.instability);
        let bound = if d.scenario == ZERO_ON_LOSS { 0.7 } else { 0.3 };
        if c > bound {
            failures.push(format!("{}: chatter {c} N", d.scenario));
        }
        if d.scenario != HOLDS_ON_LOSS && d.min_channel_energy_j < -1e-9 {
            failures.push(format!(
                "{}: min E {} J",
                d.scenario, d.min_channel_energy_j
            ));
        }
        if fk_d > 1.03 * fk_o {
            failures.push(format!("{}: FK {fk_d} cm vs {fk_o}", d.scenario));
        }
    }
    assert!(waves >= 21, "the shipped set has its wave runs: {waves}");
    assert!(failures.is_empty(), "{failures:#?}");
}
