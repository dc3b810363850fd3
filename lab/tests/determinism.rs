//! Same scenario and seed → bit-identical output files; another seed → different.

mod common;
use common::files;
use std::path::{Path, PathBuf};
use teleop_lab::LabRequest;

fn tmp(tag: &str) -> PathBuf {
    common::scratch("det", tag)
}

#[test]
fn same_scenario_and_seed_give_bit_identical_outputs() {
    let dir = tmp("src");
    std::fs::create_dir_all(&dir).unwrap();
    // A short emulated run: sensor noise and link randomness both exercised.
    let scenario = dir.join("det.toml");
    std::fs::write(
        &scenario,
        r#"
name = "det"
duration_s = 3.0
seed = 7
[scheme]
kind = "wave"
[environment]
kind = "stiff_surface"
point_cm = [35.0, 0.0, 33.86]
[operator]
preset = "stiff-press"
[channel]
kind = "csm"
[link]
profile = "lossy-ci"
[devices.sensor]
noise_std = [0.05, 0.05, 0.05, 0.001, 0.001, 0.001]
"#,
    )
    .unwrap();
    let run = |out: &Path, seed: Option<u64>| {
        teleop_lab::run(&LabRequest {
            scenarios: vec![scenario.clone()],
            out: out.to_path_buf(),
            seed,
            progress: false,
        })
        .expect("runs")
    };
    let (a, b, c) = (dir.join("a"), dir.join("b"), dir.join("c"));
    run(&a, None);
    run(&b, None);
    run(&c, Some(8));
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    assert!(
        fa.len() >= 7,
        "{:?}",
        fa.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    assert_eq!(fa, fb, "two runs of the same scenario and seed differ");
    let csv = |f: &[(String, Vec<u8>)]| {
        f.iter()
            .find(|x| x.0.ends_with("series.csv"))
            .unwrap()
            .1
            .clone()
    };
    assert_ne!(csv(&fa), csv(&fc), "another seed must change the run");
    let _ = std::fs::remove_dir_all(&dir);
}
