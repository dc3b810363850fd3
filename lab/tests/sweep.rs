//! `teleop lab --sweep`: a grid over scenario keys, one distinct run per point with
//! the value really applied, one table and plot per metric, the same bytes on one
//! thread or several, and bad sweeps refused with the key named.

mod common;
use common::files;
use std::path::{Path, PathBuf};
use teleop_lab::sweep::{self, Axis, METRICS};
use teleop_lab::{LabError, LabRequest};

const KFB: &str = r#"
name = "sw-kfb"
duration_s = 6.0
[scheme]
kind = "kfb"
[supervisor]
force_scale = 0.25
[environment]
kind = "stiff_surface"
point_cm = [35.0, 0.0, 33.86]
[operator]
preset = "stiff-press"
[analysis]
start_s = 0.5
"#;

const WAVE: &str = r#"
name = "sw-wave"
duration_s = 6.0
[scheme]
kind = "wave"
b = [0.5, 0.5, 0.5, 0.01, 0.01, 0.01]
[environment]
kind = "stiff_surface"
point_cm = [35.0, 0.0, 33.86]
[operator]
preset = "stiff-press"
[link]
delay_ms = 10
[analysis]
start_s = 0.5
"#;

fn tmp(tag: &str) -> PathBuf {
    let d = common::scratch("sweep", tag);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario_files(dir: &Path) -> Vec<PathBuf> {
    let (k, w) = (dir.join("kfb.toml"), dir.join("wave.toml"));
    std::fs::write(&k, KFB).unwrap();
    std::fs::write(&w, WAVE).unwrap();
    vec![k, w]
}

fn req(scenarios: Vec<PathBuf>, out: PathBuf) -> LabRequest {
    LabRequest {
        scenarios,
        out,
        seed: None,
        progress: false,
    }
}

fn axes(specs: &[&str]) -> Vec<Axis> {
    specs
        .iter()
        .map(|s| Axis::parse(s).expect("parses"))
        .collect()
}

#[test]
fn a_grid_runs_every_point_of_every_scenario_with_the_value_applied_and_writes_table_data_and_plots()
 {
    let dir = tmp("grid");
    let scen = scenario_files(&dir);
    let out = dir.join("out");
    let ax = axes(&[
        "link.delay_ms=0:100:50",
        "supervisor.force_scale=0.25:0.5:0.25",
    ]);
    let r = sweep::run(&req(scen, out.clone()), &ax, 2).expect("sweeps");
    assert_eq!(r.runs.len(), 2 * 3 * 2);
    // Scenario-major, first key slowest.
    let firsts: Vec<(&str, f64, f64)> = r
        .runs
        .iter()
        .map(|x| (x.scenario.as_str(), x.values[0], x.values[1]))
        .collect();
    assert_eq!(firsts[0], ("sw-kfb", 0.0, 0.25));
    assert_eq!(firsts[1], ("sw-kfb", 0.0, 0.5));
    assert_eq!(firsts[2], ("sw-kfb", 50.0, 0.25));
    assert_eq!(firsts[6], ("sw-wave", 0.0, 0.25));
    let mut names: Vec<&str> = r.runs.iter().map(|x| x.run.as_str()).collect();
    assert_eq!(
        names[3],
        "sw-kfb_link.delay_ms-50_supervisor.force_scale-0.5"
    );
    names.sort();
    names.dedup();
    assert_eq!(names.len(), 12, "every point has its own name and folder");
    for x in &r.runs {
        // The link the run reports is the swept delay.
        assert_eq!(x.summary.link, format!("{} ms", x.values[0]), "{}", x.run);
        let toml = std::fs::read_to_string(out.join(&x.run).join("scenario.toml")).unwrap();
        let t: toml::Table = toml.parse().unwrap();
        assert_eq!(t["supervisor"]["force_scale"].as_float(), Some(x.values[1]));
        assert_eq!(t["link"]["delay_ms"].as_integer(), Some(x.values[0] as i64));
    }
    // The delay changes what the wave run does (the value reached the rig).
    let wave_rmse: Vec<f64> = r.runs[6..]
        .iter()
        .filter(|x| x.values[1] == 0.25)
        .map(|x| x.summary.rmse_fk.position_norm())
        .collect();
    assert!(wave_rmse[0] != wave_rmse[2], "{wave_rmse:?}");
    // sweep.csv: a header and one line per run, every line as wide as the header.
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 13);
    let width = 3 + 2 + METRICS.len();
    assert!(lines.iter().all(|l| l.split(',').count() == width), "{csv}");
    assert!(lines[0].starts_with("scenario,run,scheme,link.delay_ms,supervisor.force_scale,"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), 12);
    assert_eq!(json["runs"][3]["values"][0], 50.0);
    assert_eq!(
        r.table.lines().filter(|l| l.starts_with("| sw-")).count(),
        12
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sweep.md")).unwrap(),
        r.table
    );
    for m in METRICS {
        let svg = std::fs::read_to_string(out.join(format!("sweep-{}.svg", m.name))).unwrap();
        assert!(
            svg.contains("link.delay_ms"),
            "{}: x axis named after the key",
            m.name
        );
        assert!(
            svg.contains("kfb: sw-kfb, supervisor.force_scale = 0.5"),
            "{}",
            m.name
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sweep_point_gives_what_the_scenario_with_the_value_written_in_gives() {
    let dir = tmp("same");
    let scen = scenario_files(&dir);
    let out = dir.join("out");
    let r = sweep::run(
        &req(vec![scen[1].clone()], out),
        &axes(&["environment.stiffness_n_per_m=10000:20000:10000"]),
        1,
    )
    .expect("sweeps");
    let by_hand = dir.join("by-hand.toml");
    std::fs::write(
        &by_hand,
        WAVE.replace("name = \"sw-wave\"", "name = \"by-hand\"")
            .replace(
                "kind = \"stiff_surface\"",
                "kind = \"stiff_surface\"\nstiffness_n_per_m = 20000.0",
            ),
    )
    .unwrap();
    let direct = teleop_lab::run(&req(vec![by_hand], dir.join("direct"))).expect("runs");
    let (a, b) = (&r.runs[1].summary, &direct.summaries[0]);
    assert_eq!(r.runs[1].values, vec![20000.0]);
    assert_eq!(
        (
            a.max_contact_force_n,
            a.rmse_fk.position_norm(),
            a.min_channel_energy_j
        ),
        (
            b.max_contact_force_n,
            b.rmse_fk.position_norm(),
            b.min_channel_energy_j
        )
    );
    assert_ne!(r.runs[0].summary.max_contact_force_n, a.max_contact_force_n);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sweep_writes_the_same_bytes_on_one_thread_and_on_three() {
    let dir = tmp("det");
    let scen = scenario_files(&dir);
    let ax = axes(&["link.delay_ms=0:40:20"]);
    sweep::run(&req(scen.clone(), dir.join("a")), &ax, 1).expect("sweeps");
    sweep::run(&req(scen, dir.join("b")), &ax, 3).expect("sweeps");
    let (fa, fb) = (files(&dir.join("a")), files(&dir.join("b")));
    assert!(fa.len() > 6 * 7, "{}", fa.len());
    assert_eq!(fa.len(), fb.len());
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x.0, y.0);
        assert!(x.1 == y.1, "{} differs", x.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn sweep_error(scen: &[PathBuf], out: &Path, spec: &str) -> (String, String) {
    let e = Axis::parse(spec)
        .and_then(|a| sweep::run(&req(scen.to_vec(), out.to_path_buf()), &[a], 1))
        .expect_err("refused");
    let msg = e.to_string();
    match e {
        LabError::Sweep { key, .. } => (key, msg),
        other => panic!("not a sweep error: {other}"),
    }
}

#[test]
fn bad_sweeps_are_refused_naming_the_key_before_anything_runs() {
    let dir = tmp("bad");
    let scen = scenario_files(&dir);
    let out = dir.join("out");
    let cases = [
        ("link.delay_mss=0:10:5", "link.delay_mss", "delay_mss"),
        ("link.delay_ms=10:0:5", "link.delay_ms", "above TO"),
        ("link.delay_ms=0:10:0", "link.delay_ms", "STEP must be > 0"),
        ("link.delay_ms=0:10:-1", "link.delay_ms", "STEP must be > 0"),
        (
            "link.delay_ms=zero:10:5",
            "link.delay_ms",
            "\"zero\" is not a finite number",
        ),
        ("link.delay_ms=0:10", "link.delay_ms", "FROM:TO:STEP"),
        ("link.delay_ms", "link.delay_ms", "KEY=FROM:TO:STEP"),
        ("link.delay_ms=-20:0:10", "link.delay_ms", "-20"),
        (
            "environment.stiffness_n_per_m=-5:5:5",
            "environment.stiffness_n_per_m",
            "-5",
        ),
        ("scheme.kind=0:1:1", "scheme.kind", "a string"),
        ("scheme.ki.2=1:2:1", "scheme.ki.2", "write the whole array"),
        (
            "environment.point_cm=1:2:1",
            "environment.point_cm",
            "an array",
        ),
    ];
    for (spec, key, needle) in cases {
        let (k, msg) = sweep_error(&scen, &out, spec);
        assert_eq!(k, key, "{spec}: {msg}");
        assert!(msg.contains(key) && msg.contains(needle), "{spec}: {msg}");
    }
    assert!(!out.exists(), "nothing ran");
    let no_files = sweep::run(
        &req(vec![], out.clone()),
        &axes(&["link.delay_ms=0:10:5"]),
        1,
    )
    .expect_err("needs scenarios")
    .to_string();
    assert!(
        no_files.contains("link.delay_ms") && no_files.contains("scenario files"),
        "{no_files}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_array_element_can_be_swept_when_the_file_gives_the_array() {
    let dir = tmp("array");
    let scen = scenario_files(&dir);
    let r = sweep::run(
        &req(vec![scen[1].clone()], dir.join("out")),
        &axes(&["scheme.b.2=0.5:1:0.5"]),
        2,
    )
    .expect("sweeps");
    assert_eq!(r.runs[1].run, "sw-wave_scheme.b.2-1");
    let text = std::fs::read_to_string(dir.join("out").join(&r.runs[1].run).join("scenario.toml"))
        .unwrap();
    let t: toml::Table = text.parse().unwrap();
    let b = t["scheme"]["b"].as_array().unwrap();
    assert_eq!((b[1].as_float(), b[2].as_float()), (Some(0.5), Some(1.0)));
    let _ = std::fs::remove_dir_all(&dir);
}
