fn main() {
    let args: Vec<String> = std::env::args().collect();
    let l = teleop_lab::LoadedScenario::load(std::path::Path::new(&args[1])).unwrap();
    let (mut rig, info) = teleop_lab::pieces::build(&l.scenario).unwrap();
    let t = std::time::Instant::now();
    let rec = teleop_lab::runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    let e = t.elapsed();
    println!(
        "run {:?} for {} s → {:.0}x, rows {}",
        e,
        l.scenario.duration_s,
        l.scenario.duration_s / e.as_secs_f64(),
        rec.rows.len()
    );
}
