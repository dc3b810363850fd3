//! Sweeps: the same scenarios over a grid of values of their numeric keys.
//!
//! `teleop lab --sweep KEY=FROM:TO:STEP [--sweep …] SCENARIO…` takes any dotted
//! scenario key (`link.delay_ms`, `environment.stiffness_n_per_m`,
//! `supervisor.force_scale`, an array element as `scheme.b.2`) and the values
//! FROM, FROM + STEP, … up to TO (included when the steps land on it); several
//! `--sweep`s make a grid (every combination, the first key varying slowest).
//! Value i is FROM + i·STEP, rounded to the decimals FROM, TO and STEP are written
//! with (so `0:1:0.1` gives 0.3, not 0.30000000000000004); when all three are
//! written as integers the value goes into the file as a TOML integer (so integer
//! keys such as `seed` can be swept too).
//!
//! Every point of every scenario is a scenario of its own: the file with the
//! values set (tables created where the file leaves them to their defaults),
//! named `<name>_<key>-<value>…` (so its folder is distinct), parsed and validated
//! like any scenario file. All points are checked before the first one runs; a
//! value a scenario refuses (or a key it does not have) is an error naming the
//! key, the value and the file. A sweep needs scenario files: the shipped set
//! mixes constant-delay and emulated links, so most keys fit only part of it.
//!
//! The points run on all cores ([`crate::run_loaded`]), each writing its usual
//! folder; then the sweep writes `sweep.md` (also printed), `sweep.csv` and
//! `sweep.json` (every point's keys and full summary), `table.md` (the usual
//! table of every run) and one `sweep-<metric>.svg` per metric of [`METRICS`]
//! against the first swept key: one line per scenario (so per scheme) and per
//! combination of the other keys.

use crate::output::num::push_f64;
use crate::output::plot::{PALETTE, Panel, Series, draw};
use crate::{LabError, LabRequest, LoadedScenario, Report, Summary, load_all, output, run_loaded};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Most runs one sweep may ask for (scenarios × grid points).
pub const MAX_RUNS: usize = 10_000;

/// One swept key and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Dotted scenario key.
    pub key: String,
    /// The values, ascending.
    pub values: Vec<f64>,
    /// Each value as written into the scenario (TOML integer or float).
    literals: Vec<String>,
}

impl Axis {
    /// Parses `KEY=FROM:TO:STEP`.
    pub fn parse(spec: &str) -> Result<Axis, LabError> {
        let fail = |key: &str, message: String| LabError::Sweep {
            key: key.to_string(),
            message,
        };
        let Some((key, range)) = spec.split_once('=') else {
            return Err(fail(spec, "expected KEY=FROM:TO:STEP".into()));
        };
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
            return Err(fail(
                spec,
                "expected a dotted scenario key before '=' (link.delay_ms)".into(),
            ));
        }
        let parts: Vec<&str> = range.split(':').map(str::trim).collect();
        let [from_s, to_s, step_s] = parts[..] else {
            return Err(fail(key, format!("expected FROM:TO:STEP, got {range:?}")));
        };
        let num = |what: &str, s: &str| -> Result<f64, LabError> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(fail(key, format!("{what} {s:?} is not a finite number"))),
            }
        };
        let (from, to, step) = (num("FROM", from_s)?, num("TO", to_s)?, num("STEP", step_s)?);
        if step <= 0.0 {
            return Err(fail(key, format!("STEP must be > 0, got {step_s}")));
        }
        if from > to {
            return Err(fail(key, format!("FROM {from_s} is above TO {to_s}")));
        }
        let count = ((to - from) / step + 1e-9).floor() + 1.0;
        if count > MAX_RUNS as f64 {
            return Err(fail(
                key,
                format!("{from_s}:{to_s}:{step_s} gives {count} values, more than {MAX_RUNS}"),
            ));
        }
        let texts = [from_s, to_s, step_s];
        let integer = texts.iter().all(|s| !s.contains(['.', 'e', 'E']));
        let decimals = texts
            .iter()
            .map(|s| {
                if s.contains(['e', 'E']) {
                    None
                } else {
                    Some(s.split_once('.').map_or(0, |(_, d)| d.len()))
                }
            })
            .try_fold(0, |a, d| d.map(|d| a.max(d)));
        let mut values = Vec::with_capacity(count as usize);
        let mut literals = Vec::with_capacity(count as usize);
        for i in 0..count as usize {
            let mut v = from + i as f64 * step;
            if let Some(d) = decimals {
                v = format!("{v:.d$}").parse().unwrap_or(v);
            }
            // The last value may pass TO by the 1e-9 STEP the count allows: TO then.
            v = v.min(to.max(v - step * 1e-9)).max(from);
            literals.push(if integer {
                format!("{}", v as i64)
            } else {
                format!("{v:?}")
            });
            values.push(v);
        }
        Ok(Axis {
            key: key.to_string(),
            values,
            literals,
        })
    }
}

/// One run of a sweep: a scenario at one grid point.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRun {
    /// The swept scenario's own name.
    pub scenario: String,
    /// The run's name (and folder): the scenario's name and the values.
    pub run: String,
    /// The scheme.
    pub scheme: String,
    /// The swept keys' values, in the order of the axes.
    pub values: Vec<f64>,
    /// The run's summary (as in its `summary.json`).
    pub summary: Summary,
}

/// What a sweep produced.
#[derive(Debug, Clone)]
pub struct SweepReport {
    /// The swept keys.
    pub keys: Vec<String>,
    /// Every run: scenario by scenario in request order, the grid in order within.
    pub runs: Vec<SweepRun>,
    /// The sweep table (Markdown), also written as `sweep.md`.
    pub table: String,
    /// Where everything was written.
    pub out: PathBuf,
}

/// A metric of the sweep table and plots.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    /// Column name in `sweep.csv` and plot file stem (`sweep-<name>.svg`).
    pub name: &'static str,
    /// Title of the plot and header of the table.
    pub title: &'static str,
    /// The figure, from a run's summary (booleans as 0 / 1).
    pub get: fn(&Summary) -> f64,
}

/// The metrics every sweep tabulates and plots.
pub const METRICS: &[Metric] = &[
    Metric {
        name: "rmse_ctrl_cm",
        title: "RMSE ctrl (cm)",
        get: |m| m.rmse_controller.position_norm(),
    },
    Metric {
        name: "rmse_fk_cm",
        title: "RMSE FK (cm)",
        get: |m| m.rmse_fk.position_norm(),
    },
    Metric {
        name: "max_force_n",
        title: "max contact force (N)",
        get: |m| m.max_contact_force_n,
    },
    Metric {
        name: "force_rmse_n",
        title: "force RMSE (N)",
        get: |m| m.force_rmse_n,
    },
    Metric {
        name: "min_energy_j",
        title: "min channel energy (J)",
        get: |m| m.min_channel_energy_j,
    },
    Metric {
        name: "oscillating",
        title: "oscillating (1 = yes)",
        get: |m| f64::from(u8::from(m.oscillating)),
    },
    Metric {
        name: "stable",
        title: "stable (1 = yes)",
        get: |m| f64::from(u8::from(m.stable)),
    },
];

/// Sets dotted `key` to the TOML `literal` in `table`; tables on the way are
/// created when absent, a numeric part indexes an array the file gives.
fn set_key(table: &mut toml::Table, key: &str, literal: &str, file: &Path) -> Result<(), String> {
    let value: toml::Value = format!("v = {literal}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|t| t.get("v").cloned())
        .ok_or_else(|| format!("{literal} is not a TOML number"))?;
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    let mut root = toml::Value::Table(std::mem::take(table));
    let mut cur = &mut root;
    for (n, p) in parts.iter().enumerate() {
        let up = parts[..n].join(".");
        cur = match cur {
            // An absent key: an empty table, which `put` replaces by the value.
            toml::Value::Table(t) => {
                let indexed = parts.get(n + 1).is_some_and(|q| q.parse::<usize>().is_ok());
                if indexed && !t.contains_key(*p) {
                    return Err(format!(
                        "{} is not in {}: write the whole array there to sweep one element",
                        parts[..=n].join("."),
                        file.display()
                    ));
                }
                t.entry(p.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let len = a.len();
                let i: usize = p.parse().map_err(|_| {
                    format!(
                        "{up} is an array in {}: index it with a number ({up}.0)",
                        file.display()
                    )
                })?;
                a.get_mut(i).ok_or_else(|| {
                    format!(
                        "{up} has {len} elements in {}, no element {i}",
                        file.display()
                    )
                })?
            }
            _ => {
                return Err(format!(
                    "{up} is a value in {}, not a table",
                    file.display()
                ));
            }
        };
    }
    put(cur, value, key, file)?;
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    Ok(())
}

fn put(slot: &mut toml::Value, value: toml::Value, key: &str, file: &Path) -> Result<(), String> {
    match slot {
        toml::Value::Integer(_) | toml::Value::Float(_) => {
            *slot = value;
            Ok(())
        }
        toml::Value::Table(t) if t.is_empty() => {
            *slot = value;
            Ok(())
        }
        other => Err(format!(
            "{key} is {} in {}, not a number",
            match other {
                toml::Value::String(_) => "a string",
                toml::Value::Boolean(_) => "a boolean",
                toml::Value::Array(_) => "an array (sweep one element: KEY.INDEX)",
                toml::Value::Table(_) => "a table",
                _ => "not a number",
            },
            file.display()
        )),
    }
}

/// The scenario `base` at one grid point (`idx[a]` indexes `axes[a].values`),
/// parsed and validated; errors name the key and the value.
pub fn point(
    base: &LoadedScenario,
    axes: &[Axis],
    idx: &[usize],
) -> Result<LoadedScenario, LabError> {
    let keys = || {
        axes.iter()
            .map(|a| a.key.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let file = &base.file;
    let mut table: toml::Table =
        base.source
            .parse()
            .map_err(|e: toml::de::Error| LabError::Sweep {
                key: keys(),
                message: format!("{} is not TOML: {}", file.display(), e.message()),
            })?;
    let mut name = base.scenario.name.clone();
    let mut what = Vec::new();
    for (a, &i) in axes.iter().zip(idx) {
        set_key(&mut table, &a.key, &a.literals[i], file).map_err(|message| LabError::Sweep {
            key: a.key.clone(),
            message,
        })?;
        let v = a.values[i];
        write!(name, "_{}-{v}", a.key).ok();
        what.push(format!("{} = {v}", a.key));
    }
    table.insert("name".into(), toml::Value::String(name));
    let text = format!(
        "# {} with {} (teleop lab --sweep)\n{}",
        file.display(),
        what.join(", "),
        toml::to_string(&table).map_err(|e| LabError::Sweep {
            key: keys(),
            message: format!("cannot write the scenario: {e}"),
        })?
    );
    LoadedScenario::from_source(file, text).map_err(|e| {
        let (key, message) = match &e {
            LabError::Parse { location, message } | LabError::Invalid { location, message } => {
                let key = axes
                    .iter()
                    .find(|a| {
                        location.key == a.key || location.key.starts_with(&format!("{}.", a.key))
                    })
                    .or_else(|| {
                        axes.iter()
                            .find(|a| a.key.starts_with(&location.key) && !location.key.is_empty())
                    })
                    .map_or_else(keys, |a| a.key.clone());
                (
                    key,
                    format!(
                        "{} in {}: key `{}`: {message}",
                        what.join(", "),
                        file.display(),
                        location.key
                    ),
                )
            }
            other => (
                keys(),
                format!("{} in {}: {other}", what.join(", "), file.display()),
            ),
        };
        LabError::Sweep { key, message }
    })
}

/// Every grid point, the first axis varying slowest.
fn grid(axes: &[Axis]) -> Vec<Vec<usize>> {
    let mut points = vec![Vec::new()];
    for a in axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                (0..a.values.len()).map(move |i| {
                    let mut q = p.clone();
                    q.push(i);
                    q
                })
            })
            .collect();
    }
    points
}

/// Runs the sweep of `req.scenarios` over `axes` on `jobs` threads (0: all cores)
/// and writes its table, data and plots under `req.out`.
pub fn run(req: &LabRequest, axes: &[Axis], jobs: usize) -> Result<SweepReport, LabError> {
    let keys: Vec<String> = axes.iter().map(|a| a.key.clone()).collect();
    if axes.is_empty() {
        return Err(LabError::Sweep {
            key: String::new(),
            message: "no key to sweep".into(),
        });
    }
    if req.scenarios.is_empty() {
        return Err(LabError::Sweep {
            key: keys.join(", "),
            message: "a sweep needs scenario files (the shipped set mixes constant-delay and emulated links, so a key fits only part of it): name the scenarios to sweep".into(),
        });
    }
    for (i, a) in axes.iter().enumerate() {
        if axes[..i].iter().any(|b| b.key == a.key) {
            return Err(LabError::Sweep {
                key: a.key.clone(),
                message: "the key is swept twice".into(),
            });
        }
    }
    let bases = load_all(req)?;
    let points = grid(axes);
    let total = bases.len() * points.len();
    if total > MAX_RUNS {
        return Err(LabError::Sweep {
            key: keys.join(", "),
            message: format!(
                "{} scenarios × {} points = {total} runs, more than {MAX_RUNS}",
                bases.len(),
                points.len()
            ),
        });
    }
    let mut loaded = Vec::with_capacity(total);
    let mut meta = Vec::with_capacity(total);
    for (b, base) in bases.iter().enumerate() {
        for idx in &points {
            let mut l = point(base, axes, idx)?;
            if let Some(seed) = req.seed {
                l.scenario.seed = seed;
            }
            meta.push((b, idx.clone()));
            loaded.push(l);
        }
    }
    let report = if req.progress {
        Report::Bar
    } else {
        Report::Quiet
    };
    let summaries = run_loaded(&loaded, &req.out, report, jobs)?;
    let runs: Vec<SweepRun> = summaries
        .into_iter()
        .zip(&meta)
        .map(|(summary, (b, idx))| SweepRun {
            scenario: bases[*b].scenario.name.clone(),
            run: summary.scenario.clone(),
            scheme: summary.scheme.clone(),
            values: axes.iter().zip(idx).map(|(a, &i)| a.values[i]).collect(),
            summary,
        })
        .collect();
    let out = &req.out;
    let write = |name: &str, bytes: &[u8]| {
        let path = out.join(name);
        std::fs::write(&path, bytes).map_err(|source| LabError::Write { path, source })
    };
    let all: Vec<Summary> = runs.iter().map(|r| r.summary.clone()).collect();
    write("table.md", output::table::markdown(&all).as_bytes())?;
    let table = markdown(&keys, &runs);
    write("sweep.md", table.as_bytes())?;
    write("sweep.csv", &csv(&keys, &runs))?;
    let mut json = serde_json::to_string_pretty(&SweepJson {
        keys: &keys,
        runs: &runs,
    })
    .map_err(|e| LabError::Write {
        path: out.join("sweep.json"),
        source: std::io::Error::other(e),
    })?;
    json.push('\n');
    write("sweep.json", json.as_bytes())?;
    plots(out, &keys, &runs)?;
    Ok(SweepReport {
        keys,
        runs,
        table,
        out: out.clone(),
    })
}

#[derive(Serialize)]
struct SweepJson<'a> {
    keys: &'a [String],
    runs: &'a [SweepRun],
}

/// The sweep table: one row per run, the swept values beside the metrics.
pub fn markdown(keys: &[String], runs: &[SweepRun]) -> String {
    let mut s = String::new();
    s.push_str("| scenario | scheme |");
    for k in keys {
        let _ = write!(s, " {k} |");
    }
    s.push_str(" RMSE ctrl (cm) | RMSE FK (cm) | max F (N) | force RMSE (N) | min E (J) | oscillating | stable |\n|---|---|");
    for _ in keys {
        s.push_str("---:|");
    }
    s.push_str("---:|---:|---:|---:|---:|---|---|\n");
    for r in runs {
        let m = &r.summary;
        let _ = write!(s, "| {} | {} |", r.scenario, r.scheme);
        for v in &r.values {
            let _ = write!(s, " {v} |");
        }
        let _ = writeln!(
            s,
            " {:.3} | {:.3} | {:.2} | {:.2} | {:.3e} | {} | {} |",
            m.rmse_controller.position_norm(),
            m.rmse_fk.position_norm(),
            m.max_contact_force_n,
            m.force_rmse_n,
            m.min_channel_energy_j,
            if m.oscillating { "**yes**" } else { "no" },
            if m.stable { "yes" } else { "**no**" },
        );
    }
    s.push_str("\nOne row per run (`<scenario>_<key>-<value>` in `table.md` and its folder). RMSE columns are norms of the x y z RMSE; min E < 0: the channel generated energy. `sweep.csv` and `sweep.json` hold the exact figures.\n");
    s
}

/// `sweep.csv`: scenario, run, scheme, the swept keys, then [`METRICS`] (numbers
/// in shortest round-trip form).
pub fn csv(keys: &[String], runs: &[SweepRun]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"scenario,run,scheme");
    for k in keys {
        b.push(b',');
        b.extend_from_slice(k.as_bytes());
    }
    for m in METRICS {
        b.push(b',');
        b.extend_from_slice(m.name.as_bytes());
    }
    b.push(b'\n');
    for r in runs {
        for (i, f) in [&r.scenario, &r.run, &r.scheme].into_iter().enumerate() {
            if i > 0 {
                b.push(b',');
            }
            b.extend_from_slice(f.as_bytes());
        }
        for &v in &r.values {
            b.push(b',');
            push_f64(&mut b, v);
        }
        for m in METRICS {
            b.push(b',');
            push_f64(&mut b, (m.get)(&r.summary));
        }
        b.push(b'\n');
    }
    b
}

/// `sweep-<metric>.svg` for every metric: the metric against the first key, one
/// line per scenario and combination of the other keys' values.
fn plots(out: &Path, keys: &[String], runs: &[SweepRun]) -> Result<(), LabError> {
    // Lines: runs of one scenario with the same values of keys 2…, in run order.
    let mut lines: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let mut label = format!("{}: {}", r.scheme, r.scenario);
        for (k, v) in keys.iter().zip(&r.values).skip(1) {
            let _ = write!(label, ", {k} = {v}");
        }
        match lines.iter_mut().find(|(l, _)| *l == label) {
            Some((_, members)) => members.push(i),
            None => lines.push((label, vec![i])),
        }
    }
    for m in METRICS {
        let series = lines
            .iter()
            .enumerate()
            .map(|(n, (label, members))| Series {
                label: label.clone(),
                color: PALETTE[n % PALETTE.len()],
                points: members
                    .iter()
                    .map(|&i| (runs[i].values[0], (m.get)(&runs[i].summary)))
                    .collect(),
                markers: true,
            })
            .collect();
        let panel = Panel {
            title: m.title.to_string(),
            x_desc: keys[0].clone(),
            series,
        };
        draw(
            &out.join(format!("sweep-{}.svg", m.name)),
            &format!("{} against {}", m.title, keys[0]),
            (1, 1),
            &[panel],
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_values_are_rounded_to_the_decimals_written() {
        let a = Axis::parse("supervisor.force_scale=0:1:0.1").unwrap();
        assert_eq!(a.values.len(), 11);
        assert_eq!(a.values[3], 0.3);
        assert_eq!(a.values[10], 1.0);
        assert_eq!(a.literals[3], "0.3");
        let d = Axis::parse("link.delay_ms=0:500:50").unwrap();
        assert_eq!(d.values.len(), 11);
        assert_eq!(d.literals[2], "100");
        let partial = Axis::parse("link.delay_ms=0:10:4").unwrap();
        assert_eq!(partial.values, vec![0.0, 4.0, 8.0]);
        let one = Axis::parse("link.delay_ms=5:5:1").unwrap();
        assert_eq!(one.values, vec![5.0]);
    }

    #[test]
    fn grid_varies_the_first_axis_slowest() {
        let a = Axis::parse("a=0:1:1").unwrap();
        let b = Axis::parse("b=0:2:1").unwrap();
        let g = grid(&[a, b]);
        assert_eq!(
            g,
            vec![
                vec![0, 0],
                vec![0, 1],
                vec![0, 2],
                vec![1, 0],
                vec![1, 1],
                vec![1, 2]
            ]
        );
    }
}
