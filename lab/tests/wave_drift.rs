//! The drift-compensated wave scheme over a lossy 200 ms link
//! (`delay-stiff-wave-drift-200ms-loss10`: the stiff wall of `delay-stiff-wave-200ms`,
//! wave-integral channel, 10 % bursty loss), judged on issue 11's three goals:
//! S(k) ≥ 0 at every tick, the FK RMSE against today's waves on the lossless
//! 200 ms link, and the master–slave offset after the press. The passivity goal
//! holds; the other two do not yet (README, "does not hold yet"), and the tests
//! hold the figures measured so that a change that makes them worse fails.
//! Run in release: `cargo test -p teleop-lab --release --test wave_drift`.

use std::path::Path;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::record::{Recording, norm3};
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

const DRIFT: &str = "delay-stiff-wave-drift-200ms-loss10";

fn shipped_text(name: &str) -> (&'static str, &'static str) {
    *shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
        .unwrap_or_else(|| panic!("no shipped scenario {name}"))
}

fn run_text(file: &str, text: String) -> (Summary, Recording) {
    let l = LoadedScenario::from_source(Path::new(file), text).expect("valid");
    let (mut rig, mut info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    info.link_stats = rig.link_summary();
    (summarize(&l.scenario, &info, &rec), rec)
}

fn run(name: &str) -> (Summary, Recording) {
    let (file, text) = shipped_text(name);
    run_text(file, text.to_string())
}

/// The scenario with the compensation turned off (same link, same seed).
fn without_compensation() -> String {
    let (_, text) = shipped_text(DRIFT);
    assert!(text.contains("drift_gain = 0.5"));
    text.replace("drift_gain = 0.5", "drift_gain = 0.0")
}

/// Goal 3: over 10 % bursty loss the booked channel energy E(k) (= S(k) on the
/// waves delivered) stays ≥ 0 at every tick, the wall is pressed, and the link did
/// lose about a tenth of its packets.
#[test]
fn drift_compensated_waves_stay_passive_at_every_tick_over_a_lossy_200ms_link() {
    let (s, _) = run(DRIFT);
    eprintln!(
        "min E {:e} J at {} s; contact {} s; link {:?}",
        s.min_channel_energy_j, s.min_channel_energy_t_s, s.contact_time_s, s.link_stats
    );
    assert!(
        s.min_channel_energy_j >= -1e-9,
        "E(k) reached {} J at {} s",
        s.min_channel_energy_j,
        s.min_channel_energy_t_s
    );
    assert!(s.stable && !s.oscillating, "{s:?}");
    assert!(s.contact_time_s > 3.0, "the wall was pressed: {s:?}");
    let link = s.link_stats.expect("emulated link");
    let lost = link.lost as f64 / link.sent as f64;
    assert!((0.07..0.13).contains(&lost), "lost {lost}");
}

/// Goal 2 (not met yet: 0.5 × 0.834 cm): the FK RMSE over the lossy link stays
/// within 1 % of today's waves on the lossless 200 ms link (measured with the
/// master's velocity observer 0.866 cm against 0.859 cm, 0.865 cm with the
/// compensation off; before the observer 0.837 / 0.834 / 0.838 cm). Most of the error is
/// the 3 s hold, where the master sits 1.13 cm into the wall whatever the channel.
#[test]
fn drift_compensated_waves_over_loss_track_as_well_as_plain_waves_without_loss() {
    let (lossless, _) = run("delay-stiff-wave-200ms");
    let (drift, rec) = run(DRIFT);
    let (file, _) = shipped_text(DRIFT);
    let (off, _) = run_text(file, without_compensation());
    let (a, b, c) = (
        lossless.rmse_fk.position_norm(),
        drift.rmse_fk.position_norm(),
        off.rmse_fk.position_norm(),
    );
    eprintln!("FK RMSE: lossless waves {a:.4} cm, compensated over loss {b:.4} cm, off {c:.4} cm");
    assert!(b <= 1.01 * a, "compensated {b} cm vs lossless {a} cm");
    let hold: Vec<f64> = rec
        .rows
        .iter()
        .filter(|r| (4.5..7.0).contains(&r.t))
        .map(|r| norm3(&r.err_fk))
        .collect();
    let mean = hold.iter().sum::<f64>() / hold.len() as f64;
    assert!(
        (1.0..1.3).contains(&mean),
        "the hold's offset is the master's penetration: {mean} cm"
    );
}

/// Largest linear FK offset |x_m − x_s| (cm) over the rows from `from` s on.
fn offset_from(rec: &Recording, from: f64) -> f64 {
    rec.rows
        .iter()
        .filter(|r| r.t >= from)
        .map(|r| norm3(&r.err_fk))
        .fold(0.0, f64::max)
}

/// Goal 1 (not met yet: < 1 mm within 2 s of the hold). The press is released by
/// 8.5 s and the hand then holds still; run 3 s longer than the shipped 10 s. With
/// the master's velocity observer (the wave masters' default since issue 11 §3)
/// the offset starts the hold higher (largest over its first 0.25 s: 4.83 mm,
/// 3.69 mm with the filtered derivative) and decays at about the same pace: from
/// 2 s into the hold it stays under 2.3 mm (measured 2.28 mm with the
/// compensation, 2.16 mm without; filtered 1.53 / 1.40 mm), from 4 s under 1 mm
/// (0.96 / 0.81 mm; filtered 0.84 / 0.79 mm). The compensation does not shrink it:
/// it costs 5 % from 2 s and 19 % from 4 s, and the test holds it to those.
/// Why the observer raised it: after the release the master creeps back slower
/// than a count (1.26 mm along z) in a second; the observer's dead band moves p̂
/// in count-sized corrections that bypass v̂, and the output pays each back over
/// `master_observer_settle_s`, so the slave's command trails. Measured from 2 s:
/// settle 0.1 / 0.3 / 1.0 s gives 1.41 / 2.28 / 3.85 mm, 10 Hz poles 1.92 mm, the
/// dead band shrunk a hundredfold 1.87 mm (1.86 mm off).
#[test]
fn offset_after_the_press_decays_below_a_millimetre_within_4_s_of_the_hold() {
    let (file, text) = shipped_text(DRIFT);
    assert!(text.contains("duration_s = 10.0"));
    let longer = |t: &str| t.replace("duration_s = 10.0", "duration_s = 13.0");
    let (s, rec) = run_text(file, longer(text));
    let (_, rec_off) = run_text(file, longer(&without_compensation()));
    let hold = 8.5;
    let (at2, at4) = (offset_from(&rec, hold + 2.0), offset_from(&rec, hold + 4.0));
    let (off2, off4) = (
        offset_from(&rec_off, hold + 2.0),
        offset_from(&rec_off, hold + 4.0),
    );
    eprintln!(
        "offset from 2 s / 4 s into the hold: compensated {:.2} / {:.2} mm, off {:.2} / {:.2} mm",
        at2 * 10.0,
        at4 * 10.0,
        off2 * 10.0,
        off4 * 10.0
    );
    assert!(s.min_channel_energy_j >= -1e-9);
    assert!(at2 < 0.23, "from 2 s into the hold: {at2} cm");
    assert!(at4 < 0.1, "from 4 s into the hold: {at4} cm");
    assert!(
        at2 <= 1.07 * off2 && at4 <= 1.2 * off4,
        "the compensation's cost: {at2} / {at4} cm against {off2} / {off4} cm off"
    );
}
