//! The lab on several threads writes the same bytes as on one: every file of every
//! run and the table, in request order, whatever the thread count.

mod common;
use common::files;
use std::path::{Path, PathBuf};
use teleop_lab::{LoadedScenario, Report, run_loaded, shipped};

fn tmp(tag: &str) -> PathBuf {
    common::scratch("par", tag)
}

/// Shipped scenarios of every scheme and link kind, cut to `duration_s`.
fn set(duration_s: f64) -> Vec<LoadedScenario> {
    [
        "5.1-box-kfb-0ms",
        "5.4-box-peb-50ms",
        "5.5-stiff-wave-50ms",
        "5.2-stiff-wave-matrix-0ms",
        "5.5-stiff-tdpa-50ms",
        "internet-100ms-loss10-wave-csm",
        "internet-100ms-loss10-wave-wave-integral",
    ]
    .iter()
    .map(|name| {
        let (file, text) = shipped::CHAPTER5
            .iter()
            .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
            .expect("shipped");
        let mut l = LoadedScenario::from_source(Path::new(file), text.to_string()).expect("valid");
        l.scenario.duration_s = duration_s;
        l.scenario.analysis.start_s = 0.5;
        l
    })
    .collect()
}

#[test]
fn one_thread_and_several_threads_write_byte_identical_files_and_tables_in_request_order() {
    let loaded = set(2.5);
    let (a, b, c) = (tmp("1"), tmp("2"), tmp("5"));
    let one = run_loaded(&loaded, &a, Report::Quiet, 1).expect("runs");
    let two = run_loaded(&loaded, &b, Report::Quiet, 2).expect("runs");
    let five = run_loaded(&loaded, &c, Report::Quiet, 5).expect("runs");
    let names: Vec<&str> = one.iter().map(|s| s.scenario.as_str()).collect();
    let asked: Vec<&str> = loaded.iter().map(|l| l.scenario.name.as_str()).collect();
    assert_eq!(names, asked, "summaries in request order");
    for other in [&two, &five] {
        let t = |s: &[teleop_lab::Summary]| teleop_lab::output::table::markdown(s);
        assert_eq!(
            t(&one),
            t(other),
            "the table does not depend on the thread count"
        );
    }
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    // scenario.toml, series.csv, summary.json and four plots per run.
    assert_eq!(
        fa.len(),
        7 * loaded.len(),
        "{:?}",
        fa.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for (x, y) in fa.iter().zip(&fb).chain(fa.iter().zip(&fc)) {
        assert_eq!(x.0, y.0);
        assert!(x.1 == y.1, "{} differs between thread counts", x.0);
    }
    assert_eq!((fa.len(), fa.len()), (fb.len(), fc.len()));
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}
