//! The composed loop allocates nothing per tick once built: every scheme, over the
//! constant-delay line and over the emulated link with CSM and wave integrals,
//! and the wave master with `master_velocity = "observer-damping"`.

use std::path::Path;
use teleop_lab::record::{ChatterMeter, Recording};
use teleop_lab::runner::{Rig, TickOut, make_row};
use teleop_lab::{LoadedScenario, pieces};

// The per-thread counting allocator of teleop-core's allocation tests: the test
// harness's own threads allocate on their own schedule and must not count.
#[path = "../../core/tests/common/mod.rs"]
mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn scenario(scheme: &str, env: &str, channel: &str, link: &str) -> LoadedScenario {
    let text = format!(
        "name = \"alloc\"\nduration_s = 4.0\n[scheme]\nkind = \"{scheme}\"\n{env}\n[operator]\npreset = \"stiff-press\"\n[channel]\nkind = \"{channel}\"\n[link]\n{link}\n"
    );
    LoadedScenario::from_source(Path::new("alloc.toml"), text).expect("valid")
}

#[test]
fn the_composed_loop_allocates_nothing_per_tick() {
    let stiff = "[environment]\nkind = \"stiff_surface\"\npoint_cm = [35.0, 0.0, 33.86]";
    let cases = [
        scenario("kfb", stiff, "plain", "delay_ms = 0"),
        scenario("peb", stiff, "plain", "delay_ms = 50"),
        scenario("wave", stiff, "plain", "delay_ms = 50"),
        scenario("tdpa", stiff, "plain", "delay_ms = 200"),
        scenario("kfb", stiff, "plain", "profile = \"lossy-ci\""),
        scenario("wave", stiff, "csm", "profile = \"lossy-ci\""),
        scenario("wave", stiff, "wave-integral", "profile = \"lossy-ci\""),
        // The observer's two outputs, the damping's and the wave's.
        scenario(
            "wave",
            &format!("{stiff}\n[supervisor]\nmaster_velocity = \"observer-damping\""),
            "plain",
            "delay_ms = 50",
        ),
    ];
    for l in &cases {
        let s = &l.scenario;
        let (mut rig, _info) = pieces::build(s).expect("builds");
        let ticks = s.ticks();
        let per_row = s.ticks_per_row();
        let mut rec = Recording::with_capacity((ticks / per_row + 1) as usize)
            .with_chatter_window(ChatterMeter::half_window(s.rate_hz));
        let mut out = TickOut::default();
        let before = allocations();
        for k in 0..ticks {
            rig.step(k, &mut out);
            let t = k as f64 * s.period();
            rec.account_tick(
                k,
                t,
                &out.err_ctrl,
                &out.f_env,
                &out.f_display,
                out.energy_j,
                out.contact,
                out.following,
                1.0,
            );
            if k % per_row == 0 {
                let (m, sl) = rig.fk_poses();
                rec.push_row(k, make_row(t, &m, &sl, &out));
            }
        }
        let n = allocations() - before;
        // The counter does see this thread's allocations.
        let probe = std::hint::black_box(vec![0u8; 8]);
        assert!(
            probe.len() == 8 && allocations() > before + n,
            "the counter missed an allocation"
        );
        assert_eq!(
            n,
            0,
            "{} over {}: {n} allocations in {ticks} ticks",
            s.scheme.name(),
            s.channel.kind.as_str()
        );
        assert_eq!(rec.rows.len() as u64, ticks / per_row);
    }
}

#[test]
fn the_frequency_probe_and_the_multisine_allocate_nothing_per_tick() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/frequency/freq-wave-50ms.toml");
    let l = LoadedScenario::load(&path).expect("valid");
    let s = &l.scenario;
    let (mut rig, _info) = pieces::build(s).expect("builds");
    let mut probe = teleop_lab::frequency::Probe::new(rig.as_mut(), s);
    let mut out = TickOut::default();
    let before = allocations();
    for k in 0..s.ticks() {
        probe.step(k, &mut out);
    }
    let n = allocations() - before;
    let data = probe.finish().expect("recorded");
    assert_eq!(data.f_display.len() as u64, s.ticks());
    assert_eq!(n, 0, "{n} allocations in {} ticks", s.ticks());
}
