//! `teleop master` and `teleop slave`: load the config, apply the flags, validate
//! everything before anything starts, run the site in a multi-threaded runtime.

use anyhow::Context;
use std::path::PathBuf;

/// Flags both sites take; each overrides its config key.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SiteFlags {
    /// The site's TOML configuration.
    #[arg(long)]
    pub config: PathBuf,
    /// `[site] cell`.
    #[arg(long)]
    pub cell: Option<String>,
    /// `[site] metrics`: Prometheus endpoint address.
    #[arg(long)]
    pub metrics: Option<String>,
    /// `[site] series`: per-tick CSV file.
    #[arg(long)]
    pub series: Option<String>,
    /// `[site] duration_s`.
    #[arg(long)]
    pub duration: Option<f64>,
    /// `[zenoh] listen` (repeatable; replaces the config's list).
    #[arg(long)]
    pub listen: Vec<String>,
    /// `[zenoh] connect` (repeatable; replaces the config's list).
    #[arg(long)]
    pub connect: Vec<String>,
    /// `[site] progress`: one line per second on stderr.
    #[arg(long)]
    pub progress: bool,
    /// `[record] path`: record the session to this MCAP file.
    #[arg(long)]
    pub record: Option<String>,
    /// Logs as JSON lines.
    #[arg(long)]
    pub log_json: bool,
}

impl SiteFlags {
    /// The flags that override the file, as `KEY = value` lines (for the recording).
    fn overrides(&self) -> String {
        let mut o = String::new();
        let mut line = |k: &str, v: String| o.push_str(&format!("{k} = {v}\n"));
        if let Some(v) = &self.cell {
            line("site.cell", format!("{v:?}"));
        }
        if let Some(v) = &self.metrics {
            line("site.metrics", format!("{v:?}"));
        }
        if let Some(v) = &self.series {
            line("site.series", format!("{v:?}"));
        }
        if let Some(v) = self.duration {
            line("site.duration_s", format!("{v:?}"));
        }
        if !self.listen.is_empty() {
            line("zenoh.listen", format!("{:?}", self.listen));
        }
        if !self.connect.is_empty() {
            line("zenoh.connect", format!("{:?}", self.connect));
        }
        if self.progress {
            line("site.progress", "true".into());
        }
        if let Some(v) = &self.record {
            line("record.path", format!("{v:?}"));
        }
        o
    }
}

macro_rules! apply_flags {
    ($cfg:expr, $f:expr) => {{
        let c = &mut $cfg;
        let f = $f;
        if let Some(v) = &f.cell {
            c.site.cell = v.clone();
        }
        if let Some(v) = &f.metrics {
            c.site.metrics = Some(v.clone());
        }
        if let Some(v) = &f.series {
            c.site.series = Some(v.clone());
        }
        if let Some(v) = f.duration {
            c.site.duration_s = Some(v);
        }
        if !f.listen.is_empty() {
            c.zenoh.listen = f.listen.clone();
        }
        if !f.connect.is_empty() {
            c.zenoh.connect = f.connect.clone();
        }
        c.site.progress |= f.progress;
        if let Some(v) = &f.record {
            c.record.path = Some(v.clone());
        }
        c.overrides = f.overrides();
    }};
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    // Zenoh needs a multi-threaded runtime.
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

fn report(r: &teleop_shell::site::SiteReport) {
    let l = &r.last;
    tracing::info!(
        ticks = r.timing.ticks,
        deadline_misses = r.timing.deadline_misses,
        overruns = r.timing.overruns,
        sent = l.sent,
        received = l.rx.datagrams,
        accepted = l.rx.accepted,
        refused = l.rx.refused(),
        lost = l.lost,
        "site stopped"
    );
}

/// `teleop master`.
pub fn master(flags: SiteFlags) -> anyhow::Result<()> {
    teleop_shell::logging::init(flags.log_json);
    let mut cfg = teleop_master_site::MasterConfig::load(&flags.config)?;
    apply_flags!(cfg, &flags);
    cfg.validate()?;
    for unused in cfg.unused() {
        tracing::warn!("{unused}");
    }
    let r = runtime()?.block_on(teleop_master_site::run(cfg))?;
    report(&r);
    Ok(())
}

/// `teleop slave`.
pub fn slave(flags: SiteFlags) -> anyhow::Result<()> {
    teleop_shell::logging::init(flags.log_json);
    let mut cfg = teleop_slave_site::SlaveConfig::load(&flags.config)?;
    apply_flags!(cfg, &flags);
    cfg.validate()?;
    let r = runtime()?.block_on(teleop_slave_site::run(cfg))?;
    report(&r);
    Ok(())
}
