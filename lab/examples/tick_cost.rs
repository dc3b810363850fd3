//! A fixed amount of the bench's work for counting its cost off the clock: `N`
//! iterations (default 100) of one `lab_6s_simulated` case (build the rig, run 6 s
//! at 1 kHz with recording, no output), e.g.
//! `valgrind --tool=callgrind target/release/examples/tick_cost 5.5-stiff-wave-50ms 2`
//! for instructions per tick and where they go on a machine too busy for
//! wall-clock figures (BENCHMARKS.md, "One 1 kHz six-DOF run on one core").
use std::path::Path;
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

fn main() {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "5.5-stiff-wave-50ms".into());
    let n: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(100);
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
        .expect("shipped");
    let mut l = LoadedScenario::from_source(Path::new(file), text.to_string()).expect("valid");
    l.scenario.duration_s = 6.0;
    l.scenario.analysis.start_s = 0.0;
    let mut acc = 0.0;
    for _ in 0..n {
        let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
        let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
        acc += rec.min_energy_j;
    }
    println!("{name} x{n}: {acc}");
}
