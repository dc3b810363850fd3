//! `teleop master --config FILE`: the operator site's TOML.
//!
//! Sections: `[site]` (cell, metrics, series, watchdog; teleop-shell's
//! `SiteSection`), `[loop]`, `[zenoh]`, `[scheme]`, `[supervisor]`, `[channel]`
//! (the same sections as the robot's, which must match: the Hello compares them),
//! `[device]` (the simulated pantograph's `params`, an optional scripted
//! `estop_at_s`) and `[operator]` (preset or script, hand). Unknown keys are
//! refused; every error names the file, line and key. `examples/sites/master.toml`
//! is a commented example.

use crate::controller::MasterController;
use crate::device::SimMaster;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use teleop_core::scheme::{SchemeConfig, SupervisorConfig};
use teleop_core::sim::{HandParams, MasterParams, OperatorScript};
use teleop_shell::config::{ConfigError, invalid_or_flag};
use teleop_shell::net::ZenohSection;
use teleop_shell::rt::LoopConfig;
use teleop_shell::sections::{SiteSections, check_device_kind};
use teleop_shell::session::ChannelSection;
use teleop_shell::site::{SiteSection, SiteSpec};
use teleop_shell::snapshot::Role;

/// `[device]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeviceSection {
    /// `sim` (the only driver shipped) [`sim`].
    pub kind: Option<String>,
    /// `[device.params]`: the simulated pantograph (teleop-core's `MasterParams`).
    pub params: MasterParams,
    /// Scripted e-stop press, s after the operator's script starts [never].
    pub estop_at_s: Option<f64>,
    /// When the link goes, the displayed force fades to zero over this long (ms),
    /// 0 ..= 2000; 0 drops it in one tick [100].
    pub force_fade_ms: f64,
}

impl Default for DeviceSection {
    fn default() -> Self {
        DeviceSection {
            kind: None,
            params: MasterParams::default(),
            estop_at_s: None,
            force_fade_ms: 100.0,
        }
    }
}

pub use teleop_core::sim::OperatorPreset;

/// `[operator]`: the scripted operator of the simulated device.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperatorSection {
    /// A shipped motion [`press-and-glide`]; ignored when `script` is given.
    pub preset: OperatorPreset,
    /// Travel of each press (cm) [2].
    pub depth_cm: f64,
    /// Amplitude of `free-sinusoid` (cm) [3].
    pub amplitude_cm: f64,
    /// An explicit script (teleop-core's `OperatorScript`).
    pub script: Option<OperatorScript>,
    /// The hand (teleop-core's `HandParams`).
    pub hand: HandParams,
}

impl Default for OperatorSection {
    fn default() -> Self {
        OperatorSection {
            preset: OperatorPreset::PressAndGlide,
            depth_cm: 2.0,
            amplitude_cm: 3.0,
            script: None,
            hand: HandParams::default(),
        }
    }
}

impl OperatorSection {
    /// The script to play.
    pub fn script(&self) -> OperatorScript {
        if let Some(s) = &self.script {
            return s.clone();
        }
        self.preset.script(self.depth_cm, self.amplitude_cm)
    }
}

/// The operator site's configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MasterConfig {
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
    /// `[operator]`.
    #[serde(default)]
    pub operator: OperatorSection,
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

impl MasterConfig {
    /// Reads and validates `file`.
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let (mut c, source): (MasterConfig, String) = teleop_shell::config::load(file)?;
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
        if !(self.device.force_fade_ms.is_finite()
            && (0.0..=2000.0).contains(&self.device.force_fade_ms))
        {
            return Err(fail((
                "device.force_fade_ms".into(),
                format!(
                    "device.force_fade_ms must be in [0, 2000] ms, got {}",
                    self.device.force_fade_ms
                ),
            )));
        }
        self.device
            .params
            .validate()
            .map_err(|e| fail(("device.params".into(), e.to_string())))?;
        self.operator
            .hand
            .validate()
            .map_err(|e| fail(("operator.hand".into(), e.to_string())))?;
        self.operator
            .script()
            .validate()
            .map_err(|e| fail(("operator.script".into(), e.to_string())))?;
        Ok(())
    }

    /// What the file sets that this site does not use: the robot site's own
    /// `[supervisor]` keys (its contact-force guard, its tool speed limit, its
    /// friction compensation), which the Hellos do not compare; one line per
    /// key, naming file and line, for a warning at start-up.
    pub fn unused(&self) -> Vec<String> {
        let sup = &self.supervisor;
        let set = [
            ("contact_force_max_n", sup.contact_force_max_n.is_some()),
            ("tool_speed_max_m_s", sup.tool_speed_max_m_s.is_some()),
            ("slave_friction", sup.slave_friction.active()),
        ];
        set.iter()
            .filter(|(_, on)| *on)
            .map(|(key, _)| {
                let key = format!("supervisor.{key}");
                let place = match teleop_shell::config::key_line(&self.source, &key) {
                    0 => String::new(),
                    line => format!(":{line}"),
                };
                format!(
                    "{}{place}: `{key}` is the robot site's setting: this operator's site does not use it (set it in the robot's configuration)",
                    self.file.display()
                )
            })
            .collect()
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
    pub fn build(&self) -> Result<(SiteSpec, MasterController<SimMaster>), ConfigError> {
        let fail = |(key, msg): (String, String)| {
            invalid_or_flag(&self.file, &self.source, &self.overrides, &key, msg)
        };
        let rate = self.loop_cfg.rate_hz;
        let sections = self.sections();
        let (master, _slave) = sections.sides().map_err(fail)?;
        let driver = SimMaster::new(
            self.device.params.clone(),
            self.operator.script(),
            self.operator.hand.clone(),
            rate,
            self.device.estop_at_s,
        )
        .map_err(|e| fail(("device".into(), e)))?;
        let ctrl = MasterController::new(driver, master, 1.0 / rate)
            .with_force_fade(self.device.force_fade_ms * 1e-3);
        Ok((sections.spec(Role::Master), ctrl))
    }

    /// The site's controller around another driver (a real device, or the
    /// recorded readings of `teleop replay`): the same scheme side and force fade.
    pub fn controller_with<D: crate::device::MasterDriver>(
        &self,
        driver: D,
    ) -> Result<MasterController<D>, ConfigError> {
        let fail = |(key, msg): (String, String)| {
            invalid_or_flag(&self.file, &self.source, &self.overrides, &key, msg)
        };
        let (master, _slave) = self.sections().sides().map_err(fail)?;
        Ok(
            MasterController::new(driver, master, 1.0 / self.loop_cfg.rate_hz)
                .with_force_fade(self.device.force_fade_ms * 1e-3),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(text: &str) -> MasterConfig {
        let mut c: MasterConfig = teleop_shell::config::parse(Path::new("op.toml"), text).unwrap();
        c.file = PathBuf::from("op.toml");
        c.source = text.to_string();
        c.validate().unwrap();
        c
    }

    /// The robot site's own `[supervisor]` keys in the operator's file are
    /// named with their line (the site warns), and nothing else is.
    #[test]
    fn the_robots_own_keys_in_the_operators_file_are_named() {
        let c = config(
            "[scheme]\nkind = \"wave\"\n\n[supervisor]\nforce_scale = 0.25\ncontact_force_max_n = 40.0\ntool_speed_max_m_s = 0.1\n",
        );
        assert_eq!(
            c.unused(),
            [
                "op.toml:6: `supervisor.contact_force_max_n` is the robot site's setting: this operator's site does not use it (set it in the robot's configuration)",
                "op.toml:7: `supervisor.tool_speed_max_m_s` is the robot site's setting: this operator's site does not use it (set it in the robot's configuration)",
            ]
        );
        let c = config("[scheme]\nkind = \"wave\"\n\n[supervisor]\nforce_scale = 0.25\n");
        assert!(c.unused().is_empty());
        let shipped = include_str!("../../examples/sites/master.toml");
        assert!(config(shipped).unused().is_empty());
    }
}
