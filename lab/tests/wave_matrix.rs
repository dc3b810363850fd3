//! The n-DOF wave matrix of table 1.3 against one wave per DOF (4.4, 4.5): with the
//! default (diagonal) matrices of table 4.4 the two schemes are the same controller,
//! so whole lab runs must agree sample by sample. Run in release:
//! `cargo test -p teleop-lab --release --test wave_matrix`.

use std::path::Path;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::record::Recording;
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

/// The shipped scenario `name`, its master's velocity by the filtered derivative
/// (and, for one wave per DOF, no saturation payback, which the matrix lacks):
/// the wave masters' default observer corrects only when a reading leaves its
/// count's dead band, so a rounding-sized difference can move a correction by a
/// tick and the two runs part by a count; with the filtered derivative the loop
/// is smooth and the comparison stays at rounding.
fn run(name: &str) -> (Summary, Recording) {
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
        .unwrap_or_else(|| panic!("no shipped scenario {name}"));
    let filtered = text.replace(
        "[supervisor]\n",
        "[supervisor]\nmaster_velocity = \"filtered\"\n",
    );
    assert_ne!(&filtered, text, "{name} has a [supervisor] table");
    // The per-DOF master's saturation payback has no matrix form yet: off here,
    // so the two compare as transforms.
    let filtered = filtered.replace(
        "kind = \"wave\"\n",
        "kind = \"wave\"\nsaturation_payback = [false, false, false, false, false, false]\n",
    );
    let l = LoadedScenario::from_source(Path::new(file), filtered).expect("valid");
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    (summarize(&l.scenario, &info, &rec), rec)
}

#[test]
fn diagonal_wave_matrix_reproduces_one_wave_per_dof_on_the_stiff_surface_at_50_ms() {
    let (wave, wr) = run("5.5-stiff-wave-50ms");
    let (matrix, mr) = run("5.5-stiff-wave-matrix-50ms");
    assert_eq!(matrix.scheme, "wave_matrix");
    assert!(
        wave.contact_time_s > 2.0,
        "the surface was touched: {wave:?}"
    );
    assert_eq!(wr.rows.len(), mr.rows.len());
    let mut worst_pos: f64 = 0.0;
    let mut worst_force: f64 = 0.0;
    for (a, b) in wr.rows.iter().zip(&mr.rows) {
        for i in 0..3 {
            worst_pos = worst_pos.max((a.slave[i] - b.slave[i]).abs());
            worst_force = worst_force.max((a.f_display[i] - b.f_display[i]).abs());
        }
    }
    // Same controller, different arithmetic order: agreement to rounding, far
    // below the encoder's resolution (one count ≈ 3e-5 cm at the tool).
    assert!(worst_pos < 1e-6, "slave positions differ by {worst_pos} cm");
    assert!(
        worst_force < 1e-6,
        "displayed forces differ by {worst_force} N"
    );
    assert!(matrix.min_channel_energy_j >= -1e-9, "{matrix:?}");
}
