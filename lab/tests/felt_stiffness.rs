//! The felt-stiffness model against the shipped press-and-hold staircases
//! (`scenarios/staircase-*.toml`, `lab/src/stiffness.rs`, `docs/felt-stiffness.md`).
//! Run in release: `cargo test -p teleop-lab --release --test felt_stiffness`.

use std::path::Path;
use teleop_lab::output::summary::summarize;
use teleop_lab::stiffness::Staircase;
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

/// The goal of issue #11, part 1: the model within 5 % where it claims to hold.
const GOAL: f64 = 0.05;

fn staircases() -> Vec<(String, Staircase)> {
    shipped::CHAPTER5
        .iter()
        .filter(|(f, _)| f.starts_with("scenarios/staircase-"))
        .map(|(file, text)| {
            let l = LoadedScenario::from_source(Path::new(file), text.to_string()).expect("valid");
            let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
            let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
            let s = summarize(&l.scenario, &info, &rec);
            let st = s
                .felt_stiffness_staircase
                .unwrap_or_else(|| panic!("{file}: no staircase in summary.json"));
            (l.scenario.name.clone(), st)
        })
        .collect()
}

fn rel(measured: f64, model: f64) -> f64 {
    (measured - model) / model
}

/// Where the model claims to hold, the holds' fitted stiffness is within 5 % of it;
/// and it claims to hold on the wave runs it was derived for (so this cannot pass
/// by claiming nothing). Measured: +0.5 % (50 ms, plain, wave integral, wave
/// matrix), −2.5 % (CSM at 50 ms), −3.3 % (200 ms).
#[test]
fn the_model_explains_the_felt_stiffness_to_5_percent_where_it_claims_to_hold() {
    let all = staircases();
    assert!(all.len() >= 12, "{} staircases shipped", all.len());
    for (name, st) in &all {
        assert_eq!(st.levels.len(), 4, "{name}: four holds");
        if st.model_claims_to_hold {
            assert!(
                st.fit_error.abs() <= GOAL,
                "{name}: fit {:.0} N/m vs model {:.0} N/m ({:+.1} %)",
                st.fit_n_per_m,
                st.model.n_per_m,
                st.fit_error * 100.0
            );
        } else {
            assert!(!st.why_not.is_empty(), "{name}");
        }
    }
    for must in [
        "staircase-wave-50ms-fs0.25",
        "staircase-wave-200ms-fs0.25",
        "staircase-wave-matrix-50ms-fs0.25",
        "staircase-wave-csm-50ms-fs0.25",
        "staircase-wave-wave-integral-50ms-fs0.25",
    ] {
        let (_, st) = all.iter().find(|(n, _)| n == must).expect(must);
        assert!(st.model_claims_to_hold, "{must}: {:?}", st.why_not);
    }
}

/// Each spring of the wave chain, measured from the holds, is the model's: the
/// surface (−dF/dx_s), servo and surface in series (−dF/dx_sd) and the line's
/// compliance d(x_sd − x_m)/dF = T_eff/b, which carries the wave filters' and the
/// CSM FIFO's lag (without them it would be half or less at 50 ms).
#[test]
fn each_spring_of_the_wave_chain_is_measured_as_modelled() {
    let all = staircases();
    let mut checked = 0;
    for (name, st) in all.iter().filter(|(_, st)| st.model_claims_to_hold) {
        let (m, s) = (&st.model, &st.measured_springs);
        for (what, measured, model) in [
            ("surface", s.environment_n_per_m, m.environment_n_per_m),
            ("slave side", s.slave_side_n_per_m, m.slave_side_n_per_m),
            ("line", s.line_compliance_m_per_n, m.line_compliance_m_per_n),
        ] {
            assert!(
                rel(measured, model).abs() <= GOAL,
                "{name}: {what} measured {measured:.4e} vs model {model:.4e}"
            );
        }
        assert!(m.line_compliance_m_per_n > 0.0, "{name}: a wave run");
        checked += 1;
    }
    assert!(checked >= 5, "{checked} runs checked");
}

/// KFB's piece of the model, the joint PD seen at the tool (J⁻ᵀ K_p J⁻¹, coupled
/// across the axes), holds where the tangent is free: the shipped KFB staircase on
/// the same surface without friction measures 666 N/m against 678 (−1.8 %). With
/// the surface's friction the model does not claim (the displayed friction moves
/// the hand sideways).
#[test]
fn kfb_on_a_frictionless_surface_is_its_servo_and_the_surface_in_series() {
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with("/staircase-kfb-0ms-fs0.25.toml"))
        .expect("shipped KFB staircase");
    let anchor = "stiffness_n_per_m = 30000.0\n";
    assert!(text.contains(anchor));
    let frictionless = text.replace(anchor, &format!("{anchor}friction = 0.0\n"));
    let mut out = Vec::new();
    for t in [text.to_string(), frictionless] {
        let l = LoadedScenario::from_source(Path::new(file), t).expect("valid");
        let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
        let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
        let s = summarize(&l.scenario, &info, &rec);
        out.push(s.felt_stiffness_staircase.expect("a staircase"));
    }
    assert!(!out[0].model_claims_to_hold, "{:?}", out[0]);
    let st = &out[1];
    assert!(st.model_claims_to_hold, "{:?}", st.why_not);
    assert!(
        st.fit_error.abs() <= GOAL,
        "fit {:.0} vs model {:.0}",
        st.fit_n_per_m,
        st.model.n_per_m
    );
}
