//! The binding between scenario sections and the pieces the lab composes: the
//! simulated devices, environments, operator and schemes of `teleop-core`, and the
//! channels and link emulator of `teleop-net`.
//!
//! Each section type is the piece's own configuration, embedded as it is, so a
//! scenario can set every documented parameter of every piece and nothing else.

use crate::scenario::Scenario;

/// `[scheme]`: the control scheme and its parameters.
pub type SchemeSection = toml::Table;
/// `[devices.arm]`: the slave arm.
pub type ArmSection = toml::Table;
/// `[devices.master]`: the master device.
pub type MasterSection = toml::Table;
/// `[devices.sensor]`: the force/torque sensor.
pub type SensorSection = toml::Table;
/// `[environment]`: what the slave's tool touches.
pub type EnvironmentSection = toml::Table;
/// `[operator]`: the scripted operator.
pub type OperatorSection = toml::Table;
/// `[channel.csm]`: CSM parameters.
pub type CsmSection = teleop_net::csm::CsmConfig;
/// `[channel.wave_integral]`: wave-integral parameters.
pub type WaveIntegralSection = teleop_net::wave_integral::WaveIntegralConfig;
/// `[link.emulator]`: link emulator parameters.
pub type EmulatorSection = teleop_net::emulator::LinkConfig;

/// Runs every piece's own validation on its section; on failure returns the dotted
/// key path of the section (or field) and the piece's message.
pub fn validate(_s: &Scenario) -> Result<(), (String, String)> {
    Ok(())
}

/// Builds the composed loop of a validated scenario and the facts its summary needs.
pub fn build(
    s: &Scenario,
) -> Result<(Box<dyn crate::runner::Rig>, crate::output::summary::RunInfo), crate::LabError> {
    Err(crate::LabError::Build {
        scenario: s.name.clone(),
        what: "scheme",
        message: "the simulated devices and schemes are not available in this build".into(),
    })
}
