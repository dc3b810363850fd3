//! Where the Z-width sweep's high-stiffness limit comes from: the simulated
//! contact itself, with no scheme in the loop (`teleop_lab::zwidth`, "What limits
//! it"). The bare arm (no scheme, no servo, a constant 20 N push) on the 5.2
//! surface at the 5.2 contact point diverges where a held penalty spring on the
//! tool's effective mass does under semi-implicit Euler: k ≈ 4 m_z/T².

use std::path::Path;
use teleop_lab::scenario::LoadedScenario;
use teleop_lab::zwidth;

fn wave() -> LoadedScenario {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    LoadedScenario::load(&root.join("scenarios/zwidth/zwidth-wave.toml")).expect("valid")
}

#[test]
fn the_bare_simulated_contact_diverges_near_four_m_over_t_squared() {
    let s = &wave().scenario;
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
    // The shipped grid reaches beyond the limit, so the sweep finds it.
    assert!(bounded.contains(&false));
}
