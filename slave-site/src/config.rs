//! `teleop slave --config FILE`: the robot site's TOML.
//!
//! Sections: `[site]` (cell, metrics, series, watchdog; teleop-shell's
//! `SiteSection`), `[loop]`, `[zenoh]`, `[scheme]`, `[supervisor]`, `[channel]`
//! (the same sections as the robot's, which must match: the Hello compares them),
//! `[device]` (the simulated arm: `q0`, `params`, `[device.sensor]`, `seed`) and
//! `[environment]`. Unknown keys are refused; every error names the file, line
//! and key. `examples/sites/slave.toml` is a commented example.

use crate::controller::SlaveController;
use crate::device::SimSlave;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use teleop_core::scheme::{SchemeConfig, SupervisorConfig};
use teleop_core::sim::{ArmParams, EnvironmentConfig, FtSensorConfig};
use teleop_shell::config::{ConfigError, invalid_or_flag};
use teleop_shell::net::ZenohSection;
use teleop_shell::rt::LoopConfig;
use teleop_shell::sections::{SiteSections, check_device_kind};
use teleop_shell::session::ChannelSection;
use teleop_shell::site::{SiteSection, SiteSpec};
use teleop_shell::snapshot::Role;

/// `[device]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeviceSection {
    /// `sim` (the only driver shipped) [`sim`].
    pub kind: Option<String>,
    /// Initial joint angles θ1…θ6 (rad) [tool pointing down at about (37, 0, 55) cm].
    pub q0: Option<[f64; 6]>,
    /// `[device.params]`: the simulated arm (teleop-core's `ArmParams`).
    pub params: ArmParams,
    /// `[device.sensor]`: the force/torque sensor (teleop-core's `FtSensorConfig`).
    pub sensor: FtSensorConfig,
    /// Seed of the sensor's noise [1].
    pub seed: Option<u64>,
}

/// The robot site's configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlaveConfig {
    /// `[site]`.
    #[serde(default)]
    pub site: SiteSection,
    /// `[loop]`.
    #[serde(default, rename = "loop")]
    pub loop_cfg: LoopConfig,
    /// `[zenoh]`.
    #[serde(default)]
    pub zenoh: ZenohSection,
    /// `[scheme]`.
    pub scheme: SchemeConfig,
    /// `[supervisor]`.
    #[serde(default)]
    pub supervisor: SupervisorConfig,
    /// `[channel]`.
    #[serde(default)]
    pub channel: ChannelSection,
    /// `[device]`.
    #[serde(default)]
    pub device: DeviceSection,
    /// `[environment]`: `kind = "free_space" | "box_lid" | "stiff_surface"` and its
    /// parameters (teleop-core's `EnvironmentConfig`).
    #[serde(default)]
    pub environment: EnvironmentConfig,
    /// `[record]`: session recording.
    #[serde(default)]
    pub record: teleop_shell::record::RecordSection,
    /// The file it came from.
    #[serde(skip)]
    pub file: PathBuf,
    /// Command-line overrides applied on top of the file (`KEY = value` lines,
    /// for the recording).
    #[serde(skip)]
    pub overrides: String,
    /// Its text.
    #[serde(skip)]
    pub source: String,
}

impl SlaveConfig {
    /// Reads and validates `file`.
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let (mut c, source): (SlaveConfig, String) = teleop_shell::config::load(file)?;
        c.file = file.to_path_buf();
        c.source = source;
        c.validate()?;
        Ok(c)
    }

    /// Checks every value; the error names the key and its line.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let fail = |(key, msg): (String, String)| {
            invalid_or_flag(&self.file, &self.source, &self.overrides, &key, msg)
        };
        self.sections().validate().map_err(fail)?;
        check_device_kind(self.device.kind.as_deref()).map_err(fail)?;
        self.device
            .params
            .validate()
            .map_err(|e| fail(("device.params".into(), e.to_string())))?;
        self.device
            .sensor
            .validate()
            .map_err(|e| fail(("device.sensor".into(), e.to_string())))?;
        if let Some(q0) = self.device.q0
            && let Some(v) = q0
                .iter()
                .find(|v| !v.is_finite() || v.abs() > std::f64::consts::TAU)
        {
            return Err(fail((
                "device.q0".into(),
                format!("device.q0 must hold finite angles within ±2π rad, got {v}"),
            )));
        }
        self.environment
            .validate()
            .map_err(|e| fail(("environment".into(), e.to_string())))?;
        Ok(())
    }

    /// The shared sections.
    pub fn sections(&self) -> SiteSections<'_> {
        SiteSections {
            site: &self.site,
            loop_cfg: &self.loop_cfg,
            zenoh: &self.zenoh,
            scheme: &self.scheme,
            supervisor: &self.supervisor,
            channel: &self.channel,
            record: &self.record,
            file: &self.file,
            source: &self.source,
            overrides: &self.overrides,
        }
    }

    /// The site spec and the controller.
    pub fn build(&self) -> Result<(SiteSpec, SlaveController<SimSlave>), ConfigError> {
        let fail = |(key, msg): (String, String)| {
            invalid_or_flag(&self.file, &self.source, &self.overrides, &key, msg)
        };
        let rate = self.loop_cfg.rate_hz;
        let sections = self.sections();
        let (_master, slave) = sections.sides().map_err(fail)?;
        let driver = SimSlave::new(
            self.device.params.clone(),
            self.device
                .q0
                .unwrap_or_else(teleop_core::sim::arm::tool_down_q0),
            &self.environment,
            self.device.sensor.clone(),
            self.device.seed.unwrap_or(1),
            rate,
            sections.supervisor().joint_torque_max,
        )
        .map_err(|e| fail(("device".into(), e)))?;
        Ok((
            sections.spec(Role::Slave),
            SlaveController::new(driver, slave, 1.0 / rate),
        ))
    }

    /// The site's controller around another driver (a real arm, or the recorded
    /// readings of `teleop replay`): the same scheme side with its safety.
    pub fn controller_with<D: crate::device::SlaveDriver>(
        &self,
        driver: D,
    ) -> Result<SlaveController<D>, ConfigError> {
        let fail = |(key, msg): (String, String)| {
            invalid_or_flag(&self.file, &self.source, &self.overrides, &key, msg)
        };
        let (_master, slave) = self.sections().sides().map_err(fail)?;
        Ok(SlaveController::new(
            driver,
            slave,
            1.0 / self.loop_cfg.rate_hz,
        ))
    }
}
