//! Lab speed: simulated seconds per wall second for one scenario on one core.
//!
//! `lab_6s_simulated`: each iteration builds the composed loop and runs 6 s of
//! simulated time at 1 kHz (6000 ticks: start-up, approach and the first contact)
//! with recording, no file output. Real-time factor = 6 s / (time per iteration).
//!
//! `lab_output_16s`: the writers on the recording of 16 s of
//! `5.5-stiff-wave-50ms` (3200 rows at 200 Hz): `series.csv` into memory by the
//! lab's writer and, as the baseline in the same run, by `write!` with `{}` (the
//! writer before); the four SVG plots into a temporary folder; `summary.json`.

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

    let l = scenario("5.5-stiff-wave-50ms", 16.0);
    let (mut rig, info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    let summary = teleop_lab::output::summary::summarize(&l.scenario, &info, &rec);
    let dir = std::env::temp_dir().join(format!("teleop-lab-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp folder");
    let mut g = c.benchmark_group("lab_output_16s");
    g.bench_function("csv", |b| {
        let mut buf = Vec::with_capacity(4 << 20);
        b.iter(|| {
            buf.clear();
            teleop_lab::output::csv::write_rows(&mut buf, &rec.rows).expect("writes");
            black_box(buf.len())
        })
    });
    g.bench_function("csv_fmt_baseline", |b| {
        let mut buf = Vec::with_capacity(4 << 20);
        b.iter(|| {
            buf.clear();
            teleop_lab::output::csv::write_rows_with_fmt(&mut buf, &rec.rows);
            black_box(buf.len())
        })
    });
    g.bench_function("svg_plots", |b| {
        b.iter(|| {
            teleop_lab::output::plot::write_all(&dir, "bench", &rec.rows, info.force_scale)
                .expect("plots")
        })
    });
    g.bench_function("summary_json", |b| {
        b.iter(|| {
            teleop_lab::output::summary::write_file(&dir.join("summary.json"), &summary)
                .expect("writes")
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
