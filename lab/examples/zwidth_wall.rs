//! Wall time of the opt-in Z-width folder with all its output, through the library:
//! `cargo run --release -p teleop-lab --example zwidth_wall -- OUT`.
//! Prints the number of runs, the simulated and the wall seconds.

fn main() {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "lab-out".into()));
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/zwidth");
    let mut scenarios: Vec<_> = std::fs::read_dir(&root)
        .expect("scenarios/zwidth")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenarios.sort();
    let t0 = std::time::Instant::now();
    let r = teleop_lab::run(&teleop_lab::LabRequest {
        scenarios,
        out,
        seed: None,
        progress: false,
    })
    .expect("lab run");
    println!(
        "{} scenarios, {:.3} s wall",
        r.summaries.len(),
        t0.elapsed().as_secs_f64()
    );
}
