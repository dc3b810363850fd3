//! A fixed amount of the bench's work, for figures off criterion's clock: `N`
//! iterations (default 100) of one `lab_6s_simulated` case (build the rig, run 6 s
//! at 1 kHz with recording, no output), printing the fastest and the median
//! iteration's wall time and real-time factor. On a shared machine the fastest of
//! many iterations is the one least disturbed; the instruction count is
//! load-independent, e.g.
//! `valgrind --tool=callgrind target/release/examples/tick_cost 5.5-stiff-wave-50ms 2`
//! (BENCHMARKS.md, "Lab: a cheaper 1 kHz tick").

use std::path::Path;
use std::time::Instant;
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

fn main() {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "5.5-stiff-wave-50ms".into());
    let n: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse().expect("N"))
        .unwrap_or(100);
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
        .expect("shipped");
    let mut l = LoadedScenario::from_source(Path::new(file), text.to_string()).expect("valid");
    l.scenario.duration_s = 6.0;
    l.scenario.analysis.start_s = 0.0;
    let mut acc = 0.0;
    let mut times = Vec::with_capacity(n);
    for _ in 0..n {
        let t0 = Instant::now();
        let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
        let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
        times.push(t0.elapsed().as_secs_f64());
        acc += rec.min_energy_j;
    }
    times.sort_by(f64::total_cmp);
    let (min, med) = (times[0], times[n / 2]);
    println!(
        "{name} x{n}: fastest {:.2} ms ({:.0}x), median {:.2} ms ({:.0}x) [{acc:.3e}]",
        min * 1e3,
        6.0 / min,
        med * 1e3,
        6.0 / med
    );
}
