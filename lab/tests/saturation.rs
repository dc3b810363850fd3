//! The wave master's saturation payback (core's `scheme::wave`, "Saturation"):
//! the demo's contact task over a 40 ± 10 ms link with 2.6 % loss, the force
//! reflected unscaled to a light grip, waves over the wave integral. The device's
//! limits clip what the master asks; without the payback the clipped moments
//! credit the channel with energy nobody supplied, and in some links the slave
//! swings in free space and strikes the surface. Run in release:
//! `cargo test -p teleop-lab --release --test saturation`.

use std::path::Path;
use teleop_lab::LoadedScenario;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::{pieces, runner};

const TASK: &str = r#"
name = "unscaled-light-grip-wave-integral"
experiment = "saturation"
duration_s = 21.0
rate_hz = 1000.0

[scheme]
kind = "wave"

[supervisor]
force_scale = 1.0

[channel]
kind = "wave-integral"

[environment]
kind = "stiff_surface"
point_cm = [35.0, 0.0, 33.86]
stiffness_n_per_m = 30000.0

[link.emulator]
delay = { mean_ms = 40.0, jitter_ms = 10.0, correlation = 0.95, distribution = "normal", order = "fifo" }
loss = { model = "bernoulli", p = 0.026 }

[operator.hand]
stiffness_n_per_m = 100.0
damping_ns_per_m = 5.0
max_force_n = 15.0
max_torque_nm = 0.3
rot_stiffness_nm_per_rad = 0.5
rot_damping_nms_per_rad = 0.02

[operator.script]
button_held_s = [[0.0, 1.5]]
segments = [
  { kind = "glide", delta_cm = [0.0, 0.0, 0.0], duration_s = 1.0 },
  { kind = "hold", duration_s = 1.0 },
  { kind = "press", depth_cm = 2.0, direction = [0.0, 0.0, -1.0], duration_s = 2.0, max_force_n = 10.0 },
  { kind = "hold", duration_s = 1.0 },
  { kind = "glide", delta_cm = [8.0, 0.0, 0.0], duration_s = 3.0 },
  { kind = "glide", delta_cm = [0.0, 3.0, 0.0], duration_s = 1.0 },
  { kind = "glide", delta_cm = [-8.0, 0.0, 0.0], duration_s = 3.0 },
  { kind = "hold", duration_s = 1.0 },
  { kind = "release", delta_cm = [0.0, 0.0, 2.0], duration_s = 1.5 },
  { kind = "hold", duration_s = 1.5 },
]
"#;

fn run(seed: u64, payback: bool) -> Summary {
    let text = if payback {
        TASK.to_string()
    } else {
        TASK.replace(
            "kind = \"wave\"\n",
            "kind = \"wave\"\nsaturation_payback = [false, false, false, false, false, false]\n",
        )
    };
    let mut l = LoadedScenario::from_source(Path::new("saturation.toml"), text).expect("valid");
    l.scenario.seed = seed;
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    summarize(&l.scenario, &info, &rec)
}

/// Links 9 and 45 of the 100 behind the README's figures: without the payback the
/// slave strikes the surface at 44 and 124 N (the task's press asks 10 N; the
/// other 98 links peaked at 4.7-19 N); with it both peak at 9.5 N, the press
/// itself (all 100: median 9.6 N, at most 9.8 N), and track better.
#[test]
fn the_payback_keeps_the_unscaled_wave_integral_off_the_surface() {
    for seed in [9, 45] {
        let off = run(seed, false);
        let on = run(seed, true);
        eprintln!(
            "link {seed}: peak {:.1} N without the payback, {:.1} N with it; FK RMSE {:.3} / {:.3} cm",
            off.max_contact_force_n,
            on.max_contact_force_n,
            off.rmse_fk.position_norm(),
            on.rmse_fk.position_norm()
        );
        assert!(off.max_contact_force_n > 40.0, "link {seed}: {off:?}");
        assert!(on.max_contact_force_n < 11.0, "link {seed}: {on:?}");
        assert!(on.stable && !on.oscillating, "link {seed}: {on:?}");
        assert!(on.contact_time_s > 3.0, "the surface was pressed: {on:?}");
        assert!(
            on.rmse_fk.position_norm() <= off.rmse_fk.position_norm(),
            "link {seed}: FK RMSE {} vs {} cm",
            on.rmse_fk.position_norm(),
            off.rmse_fk.position_norm()
        );
        for s in [&on, &off] {
            assert!(s.min_channel_energy_j >= -1e-9, "link {seed}: {s:?}");
        }
    }
}
