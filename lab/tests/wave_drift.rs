//! The drift-compensated wave scheme over a lossy 200 ms link
//! (`delay-stiff-wave-drift-200ms-loss10`: the stiff wall of `delay-stiff-wave-200ms`,
//! wave-integral channel, 10 % bursty loss), judged on issue 11's three goals:
//! S(k) ≥ 0 at every tick, the FK RMSE against today's waves on the lossless
//! 200 ms link, and the master–slave offset after the press. The passivity and
//! offset goals hold; the FK RMSE goal does not yet (README, "does not hold
//! yet"), and the tests hold the figures measured so that a change that makes
//! them worse fails.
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
/// within 1 % of today's waves on the lossless 200 ms link (measured 0.860 cm
/// against 0.859 cm, 0.859 cm with the compensation off; before the slave's
/// friction compensation and the 0.1 s settle 0.866 / 0.859 / 0.865 cm, before
/// the master's velocity observer 0.837 / 0.834 / 0.838 cm). Most of the error is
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

/// Why goal 2 is out of a drift correction's reach: a perfect slave, one that
/// puts its tool exactly where the master's was one link delay (200 ms) earlier
/// and stops at the wall's plane, would leave an FK RMSE of 0.847 cm over the
/// same master motion (0.823 cm on the lossless link), against the rows'
/// 0.860 / 0.859 cm. What is left is the master's own motion: 200 ms of travel in
/// free motion and its 1.1 cm into the wall in the hold. Only a master that stops
/// nearer the wall, a stiffer felt contact, lowers it.
#[test]
fn the_fk_error_is_what_a_perfect_slave_200ms_late_would_leave() {
    // The stiff surface of the scenario: the plane z = 33.86 cm, normal +z.
    const WALL_Z_CM: f64 = 33.86;
    const GOAL_CM: f64 = 0.5 * 0.834;
    for name in [DRIFT, "delay-stiff-wave-200ms"] {
        let (s, rec) = run(name);
        let (_, text) = shipped_text(name);
        assert!(text.contains("point_cm = [35.0, 0.0, 33.86]"));
        let dt = rec.rows[1].t - rec.rows[0].t;
        let lag = (0.2 / dt).round() as usize;
        let (mut floor, mut actual, mut n) = (0.0, 0.0, 0usize);
        for (i, r) in rec.rows.iter().enumerate().filter(|(_, r)| r.following) {
            let m = &rec.rows[i.saturating_sub(lag)].master;
            let ideal = [m[0], m[1], m[2].max(WALL_Z_CM)];
            let d: [f64; 3] = std::array::from_fn(|a| r.master[a] - ideal[a]);
            floor += d.iter().map(|x| x * x).sum::<f64>();
            actual += norm3(&r.err_fk).powi(2);
            n += 1;
        }
        let (floor, actual) = ((floor / n as f64).sqrt(), (actual / n as f64).sqrt());
        eprintln!(
            "{name}: FK RMSE {actual:.3} cm over the rows ({:.3} cm per tick); a perfect slave 200 ms late {floor:.3} cm",
            s.rmse_fk.position_norm()
        );
        assert!(floor > 1.8 * GOAL_CM, "{name}: the floor {floor} cm");
        assert!(
            actual < 1.06 * floor,
            "{name}: {actual} cm against {floor} cm"
        );
    }
}

/// Largest linear FK offset |x_m − x_s| (cm) over the rows from `from` s on.
fn offset_from(rec: &Recording, from: f64) -> f64 {
    rec.rows
        .iter()
        .filter(|r| r.t >= from)
        .map(|r| norm3(&r.err_fk))
        .fold(0.0, f64::max)
}

/// Goal 1 (< 1 mm within 2 s of the hold). The press is released by 8.5 s and the
/// hand then holds still; run 3 s longer than the shipped 10 s. What held the
/// offset above the goal was not the channel: with the robot site's Coulomb
/// friction compensation (as `teleop demo` configures it for the wave schemes)
/// and the master observer's dead-band corrections paid back over 0.1 s, both in
/// the shipped scenario since, the largest offset from 2 s into the hold is
/// 0.76 mm with the drift compensation and 0.85 mm without (before: 2.28 / 2.16
/// mm; with the friction compensation alone 1.07 mm). The drift compensation's
/// own share is within the spread of the loss pattern: over seeds 2–4 it gives
/// 1.08 / 0.90 / 0.61 mm, without it 0.74 / 0.72 / 0.80 mm
/// (`the_offset_goal_across_loss_patterns`). The floor is the master's 1000-CPR
/// encoder: a count is about 1.25 mm along z at this pose.
#[test]
fn offset_after_the_press_is_below_a_millimetre_from_2_s_into_the_hold() {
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
    assert!(
        at2 < 0.1,
        "from 2 s into the hold: {at2} cm (goal < 0.1 cm)"
    );
    assert!(at4 <= at2 + 1e-12, "the offset from 4 s: {at4} cm");
    assert!(
        off2 < 0.1,
        "without the drift compensation, from 2 s: {off2} cm"
    );
}

/// The same figure over three other loss patterns (seeds 2–4), with and without
/// the drift compensation: measured 1.08 / 0.90 / 0.61 mm with it and 0.74 /
/// 0.72 / 0.80 mm without. The goal holds on every seed without the
/// compensation and on two of three with it; the test holds each run to 1.1 mm
/// and S(k) ≥ 0, so that a change that brings the drift back fails.
#[test]
fn the_offset_goal_across_loss_patterns() {
    let (file, text) = shipped_text(DRIFT);
    assert!(text.contains("seed = 1"));
    let mut with = Vec::new();
    let mut without = Vec::new();
    for seed in 2..=4 {
        let t = text
            .replace("duration_s = 10.0", "duration_s = 13.0")
            .replace("seed = 1", &format!("seed = {seed}"));
        let (s, rec) = run_text(file, t.clone());
        let (s_off, rec_off) = run_text(file, t.replace("drift_gain = 0.5", "drift_gain = 0.0"));
        assert!(s.min_channel_energy_j >= -1e-9 && s_off.min_channel_energy_j >= -1e-9);
        with.push(offset_from(&rec, 10.5));
        without.push(offset_from(&rec_off, 10.5));
    }
    eprintln!("offset from 2 s into the hold, seeds 2-4 (cm): with {with:?}, without {without:?}");
    assert!(
        with.iter().all(|&x| x < 0.11),
        "with the compensation: {with:?} cm"
    );
    assert!(without.iter().all(|&x| x < 0.1), "without: {without:?} cm");
    assert!(
        with.iter().filter(|&&x| x < 0.1).count() >= 2,
        "with the compensation below 1 mm on at least two seeds: {with:?} cm"
    );
}
