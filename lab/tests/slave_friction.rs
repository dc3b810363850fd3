//! The slave's Coulomb-friction compensation (`[supervisor.slave_friction]`) on
//! the demo's task: `teleop demo`'s press-and-glide on the stiff surface over
//! the `internet` profile at force scale 1/4, with the demo's compensation
//! (0.8 of the simulated arm's F_c, v̂ = 0.05 rad/s). Without it the wave
//! scheme's slave PI winds up against the gears' friction and the operator
//! feels that (the displayed x force at its 9 N limit over a 1 N contact, then
//! an 8 s decay with nothing touched). Run in release:
//! `cargo test -p teleop-lab --release --test slave_friction`.

use std::path::Path;
use teleop_lab::LoadedScenario;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::{pieces, runner};

const TASK: &str = r#"
name = "demo-task"
experiment = "friction"
duration_s = 22.0

[scheme]
kind = "SCHEME"

[supervisor]
force_scale = 0.25

[environment]
kind = "stiff_surface"
point_cm = [35.0, 0.0, 33.86]
stiffness_n_per_m = 30000.0

[operator]
preset = "press-and-glide"
depth_cm = 2.0

[channel]
kind = "CHANNEL"

[link]
profile = "internet"
"#;

const COMPENSATION: &str = r#"
[supervisor.slave_friction]
coulomb_nm = [1.6, 1.6, 1.2, 0.24, 0.24, 0.16]
smoothing_rad_s = 0.05
"#;

fn run(scheme: &str, channel: &str, compensated: bool) -> Summary {
    let mut text = TASK.replace("SCHEME", scheme).replace("CHANNEL", channel);
    if compensated {
        text.push_str(COMPENSATION);
    }
    let l = LoadedScenario::from_source(Path::new("friction.toml"), text).expect("valid");
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    summarize(&l.scenario, &info, &rec)
}

/// Measured: waves over CSM, force RMSE (displayed ÷ scale against the
/// environment) 6.17 → 3.42 N, FK RMSE 1.69 → 1.19 cm; over the wave integral
/// 6.15 → 3.12 N and 1.25 → 0.95 cm; over the plain channel the force RMSE
/// does not move (3.50 / 3.61 N: lost packets read as zero dominate it) and
/// FK RMSE 2.37 → 1.54 cm.
#[test]
fn the_compensation_takes_the_gears_friction_out_of_what_the_wave_operator_feels() {
    for channel in ["csm", "wave-integral", "plain"] {
        let off = run("wave", channel, false);
        let on = run("wave", channel, true);
        eprintln!(
            "wave over {channel}: force RMSE {:.2} -> {:.2} N, FK RMSE {:.3} -> {:.3} cm, peak {:.2} -> {:.2} N",
            off.force_rmse_n,
            on.force_rmse_n,
            off.rmse_fk.position_norm(),
            on.rmse_fk.position_norm(),
            off.max_contact_force_n,
            on.max_contact_force_n
        );
        for s in [&off, &on] {
            assert!(s.stable && !s.oscillating, "{channel}: {s:?}");
            assert!(s.min_channel_energy_j >= -1e-9, "{channel}: {s:?}");
            assert!(
                s.contact_time_s > 2.0,
                "{channel}: the surface was pressed: {s:?}"
            );
        }
        assert!(
            on.rmse_fk.position_norm() < 0.8 * off.rmse_fk.position_norm(),
            "{channel}: FK RMSE {} vs {} cm",
            on.rmse_fk.position_norm(),
            off.rmse_fk.position_norm()
        );
        if channel != "plain" {
            assert!(
                on.force_rmse_n < 0.6 * off.force_rmse_n,
                "{channel}: force RMSE {} vs {} N",
                on.force_rmse_n,
                off.force_rmse_n
            );
        }
        assert!(on.max_contact_force_n < off.max_contact_force_n + 1.0);
    }
}

/// TDPA's passivity controller is untouched by the compensation (it acts on
/// the slave's joints, behind the port): S(k) ≥ 0 either way, and the slave
/// tracks better (FK RMSE 2.73 → 2.40 cm; its position drifts behind the
/// master's on this task with or without it).
#[test]
fn under_tdpa_the_compensation_keeps_the_channel_passive_and_tracks_better() {
    let off = run("tdpa", "plain", false);
    let on = run("tdpa", "plain", true);
    eprintln!(
        "tdpa: FK RMSE {:.3} -> {:.3} cm, min S {:.3e} / {:.3e} J",
        off.rmse_fk.position_norm(),
        on.rmse_fk.position_norm(),
        off.min_channel_energy_j,
        on.min_channel_energy_j
    );
    assert!(on.rmse_fk.position_norm() < 0.95 * off.rmse_fk.position_norm());
    for s in [&off, &on] {
        assert!(s.stable, "{s:?}");
        assert!(s.min_channel_energy_j >= -1e-9, "{s:?}");
    }
}
