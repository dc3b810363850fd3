//! The configuration sections both sites share (`[site]`, `[loop]`, `[zenoh]`,
//! `[scheme]`, `[supervisor]`, `[channel]`), checked and turned into a
//! [`SiteSpec`] and the scheme's sides the same way for the operator's and the
//! robot's site. The site crates keep only their device sections.

use crate::net::ZenohSection;
use crate::rt::LoopConfig;
use crate::session::{self, ChannelSection};
use crate::site::{SiteSection, SiteSpec};
use crate::snapshot::Role;
use std::path::PathBuf;
use std::time::Duration;
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::scheme::{self, BoxedMaster, BoxedSlave, SchemeConfig, SupervisorConfig};

/// Borrowed views of the shared sections of one site's configuration.
#[derive(Debug, Clone, Copy)]
pub struct SiteSections<'a> {
    /// `[site]`.
    pub site: &'a SiteSection,
    /// `[loop]`.
    pub loop_cfg: &'a LoopConfig,
    /// `[zenoh]`.
    pub zenoh: &'a ZenohSection,
    /// `[scheme]`.
    pub scheme: &'a SchemeConfig,
    /// `[supervisor]`.
    pub supervisor: &'a SupervisorConfig,
    /// `[channel]`.
    pub channel: &'a ChannelSection,
    /// `[record]`.
    pub record: &'a crate::record::RecordSection,
    /// The file.
    pub file: &'a std::path::Path,
    /// Its text.
    pub source: &'a str,
    /// Command-line overrides applied on top of it (`KEY = value` lines).
    pub overrides: &'a str,
}

impl SiteSections<'_> {
    /// Checks every shared value; `Err((key, message))`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.site.validate()?;
        self.record.validate()?;
        self.loop_cfg.validate()?;
        self.zenoh.validate()?;
        self.scheme
            .validate()
            .map_err(|e| (e.config_key("scheme"), e.to_string()))?;
        self.supervisor
            .validate()
            .map_err(|e| (e.config_key("supervisor"), e.to_string()))?;
        session::check_channel(self.scheme, self.channel, self.loop_cfg.rate_hz)
    }

    /// The supervisor as the sites run it: its stale-command timeout no longer
    /// than the link watchdog.
    pub fn supervisor(&self) -> SupervisorConfig {
        let mut sup = self.supervisor.clone();
        sup.stale_timeout_s = sup.stale_timeout_s.min(self.site.watchdog_ms * 1e-3);
        sup
    }

    /// Both sides of the scheme (each site keeps its own); `Err((key, message))`.
    pub fn sides(&self) -> Result<(BoxedMaster, BoxedSlave), (String, String)> {
        scheme::build(
            self.scheme,
            self.loop_cfg.rate_hz,
            &self.supervisor(),
            Pantograph::default(),
            Crs::default(),
        )
        .map_err(|e| ("scheme".to_string(), e.to_string()))
    }

    /// The site's spec for `role`.
    pub fn spec(&self, role: Role) -> SiteSpec {
        let rate = self.loop_cfg.rate_hz;
        let (m2s, s2m) = session::endpoint_configs(self.scheme, self.channel, rate);
        let (ours, theirs) = match role {
            Role::Master => (m2s, s2m),
            Role::Slave => (s2m, m2s),
        };
        SiteSpec {
            role,
            cell: self.site.cell.clone(),
            loop_cfg: self.loop_cfg.clone(),
            zenoh: self.zenoh.clone(),
            metrics: self.site.metrics.as_ref().and_then(|m| m.parse().ok()),
            series: self.site.series.as_ref().map(PathBuf::from),
            hello: session::hello(self.scheme, self.supervisor, self.channel, rate),
            ours,
            theirs,
            watchdog_us: (self.site.watchdog_ms * 1000.0) as u64,
            degraded_us: (self.site.degraded_ms * 1000.0) as u64,
            duration: self.site.duration_s.map(Duration::from_secs_f64),
            state_hz: self.site.state_hz,
            progress: self.site.progress,
            record: self.record.clone(),
            config_file: self.file.to_path_buf(),
            config_text: self.source.to_string(),
            scheme_name: self.scheme.name().to_string(),
            overrides: self.overrides.to_string(),
        }
    }
}

/// Refuses a `[device] kind` other than the shipped simulation.
pub fn check_device_kind(kind: Option<&str>) -> Result<(), (String, String)> {
    match kind {
        None | Some("sim") => Ok(()),
        Some(k) => Err((
            "device.kind".into(),
            format!("device.kind {k:?} is not a known driver (known: \"sim\")"),
        )),
    }
}
