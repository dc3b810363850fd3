//! Lab speed: simulated seconds per wall second for one scenario on one core.
//!
//! Each iteration builds the composed loop and runs 6 s of simulated time at
//! 1 kHz (6000 ticks: start-up, approach and the first contact) with recording,
//! no file output. Real-time factor = 6 s / (time per iteration).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

fn scenario(name: &str, duration_s: f64) -> LoadedScenario {
    let (file, text) = shipped::CHAPTER5
        .iter()
        .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
        .expect("shipped");
    let mut l = LoadedScenario::from_source(Path::new(file), text.to_string()).expect("valid");
    l.scenario.duration_s = duration_s;
    l.scenario.analysis.start_s = 0.0;
    l
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("lab_6s_simulated");
    for name in [
        "5.1-box-kfb-0ms",
        "5.5-stiff-wave-50ms",
        "5.4-box-peb-50ms",
        "internet-100ms-loss10-wave-csm",
    ] {
        let l = scenario(name, 6.0);
        g.bench_function(name, |b| {
            b.iter(|| {
                let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
                let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
                black_box(rec.min_energy_j)
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
