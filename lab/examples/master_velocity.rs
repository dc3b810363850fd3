//! The wave masters' velocity estimators compared on every shipped wave run
//! (issue 11 §3): `cargo run --release -p teleop-lab --example master_velocity --
//! LABEL:KEY=VALUE,KEY=VALUE … [-- FILTER]`, each variant a set of `[supervisor]`
//! keys (TOML values: `filtered:master_velocity="filtered"`; separated by `;`
//! instead where a value holds commas; a bare label sets nothing). Prints, per
//! scenario and variant, the displayed force's chatter (the
//! largest force axis, N), FK RMSE (cm), force RMSE (N), the peak contact force
//! (N), min E (J) and stability; runs on two threads. `--lab OUT FILE…` runs
//! scenario files through the lab with all their output instead.

use std::path::Path;
use teleop_lab::output::summary::{Summary, summarize};
use teleop_lab::{LoadedScenario, pieces, runner, shipped};

fn run(file: &str, text: &str, keys: &[(String, toml::Value)]) -> Summary {
    let mut table: toml::Table = text.parse().expect("shipped TOML");
    let sup = table
        .entry("supervisor")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .expect("[supervisor] is a table");
    for (k, v) in keys {
        sup.insert(k.clone(), v.clone());
    }
    let text = toml::to_string(&table).expect("writes");
    let l = LoadedScenario::from_source(Path::new(file), text).expect("valid");
    let (mut rig, mut info) = pieces::build(&l.scenario).expect("builds");
    let rec = runner::run_rig(&l.scenario, rig.as_mut(), info.force_scale, None);
    info.link_stats = rig.link_summary();
    summarize(&l.scenario, &info, &rec)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "--lab") {
        // `--lab OUT FILE…`: the lab's full output of scenario files.
        teleop_lab::run(&teleop_lab::LabRequest {
            scenarios: args[2..].iter().map(Into::into).collect(),
            out: args[1].clone().into(),
            seed: None,
            progress: false,
        })
        .expect("lab run");
        return;
    }
    let (variants, filter) = match args.iter().position(|a| a == "--") {
        Some(i) => (&args[..i], args.get(i + 1).cloned()),
        None => (&args[..], None),
    };
    let variants: Vec<(String, Vec<(String, toml::Value)>)> = variants
        .iter()
        .map(|v| {
            let (label, rest) = v.split_once(':').unwrap_or((v, ""));
            // Keys split on `;` where the arg has one (so that values may hold
            // commas: arrays, inline tables), else on `,`.
            let sep = if rest.contains(';') { ';' } else { ',' };
            let keys = rest
                .split(sep)
                .filter(|s| !s.is_empty())
                .map(|kv| {
                    let (k, val) = kv.split_once('=').expect("KEY=VALUE");
                    let t: toml::Table = format!("v = {val}").parse().expect("a TOML value");
                    (k.to_string(), t["v"].clone())
                })
                .collect();
            (label.to_string(), keys)
        })
        .collect();
    let files: Vec<&(&str, &str)> = shipped::CHAPTER5
        .iter()
        .filter(|(_, text)| {
            text.contains("kind = \"wave\"") || text.contains("kind = \"wave_matrix\"")
        })
        .filter(|(f, _)| filter.as_ref().is_none_or(|p| f.contains(p.as_str())))
        .collect();
    let jobs: Vec<(usize, usize)> = (0..files.len())
        .flat_map(|f| (0..variants.len()).map(move |v| (f, v)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(vec![None; jobs.len()]);
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(f, v)) = jobs.get(i) else { break };
                    let (file, text) = files[f];
                    let r = run(file, text, &variants[v].1);
                    results.lock().unwrap()[i] = Some(r);
                }
            });
        }
    });
    let results = results.into_inner().unwrap();
    println!(
        "| scenario | variant | chatter (N) | FK RMSE (cm) | force RMSE (N) | max F (N) | min E (J) | stable |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (i, &(_, v)) in jobs.iter().enumerate() {
        let s = results[i].as_ref().unwrap();
        println!(
            "| {} | {} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2e} | {} |",
            s.scenario,
            variants[v].0,
            s.display_chatter.max_force_n(),
            s.rmse_fk.position_norm(),
            s.force_rmse_n,
            s.max_contact_force_n,
            s.min_channel_energy_j,
            s.stable
        );
    }
}
