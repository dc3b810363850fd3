//! Where the wall time of the shipped set goes, phase by phase, on one thread:
//! `cargo run --release -p teleop-lab --example phases -- OUT`. Builds, simulates
//! (the rig loop with recording), judges, and writes CSV, JSON and SVG for every
//! shipped scenario and prints the seconds each phase took in total.

use std::time::Instant;
use teleop_lab::{LoadedScenario, output, pieces, runner, shipped};

fn main() {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "lab-out".into()));
    let mut t = [0.0f64; 6];
    let mut sim = 0.0;
    let mut ticks = 0u64;
    for (file, text) in shipped::CHAPTER5 {
        let l = LoadedScenario::from_source(std::path::Path::new(file), text.to_string())
            .expect("valid");
        let s = &l.scenario;
        sim += s.duration_s;
        let c = Instant::now();
        let (mut rig, mut info) = pieces::build(s).expect("builds");
        t[0] += c.elapsed().as_secs_f64();
        let c = Instant::now();
        let rec = runner::run_rig(s, rig.as_mut(), info.force_scale, None);
        t[1] += c.elapsed().as_secs_f64();
        ticks += rec.ticks;
        info.link_stats = rig.link_summary();
        let c = Instant::now();
        let summary = output::summary::summarize(s, &info, &rec);
        t[2] += c.elapsed().as_secs_f64();
        let dir = out.join(&s.name);
        std::fs::create_dir_all(&dir).unwrap();
        let c = Instant::now();
        output::csv::write_file(&dir.join("series.csv"), &rec.rows).unwrap();
        t[3] += c.elapsed().as_secs_f64();
        let c = Instant::now();
        output::summary::write_file(&dir.join("summary.json"), &summary).unwrap();
        t[4] += c.elapsed().as_secs_f64();
        let c = Instant::now();
        output::plot::write_all(&dir, &s.name, &rec.rows, info.force_scale).unwrap();
        t[5] += c.elapsed().as_secs_f64();
    }
    let names = ["build", "simulate", "judge", "csv", "json", "svg"];
    for (n, v) in names.iter().zip(t) {
        println!("{n:>8}: {v:.3} s");
    }
    println!(
        "{sim:.0} s simulated, {ticks} ticks: simulate {:.0}x real time, {:.2} µs per tick",
        sim / t[1],
        t[1] / ticks as f64 * 1e6
    );
}
