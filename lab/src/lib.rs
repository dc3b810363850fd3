//! # teleop-lab: the virtual-time lab
//!
//! Runs teleoperation experiments in virtual time, deterministically, far faster
//! than real time: a scripted operator holds the simulated twin-pantograph master;
//! the master side of a control scheme talks through a channel (plain delayed
//! stream, Communication Signal Management, or wave integrals) over a constant-delay
//! or emulated internet link to the slave side, which drives the simulated CRS A465
//! against an environment, with a force/torque sensor closing the loop. The pieces
//! are the deployed ones — `teleop-core`'s devices, environments and schemes and
//! `teleop-net`'s channels and link emulator — so every lab result is a result of
//! the code the sites run.
//!
//! What it is for: reproducing the thesis's chapter 5 (five experiments × the
//! schemes, figures 5.3–5.25) and harsher internet cases; comparing schemes on one
//! table; regression tests over whole-loop properties (`lab/tests/`).
//!
//! What it is not for: anything in real time or over a real network (that is the
//! sites' job), and it holds no control or simulation code of its own: it only
//! composes, records and judges.
//!
//! ## Use
//!
//! ```no_run
//! let req = teleop_lab::LabRequest {
//!     scenarios: vec!["scenarios/5.1-box-kfb-0ms.toml".into()],
//!     out: "lab-out".into(),
//!     seed: None,
//!     progress: true,
//! };
//! let report = teleop_lab::run(&req).expect("lab run");
//! println!("{}", report.table);
//! ```
//!
//! With no scenario the chapter 5 set shipped in `scenarios/` (compiled in, see
//! [`shipped`]) runs. Every scenario is parsed and validated before the first one
//! runs: nothing runs half-configured. The runs are spread over all cores
//! ([`run_jobs`] takes a thread count; [`pool`]); every file is the same bytes
//! whatever the count, and the table keeps the request's order.
//!
//! [`sweep`] runs scenarios over a grid of values of any of their numeric keys
//! (`teleop lab --sweep link.delay_ms=0:500:50 …`) and writes one table and a
//! plot per metric against the swept keys.
//!
//! ## Scenario files (TOML)
//!
//! Every table refuses unknown keys; errors name the file, line:column and the
//! dotted key (`scenarios/x.toml:12:1: key `link.delay_ms`: invalid value: …`).
//! `scenarios/README.md` documents every key; in short:
//!
//! | key / table | meaning |
//! |---|---|
//! | `name` | run name and output folder, `[A-Za-z0-9._-]+` |
//! | `description`, `experiment` | free text; `experiment` (`"5.1"`…) groups the table |
//! | `seed` | seed of every random source (default 1) |
//! | `duration_s`, `rate_hz` | simulated time (s) and fast-loop rate (default 1000 Hz) |
//! | `[scheme]` | `kind = "kfb" \| "peb" \| "wave" \| "wave_matrix" \| "tdpa"` and the scheme's gains (teleop-core) |
//! | `[supervisor]` | start-up, clutch, scaling, safety limits around every scheme (teleop-core) |
//! | `[devices.arm]`, `[devices.master]`, `[devices.sensor]` | simulated devices (teleop-core) |
//! | `[environment]` | `kind = "free_space" \| "box_lid" \| "stiff_surface"` and its parameters |
//! | `[operator]` | a scripted motion (`preset` or `script`) and the hand impedance |
//! | `[channel]` | `kind = "plain" \| "plain-hold" \| "csm" \| "wave-integral"`, `[channel.csm]`, `[channel.wave_integral]` |
//! | `[link]` | `delay_ms` (constant), or `profile = "…"` / `[link.emulator]` (teleop-net's emulator) |
//! | `[analysis]` | oscillation and stability thresholds |
//! | `[output]` | `decimate_hz`, `csv`, `plots` |
//! | `[frequency_response]` | a multisine frequency-response experiment ([`frequency`]) |
//! | `[zwidth]` | a Z-width sweep over delay, stiffness and damping ([`zwidth`]) |
//!
//! ## Output
//!
//! Under the output folder: `table.md` (the comparison table, also printed) and one
//! folder per scenario with `scenario.toml` (the file as run), `series.csv`
//! (columns in [`output::csv`]), `summary.json` ([`output::summary::Summary`]) and
//! `positions.svg`, `errors.svg`, `forces.svg`, `energy.svg`; with
//! `[frequency_response]` also `frequency.{csv,json,svg}`, with `[zwidth]`
//! `zwidth.{csv,md,svg}`.
//!
//! The felt stiffness of every scheme that renders contact is modelled from the
//! scenario's parameters and measured from the holds of a press-and-hold staircase
//! in [`stiffness`] (`docs/felt-stiffness.md`).

pub mod error;
pub mod frequency;
pub mod link;
pub mod metrics;
pub mod output;
pub mod pieces;
pub mod pool;
pub mod record;
pub mod runner;
pub mod scenario;
pub mod shipped;
pub mod stiffness;
pub mod sweep;
pub mod zwidth;

pub use error::{LabError, Location};
pub use output::summary::Summary;
pub use scenario::{LoadedScenario, Scenario};

use std::path::{Path, PathBuf};

/// What `teleop lab` asks for.
#[derive(Debug, Clone, Default)]
pub struct LabRequest {
    /// Scenario files; empty: the shipped chapter 5 set.
    pub scenarios: Vec<PathBuf>,
    /// Output folder (created; per-scenario folders inside).
    pub out: PathBuf,
    /// Overrides every scenario's seed.
    pub seed: Option<u64>,
    /// Show progress on stderr (one line per scenario and about every 10 % of long runs).
    pub progress: bool,
}

/// What a lab request produced.
#[derive(Debug, Clone)]
pub struct LabReport {
    /// One summary per scenario, in request order.
    pub summaries: Vec<Summary>,
    /// The comparison table (Markdown), also written as `table.md`.
    pub table: String,
    /// Where everything was written.
    pub out: PathBuf,
}

/// Loads and validates every scenario of the request (all before any runs).
pub fn load_all(req: &LabRequest) -> Result<Vec<LoadedScenario>, LabError> {
    let mut loaded = Vec::new();
    if req.scenarios.is_empty() {
        for (file, text) in shipped::CHAPTER5 {
            loaded.push(LoadedScenario::from_source(
                Path::new(file),
                text.to_string(),
            )?);
        }
    } else {
        for f in &req.scenarios {
            loaded.push(LoadedScenario::load(f)?);
        }
    }
    for (i, a) in loaded.iter().enumerate() {
        if let Some(b) = loaded[..i]
            .iter()
            .find(|b| b.scenario.name == a.scenario.name)
        {
            return Err(LabError::DuplicateName {
                name: a.scenario.name.clone(),
                first: b.file.clone(),
                second: a.file.clone(),
            });
        }
    }
    if let Some(seed) = req.seed {
        for l in &mut loaded {
            l.scenario.seed = seed;
        }
    }
    Ok(loaded)
}

/// Runs one validated scenario and writes its folder under `out`; returns its summary.
pub fn run_one(
    l: &LoadedScenario,
    out: &Path,
    progress: bool,
) -> Result<(Summary, record::Recording), LabError> {
    let s = &l.scenario;
    let (mut rig, mut info) = pieces::build(s)?;
    let name = s.name.clone();
    let mut report = |f: f64| {
        eprintln!("  {name}: {:>3.0} %", f * 100.0);
    };
    let long = s.duration_s >= 30.0;
    let mut probe = frequency::Probe::new(rig.as_mut(), s);
    let rec = runner::run_rig(
        s,
        &mut probe,
        info.force_scale,
        if progress && long {
            Some(&mut report)
        } else {
            None
        },
    );
    let probed = probe.finish();
    info.link_stats = rig.link_summary();
    let summary = output::summary::summarize(s, &info, &rec);
    let dir = out.join(&s.name);
    std::fs::create_dir_all(&dir).map_err(|source| LabError::Write {
        path: dir.clone(),
        source,
    })?;
    let write = |p: PathBuf, text: &str| {
        std::fs::write(&p, text).map_err(|source| LabError::Write { path: p, source })
    };
    write(dir.join("scenario.toml"), &l.source)?;
    if s.output.csv {
        output::csv::write_file(&dir.join("series.csv"), &rec.rows)?;
    }
    output::summary::write_file(&dir.join("summary.json"), &summary)?;
    if s.output.plots {
        output::plot::write_all(&dir, &s.name, &rec.rows, info.force_scale)?;
    }
    if let Some(report) = probed.and_then(|d| frequency::analyse(s, &info, &d)) {
        frequency::write(&dir, &report, s.output.plots)?;
    }
    if s.zwidth.is_some() {
        zwidth::run_and_write(l, &dir)?;
    }
    Ok((summary, rec))
}

/// How a run of many scenarios reports on stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Report {
    /// Nothing.
    Quiet,
    /// A line as each scenario starts, and about every 10 % of long runs.
    Lines,
    /// A progress bar over the runs ([`pool::Bar`]), for sweeps.
    Bar,
}

/// Runs validated scenarios on `jobs` threads (0: all cores), each writing its
/// folder under `out`; returns their summaries in the order given. The files are
/// the same bytes whatever `jobs` is (each run is a pure function of its
/// scenario and seed; see [`pool`]).
pub fn run_loaded(
    loaded: &[LoadedScenario],
    out: &Path,
    report: Report,
    jobs: usize,
) -> Result<Vec<Summary>, LabError> {
    std::fs::create_dir_all(out).map_err(|source| LabError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    let bar = (report == Report::Bar).then(|| pool::Bar::new(loaded.len()));
    pool::try_map(
        loaded,
        jobs,
        |l| l.scenario.duration_s * l.scenario.rate_hz,
        |i, l| {
            if report == Report::Lines {
                eprintln!(
                    "[{}/{}] {} ({} s simulated)",
                    i + 1,
                    loaded.len(),
                    l.scenario.name,
                    l.scenario.duration_s
                );
            }
            let r = run_one(l, out, report == Report::Lines).map(|(summary, _)| summary);
            if let Some(b) = &bar {
                b.tick();
            }
            r
        },
    )
}

/// Runs a lab request on all cores: [`run_jobs`] with every core.
pub fn run(req: &LabRequest) -> Result<LabReport, LabError> {
    run_jobs(req, 0)
}

/// Runs a lab request: loads and validates every scenario, runs them on `jobs`
/// threads (0: all cores), writes each run's folder and `table.md` (rows in
/// request order) under `req.out`.
pub fn run_jobs(req: &LabRequest, jobs: usize) -> Result<LabReport, LabError> {
    let loaded = load_all(req)?;
    let report = if req.progress {
        Report::Lines
    } else {
        Report::Quiet
    };
    let summaries = run_loaded(&loaded, &req.out, report, jobs)?;
    zwidth::write_comparison(&loaded, &req.out)?;
    let table = output::table::markdown(&summaries);
    let path = req.out.join("table.md");
    std::fs::write(&path, &table).map_err(|source| LabError::Write { path, source })?;
    Ok(LabReport {
        summaries,
        table,
        out: req.out.clone(),
    })
}
