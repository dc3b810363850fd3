//! The robot side's contact-force guard (`supervisor.contact_force_max_n`) on
//! the simulated arm and stiff surface: PEB over 50 ms pounds the surface
//! (experiment 5.5, unstable); with the guard the arm yields after the first
//! impact, holds, and waits for a start-up the scripted operator never gives.
//! A stable wave run with the same limit never trips. The tool's speed limit
//! (`supervisor.tool_speed_max_m_s`) takes most of the first impact's peak,
//! which the force guard cannot.
//! Run in release: `cargo test -p teleop-lab --release --test force_guard`.

use std::path::Path;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::record::{Recording, norm3};
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

const LIMIT_N: f64 = 40.0;

fn text(name: &str) -> (&'static str, &'static str) {
    *shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
        .unwrap_or_else(|| panic!("no shipped scenario {name}"))
}

fn guarded(name: &str) -> String {
    let (_, t) = text(name);
    assert!(t.contains("force_scale = 0.25\n"), "{name}");
    t.replace(
        "force_scale = 0.25\n",
        &format!("force_scale = 0.25\ncontact_force_max_n = {LIMIT_N:?}\n"),
    )
}

const SPEED_M_S: f64 = 0.1;

/// Both limits: the force guard and the tool's speed.
fn guarded_and_slowed(name: &str) -> String {
    guarded(name).replace(
        &format!("contact_force_max_n = {LIMIT_N:?}\n"),
        &format!("contact_force_max_n = {LIMIT_N:?}\ntool_speed_max_m_s = {SPEED_M_S:?}\n"),
    )
}

fn run(file: &str, text: String) -> (Summary, Recording) {
    let l = LoadedScenario::from_source(Path::new(file), text).expect("valid");
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    (summarize(&l.scenario, &info, &rec), rec)
}

/// Seconds of the recording with the environment's force over `limit`, and the
/// rows' spacing.
fn time_over(rec: &Recording, limit: f64) -> f64 {
    let dt = rec.rows[1].t - rec.rows[0].t;
    rec.rows.iter().filter(|r| norm3(&r.f_env) > limit).count() as f64 * dt
}

fn following_s(rec: &Recording) -> f64 {
    let dt = rec.rows[1].t - rec.rows[0].t;
    rec.rows.iter().filter(|r| r.following).count() as f64 * dt
}

#[test]
fn the_guard_stops_an_unstable_peb_pounding_the_surface_after_its_first_impact() {
    let name = "5.5-stiff-peb-50ms";
    let (file, plain) = text(name);
    let (s0, r0) = run(file, plain.to_string());
    let (s1, r1) = run(file, guarded(name));
    let (over0, over1) = (time_over(&r0, LIMIT_N), time_over(&r1, LIMIT_N));
    let (fol0, fol1) = (following_s(&r0), following_s(&r1));
    eprintln!(
        "over {LIMIT_N} N: {over0:.3} s unguarded, {over1:.3} s guarded; max {:.1} / {:.1} N; \
         following {fol0:.2} / {fol1:.2} s",
        s0.max_contact_force_n, s1.max_contact_force_n
    );
    assert!(over0 > 1.0, "the unguarded run pounds: {over0} s over");
    // The first impact's peak is the arm's momentum (no force guard can take
    // it back); what follows it is the guard's: the arm yields within tens of
    // milliseconds and presses no more.
    assert!(over1 < 0.06, "{over1} s over the limit with the guard");
    let t_trip = r1
        .rows
        .iter()
        .find(|r| norm3(&r.f_env) > LIMIT_N)
        .map(|r| r.t)
        .expect("the first impact passes the limit");
    let after = r1.rows.iter().filter(|r| r.t > t_trip + 0.5);
    let pressed = after
        .clone()
        .map(|r| norm3(&r.f_env))
        .fold(0.0_f64, f64::max);
    assert!(
        pressed < 0.5 * LIMIT_N,
        "{pressed} N half a second after the trip"
    );
    assert!(
        after.clone().all(|r| !r.following),
        "following again without a start-up"
    );
    assert!(
        fol1 < fol0,
        "{fol1} s following guarded, {fol0} s unguarded"
    );
}

#[test]
fn a_stable_contact_under_the_limit_never_trips_the_guard() {
    let name = "5.2-stiff-wave-0ms";
    let (file, plain) = text(name);
    let (s0, r0) = run(file, plain.to_string());
    let (s1, r1) = run(file, guarded(name));
    assert!(s0.max_contact_force_n > 5.0 && s0.max_contact_force_n < LIMIT_N);
    assert_eq!(r0.rows.len(), r1.rows.len());
    for (a, b) in r0.rows.iter().zip(&r1.rows) {
        assert_eq!(a, b, "at {} s", a.t);
    }
    assert_eq!(s0.max_contact_force_n, s1.max_contact_force_n);
}

/// The first impact's peak is momentum the force guard cannot take back; a
/// tool speed limit of 0.1 m/s on the robot's side lets the arm meet the
/// surface slower: the unstable PEB of 5.5 peaks at about 45 N instead of 124 N.
/// The stable wave run on the same surface moves slower than the limit and is
/// tick for tick the same with both limits.
#[test]
fn a_tool_speed_limit_takes_most_of_the_first_impact() {
    let name = "5.5-stiff-peb-50ms";
    let (file, _) = text(name);
    let (s1, _) = run(file, guarded(name));
    let (s2, r2) = run(file, guarded_and_slowed(name));
    eprintln!(
        "first-impact peak: {:.1} N with the force guard, {:.1} N with the speed limit too",
        s1.max_contact_force_n, s2.max_contact_force_n
    );
    assert!(s1.max_contact_force_n > 100.0, "{}", s1.max_contact_force_n);
    assert!(
        s2.max_contact_force_n < 0.5 * s1.max_contact_force_n,
        "{} N against {} N",
        s2.max_contact_force_n,
        s1.max_contact_force_n
    );
    assert!(
        following_s(&r2) > 0.5,
        "the arm still followed the operator"
    );
    let name = "5.2-stiff-wave-0ms";
    let (file, plain) = text(name);
    let (_, r0) = run(file, plain.to_string());
    let (_, r1) = run(file, guarded_and_slowed(name));
    assert_eq!(r0.rows.len(), r1.rows.len());
    for (a, b) in r0.rows.iter().zip(&r1.rows) {
        assert_eq!(a, b, "at {} s", a.t);
    }
}
