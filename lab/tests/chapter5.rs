//! Properties of whole lab runs over the shipped scenarios, each one the thesis
//! (chapter 5) or the theory states. Run in release for speed:
//! `cargo test -p teleop-lab --release --test chapter5`.

use std::path::Path;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::record::{Recording, norm3};
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

fn run(name: &str) -> (Summary, Recording) {
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
        .unwrap_or_else(|| panic!("no shipped scenario {name}"));
    let l = LoadedScenario::from_source(Path::new(file), text.to_string()).expect("valid");
    let (mut rig, mut info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    info.link_stats = rig.link_summary();
    (summarize(&l.scenario, &info, &rec), rec)
}

/// Test 1 (5.1.1): KFB lets the operator feel the box lid accurately.
#[test]
fn kfb_reflects_contact_force_accurately_on_the_compliant_box() {
    let (kfb, _) = run("5.1-box-kfb-0ms");
    let (peb, _) = run("5.1-box-peb-0ms");
    assert!(kfb.contact_time_s > 5.0, "the box was pressed: {kfb:?}");
    assert!(kfb.max_contact_force_n > 3.0, "{kfb:?}");
    assert!(
        kfb.force_rmse_n < 0.5,
        "KFB force RMSE {} N",
        kfb.force_rmse_n
    );
    assert!(
        peb.force_rmse_n > 5.0 * kfb.force_rmse_n,
        "PEB {} N vs KFB {} N",
        peb.force_rmse_n,
        kfb.force_rmse_n
    );
    assert!(kfb.stable && !kfb.oscillating);
}

/// Share of the analysed contact windows that oscillate.
fn oscillating_share(s: &Summary) -> f64 {
    let o = &s.oscillation_force;
    o.oscillating_windows as f64 / (o.windows.max(1) as f64)
}

/// Test 2 (figures 5.8, 5.21): KFB oscillates on the stiff surface, worse with delay:
/// a larger force oscillation, a harder peak contact, and at least as large a share
/// of oscillating windows (with 50 ms the tool bounces off the surface more, so
/// fewer windows are in contact: the share, not the count, compares the two).
#[test]
fn kfb_on_the_stiff_surface_oscillates_and_worse_with_50ms_delay() {
    let (k0, _) = run("5.2-stiff-kfb-0ms");
    let (k50, _) = run("5.5-stiff-kfb-50ms");
    assert!(
        k50.oscillating && k50.oscillation_force.sustained,
        "{:?}",
        k50.oscillation_force
    );
    assert!(
        k50.oscillation_force.max_amplitude > 1.3 * k0.oscillation_force.max_amplitude,
        "50 ms {:?} vs 0 ms {:?}",
        k50.oscillation_force,
        k0.oscillation_force
    );
    assert!(
        k50.max_contact_force_n > 1.5 * k0.max_contact_force_n,
        "peak contact 50 ms {} N vs 0 ms {} N",
        k50.max_contact_force_n,
        k0.max_contact_force_n
    );
    assert!(
        oscillating_share(&k50) >= oscillating_share(&k0),
        "50 ms {:?} vs 0 ms {:?}",
        k50.oscillation_force,
        k0.oscillation_force
    );
}

/// Test 2, first half, as the thesis saw it without delay (5.2.1): the contact
/// force, displayed unscaled and saturated at the master's 2.6 N, pushes the
/// lightly held handle back off the surface and the tool bounces — a sustained
/// oscillation in every contact window. The felt stiffness (the slave's servo,
/// ≈ 10³ N/m) exceeds the hand's (10² N/m), which is what makes the loop bounce.
#[test]
fn kfb_on_the_stiff_surface_oscillates_without_delay() {
    let (k0, _) = run("5.2-stiff-kfb-0ms");
    assert!(
        k0.oscillating && k0.oscillation_force.sustained,
        "{:?}",
        k0.oscillation_force
    );
    assert!(oscillating_share(&k0) > 0.8, "{:?}", k0.oscillation_force);
    assert!(k0.stable, "bounded without delay: {k0:?}");
}

/// The oscillation without delay is the loop's, not the hand's or the detector's:
/// the same hand on the same surface, with the displayed force scaled by 1/4 (felt
/// stiffness ≈ 250 N/m instead of ≈ 1000 N/m), holds the contact without a
/// sustained oscillation.
#[test]
fn kfb_on_the_stiff_surface_does_not_oscillate_with_a_quarter_of_the_loop_gain() {
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with("/5.2-stiff-kfb-0ms.toml"))
        .expect("shipped 5.2 KFB scenario");
    assert!(
        text.contains("force_scale = 1.0"),
        "the scenario reflects unscaled"
    );
    let quarter = text.replace("force_scale = 1.0", "force_scale = 0.25");
    let l = LoadedScenario::from_source(Path::new(file), quarter).expect("valid");
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    let s = summarize(&l.scenario, &info, &rec);
    assert!(s.contact_time_s > 5.0, "the surface was pressed: {s:?}");
    assert!(!s.oscillation_force.sustained, "{:?}", s.oscillation_force);
    assert!(s.stable);
}

/// Test 3 (figures 5.4 vs 5.5): PEB's own error hides the drift that forward
/// kinematics reveals, and its displayed force misreports the contact.
#[test]
fn peb_controller_error_hides_a_drift_that_forward_kinematics_reveals() {
    let (peb, rec) = run("5.1-box-peb-0ms");
    let last = rec.rows.last().expect("rows");
    let ctrl = norm3(&last.err_ctrl);
    let fk = norm3(&last.err_fk);
    assert!(fk > 0.1, "drift by FK at rest {fk} cm");
    assert!(
        fk > 2.0 * ctrl,
        "at rest: FK {fk} cm vs controller {ctrl} cm"
    );
    // Along x, where the hand moved between presses, the controller sees a third
    // or less of it (the thesis's "clear position drift in the x direction"; with
    // the table 4.2 rotational gains read in N·cm/rad: FK 0.136 cm, controller
    // 0.044 cm).
    let (cx, fx) = (last.err_ctrl[0].abs(), last.err_fk[0].abs());
    assert!(
        fx > 0.1 && fx > 3.0 * cx,
        "x at rest: FK {fx} cm vs controller {cx} cm"
    );
    let (kfb, krec) = run("5.1-box-kfb-0ms");
    let k_last = krec.rows.last().expect("rows");
    assert!(norm3(&k_last.err_fk) < 0.05, "KFB has no such drift");
    assert!(
        peb.force_rmse_n > 3.0 && peb.force_rmse_n > 10.0 * kfb.force_rmse_n,
        "PEB displayed force RMSE {} N (KFB {} N)",
        peb.force_rmse_n,
        kfb.force_rmse_n
    );
}

/// Figures 5.3–5.5: PEB without delay on the compliant box lid is stable (no
/// growing or sustained force oscillation) though it drifts, as the thesis saw it.
#[test]
fn peb_without_delay_is_stable_on_the_compliant_box() {
    let (peb, _) = run("5.1-box-peb-0ms");
    assert!(peb.stable, "{:?}", peb.instability);
    assert!(!peb.oscillating, "{:?}", peb.oscillation_force);
}

/// Test 4: waves stay passive with 50 ms delay; at 200 ms on the stiff wall the
/// PEB channel generates energy while the wave channel does not.
#[test]
fn waves_stay_passive_at_50ms_and_peb_generates_energy_at_200ms_where_waves_do_not() {
    for name in [
        "5.4-box-wave-50ms",
        "5.5-stiff-wave-50ms",
        "5.3-free-wave-50ms",
    ] {
        let (w, _) = run(name);
        assert!(w.stable && !w.oscillating, "{name}: {w:?}");
        assert!(
            w.min_channel_energy_j >= -1e-9,
            "{name}: min E {}",
            w.min_channel_energy_j
        );
    }
    let (peb, _) = run("delay-stiff-peb-200ms");
    let (wave, _) = run("delay-stiff-wave-200ms");
    assert!(
        peb.min_channel_energy_j < -1.0,
        "PEB min E {}",
        peb.min_channel_energy_j
    );
    assert!(
        wave.min_channel_energy_j >= -1e-9,
        "wave min E {}",
        wave.min_channel_energy_j
    );
    assert!(wave.stable);
}

/// Longest run of consecutive recorded rows in contact, as a duration (s).
fn longest_contact_s(rec: &Recording) -> f64 {
    let (mut best, mut run, mut start) = (0.0_f64, false, 0.0_f64);
    for r in &rec.rows {
        if r.contact && !run {
            start = r.t;
        }
        run = r.contact;
        if run {
            best = best.max(r.t - start);
        }
    }
    best
}

/// Test 6 (passivity notes §4): at 200 ms one-way delay on the stiff wall
/// (3·10⁴ N/m), TDPA makes the contact and keeps it bounded where PEB diverges.
///
/// TDPA: the slave reaches the wall (its tool goes below the surface plane) and
/// presses it with a clearly non-zero force, in one unbroken contact of over 2 s
/// (the press is held 3 s); forces and positions stay bounded, the contact force
/// and the error do not oscillate (the lab's detectors) and the run is judged
/// stable (finite, within the bounds, no growing oscillation); the ports' E(k)
/// never goes below zero (to rounding). Without the drift compensation, the
/// orientation-first cut and the low-pass (the plain controller of passivity notes
/// §4) the same run never touches the wall (next test). PEB: the channel generates
/// energy and the run diverges.
#[test]
fn tdpa_makes_and_keeps_a_stiff_wall_contact_bounded_at_200ms_where_peb_diverges() {
    let (peb, _) = run("delay-stiff-peb-200ms");
    let (tdpa, rec) = run("delay-stiff-tdpa-200ms");
    let wall_z = 33.86;
    let lowest = rec
        .rows
        .iter()
        .filter(|r| r.following)
        .map(|r| r.slave[2])
        .fold(f64::INFINITY, f64::min);
    let longest = longest_contact_s(&rec);
    eprintln!(
        "TDPA 200 ms: max F {:.2} N, contact {:.2} s (longest {:.2} s), lowest tool z {:.3} cm, min E {:.3e} J, stable {}, oscillating {}",
        tdpa.max_contact_force_n,
        tdpa.contact_time_s,
        longest,
        lowest,
        tdpa.min_channel_energy_j,
        tdpa.stable,
        tdpa.oscillating
    );
    eprintln!(
        "PEB 200 ms: max F {:.2} N, min E {:.3e} J, stable {}, {:?}",
        peb.max_contact_force_n, peb.min_channel_energy_j, peb.stable, peb.instability
    );
    // Contact made and kept.
    assert!(
        lowest < wall_z,
        "the tool reached the wall: lowest z {lowest} cm"
    );
    assert!(
        tdpa.max_contact_force_n > 2.0,
        "contact force {} N",
        tdpa.max_contact_force_n
    );
    assert!(
        tdpa.contact_time_s > 2.0,
        "in contact {} s",
        tdpa.contact_time_s
    );
    assert!(longest > 2.0, "longest contact {longest} s");
    // Bounded: force, positions, no growing oscillation; passive at every tick.
    assert!(tdpa.stable, "{:?}", tdpa.instability);
    assert!(
        tdpa.max_contact_force_n < 50.0,
        "force bounded: {} N",
        tdpa.max_contact_force_n
    );
    let worst_fk = rec
        .rows
        .iter()
        .map(|r| norm3(&r.err_fk))
        .fold(0.0_f64, f64::max);
    assert!(worst_fk < 5.0, "positions bounded: FK error {worst_fk} cm");
    assert!(
        !tdpa.oscillating,
        "{:?} {:?}",
        tdpa.oscillation_force, tdpa.oscillation_error
    );
    assert!(
        tdpa.oscillation_force.windows > 0,
        "contact windows analysed"
    );
    assert!(
        tdpa.min_channel_energy_j >= -1e-9,
        "{}",
        tdpa.min_channel_energy_j
    );
    // PEB on the same wall: the channel generates energy and the run diverges.
    assert!(
        peb.min_channel_energy_j < -1.0,
        "PEB min E {}",
        peb.min_channel_energy_j
    );
    assert!(!peb.stable, "{peb:?}");
    assert!(
        peb.max_contact_force_n > 2.0 * tdpa.max_contact_force_n,
        "PEB {} N vs TDPA {} N",
        peb.max_contact_force_n,
        tdpa.max_contact_force_n
    );
}

/// Beside test 6: the same TDPA run with the drift compensation, the
/// orientation-first cut and the low-pass turned off (`drift_gain = 0`,
/// `rotation_first = false`, `velocity_tau_s = 0`) never touches the wall, though
/// passive: what makes the contact is the compensation, not the scenario. With
/// only the drift compensation off the contact is made but breaks sooner.
#[test]
fn tdpa_without_drift_compensation_stops_short_of_or_loses_the_stiff_wall_at_200ms() {
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with("/delay-stiff-tdpa-200ms.toml"))
        .expect("shipped scenario");
    assert!(
        text.contains("drift_gain = 3.0")
            && text.contains("rotation_first = true")
            && text.contains("velocity_tau_s = 0.2")
    );
    let plain = text
        .replace("drift_gain = 3.0", "drift_gain = 0.0")
        .replace("rotation_first = true", "rotation_first = false")
        .replace("velocity_tau_s = 0.2", "velocity_tau_s = 0.0");
    let l = LoadedScenario::from_source(Path::new(file), plain).expect("valid");
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    let s = summarize(&l.scenario, &info, &rec);
    assert!(
        s.min_channel_energy_j >= -1e-9,
        "{}",
        s.min_channel_energy_j
    );
    assert_eq!(s.contact_time_s, 0.0, "no contact: {s:?}");
    let (with, with_rec) = run("delay-stiff-tdpa-200ms");
    assert!(with.contact_time_s > 2.0);
    // The drift compensation alone off (the cut and the low-pass kept): the
    // contact breaks; with it the press is one unbroken contact at least 0.5 s longer.
    let no_drift = text.replace("drift_gain = 3.0", "drift_gain = 0.0");
    let l = LoadedScenario::from_source(Path::new(file), no_drift).expect("valid");
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    let s = summarize(&l.scenario, &info, &rec);
    let (without_s, with_s) = (longest_contact_s(&rec), longest_contact_s(&with_rec));
    eprintln!("longest contact: without drift compensation {without_s:.2} s, with {with_s:.2} s");
    assert!(
        s.min_channel_energy_j >= -1e-9,
        "{}",
        s.min_channel_energy_j
    );
    assert!(
        with_s > without_s + 0.5,
        "longest contact with {with_s} s vs without {without_s} s"
    );
}

/// Beside test 6: PEB diverges at 200 ms (136 N peak contact force, growing
/// oscillation) while TDPA stays well under half its peak force and grows its error
/// less.
#[test]
fn tdpa_cuts_the_peak_contact_force_of_peb_on_a_stiff_wall_at_200ms() {
    let (peb, _) = run("delay-stiff-peb-200ms");
    let (tdpa, _) = run("delay-stiff-tdpa-200ms");
    assert!(!peb.stable, "{peb:?}");
    assert!(
        tdpa.max_contact_force_n * 2.0 < peb.max_contact_force_n,
        "TDPA {} N vs PEB {} N",
        tdpa.max_contact_force_n,
        peb.max_contact_force_n
    );
    assert!(tdpa.oscillation_error.growth < peb.oscillation_error.growth);
}

/// Into the lab (issue 4): over 100 ± 30 ms with 10 % bursty loss and over 300 ms
/// with 30 % loss, CSM and wave integral keep S(k) ≥ 0 and track, while plain
/// waves (lost samples read as zero) drift, and plain waves that hold the last
/// sample on loss generate energy (at 100 ± 30 ms; at a constant 300 ms the energy
/// in flight covers what holding repeats, so it stays ≥ 0 there).
#[test]
fn csm_and_wave_integral_stay_passive_and_track_where_plain_waves_drift() {
    let (hold, _) = run("internet-100ms-loss10-wave-plain-hold");
    assert!(
        hold.min_channel_energy_j < -1e-3,
        "hold min E {}",
        hold.min_channel_energy_j
    );
    for tag in ["100ms-loss10", "300ms-loss30"] {
        let (plain, _) = run(&format!("internet-{tag}-wave-plain"));
        for ch in ["csm", "wave-integral"] {
            let (s, _) = run(&format!("internet-{tag}-wave-{ch}"));
            assert!(
                s.min_channel_energy_j >= -1e-9,
                "{tag} {ch}: {}",
                s.min_channel_energy_j
            );
            assert!(s.stable, "{tag} {ch}: {:?}", s.instability);
            assert!(
                s.rmse_fk.position_norm() < 0.6 * plain.rmse_fk.position_norm(),
                "{tag} {ch}: FK RMSE {} vs plain {}",
                s.rmse_fk.position_norm(),
                plain.rmse_fk.position_norm()
            );
            let stats = s.link_stats.expect("emulated");
            assert!(stats.lost > 0 && stats.delivered > 0, "{stats:?}");
        }
    }
}
