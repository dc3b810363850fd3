//! Wall time of `teleop lab` on the shipped set with all its output, through the
//! library: `cargo run --release -p teleop-lab --example shipped_wall -- OUT [REPEATS]`.
//! Prints one line per repeat: wall seconds, simulated seconds, their ratio.

fn main() {
    let mut args = std::env::args().skip(1);
    let out = std::path::PathBuf::from(args.next().unwrap_or_else(|| "lab-out".into()));
    let repeats: usize = args.next().map_or(1, |s| s.parse().expect("REPEATS"));
    for _ in 0..repeats {
        let t0 = std::time::Instant::now();
        let r = teleop_lab::run(&teleop_lab::LabRequest {
            scenarios: vec![],
            out: out.clone(),
            seed: None,
            progress: false,
        })
        .expect("lab run");
        let wall = t0.elapsed().as_secs_f64();
        let sim: f64 = r.summaries.iter().map(|s| s.duration_s).sum();
        println!(
            "{} runs, {sim:.0} s simulated, {wall:.3} s wall, {:.0}x",
            r.summaries.len(),
            sim / wall
        );
    }
}
