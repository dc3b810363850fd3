//! Where the Z-width sweep's high-stiffness limit comes from: the simulated
//! contact itself, with no scheme in the loop (`teleop_lab::zwidth`, "What limits
//! it"). The bare arm (no scheme, no servo, a constant 20 N push) on the 5.2
//! surface at the 5.2 contact point diverges where a held penalty spring on the
//! tool's effective mass does under semi-implicit Euler: k ≈ 4 m_z/T²; with the
//! contact evaluated in each of n arm sub-steps, k ≈ 4 m_z n²/T².

use std::path::Path;
use teleop_lab::scenario::LoadedScenario;
use teleop_lab::zwidth;

fn wave() -> LoadedScenario {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    LoadedScenario::load(&root.join("scenarios/zwidth/zwidth-wave.toml")).expect("valid")
}

#[test]
fn the_bare_simulated_contact_diverges_near_four_m_over_t_squared() {
    // The contact held over each 1 ms step (one arm sub-step; the shipped Z-width
    // files use four, below).
    let mut l = wave();
    l.scenario.devices.arm.params.substeps = 1;
    let s = &l.scenario;
    let m = zwidth::effective_mass_z(s).unwrap();
    let k_sim = zwidth::contact_limit_stiffness(s).unwrap();
    // The arm's mass matrix at the contact pose: mostly the rotors' n² J through the arm.
    assert!((1.0..50.0).contains(&m), "m_z = {m} kg");
    let ks = s.zwidth.as_ref().unwrap().stiffness_n_per_m.clone();
    let bounded: Vec<bool> = ks
        .iter()
        .map(|&k| zwidth::bare_contact_bounded(s, k, 0.0).unwrap())
        .collect();
    eprintln!(
        "m_z = {m:.3} kg, 4 m_z/T² = {k_sim:.3e} N/m; bare contact bounded: {:?}",
        ks.iter().zip(&bounded).collect::<Vec<_>>()
    );
    for (&k, &b) in ks.iter().zip(&bounded) {
        // Bounded below the limit, diverged above it (a 1.5× margin either side).
        if k < k_sim / 1.5 {
            assert!(b, "diverged at k = {k:e} < 4 m/T² = {k_sim:e}");
        }
        if k > 1.5 * k_sim {
            assert!(!b, "bounded at k = {k:e} > 4 m/T² = {k_sim:e}");
        }
    }
    // The grid reaches beyond this limit: held over the step, the sweep finds it.
    assert!(bounded.contains(&false));
}

/// With the arm's sub-steps the rig evaluates the contact in each, so the bare
/// contact's limit moves to 4 m_z n²/T²: with the shipped files' 4 sub-steps 16
/// times higher, beyond the grid's 10⁸ N/m, so the boundaries the sweep finds
/// are the schemes' own.
#[test]
fn sub_steps_move_the_simulated_contacts_limit_by_their_square() {
    let l = wave();
    let s4 = &l.scenario;
    assert_eq!(
        s4.devices.arm.params.substeps, 4,
        "the shipped Z-width files"
    );
    let mut s1 = s4.clone();
    s1.devices.arm.params.substeps = 1;
    let (k1, k4) = (
        zwidth::contact_limit_stiffness(&s1).unwrap(),
        zwidth::contact_limit_stiffness(s4).unwrap(),
    );
    assert!((k4 / k1 - 16.0).abs() < 1e-9, "{k1:e} → {k4:e}");
    // Held over the 1 ms step, 3·10⁷ and 10⁸ N/m diverge; evaluated in 4
    // sub-steps both hold (< 4 m n²/T² ≈ 4.8·10⁸; the surface takes at most 10⁸).
    for k in [3e7, 1e8] {
        assert!(
            !zwidth::bare_contact_bounded(&s1, k, 0.0).unwrap(),
            "k = {k:e}"
        );
        assert!(
            zwidth::bare_contact_bounded(s4, k, 0.0).unwrap(),
            "k = {k:e}"
        );
    }
    let grid_end = s4
        .zwidth
        .as_ref()
        .unwrap()
        .stiffness_n_per_m
        .iter()
        .cloned()
        .fold(0.0, f64::max);
    assert!(
        k4 > 1.5 * grid_end,
        "4 m n²/T² = {k4:e} against the grid's {grid_end:e}"
    );
}
