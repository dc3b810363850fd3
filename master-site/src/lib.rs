//! The operator's site: the haptic master device behind [`device::MasterDriver`]
//! (the simulated twin pantograph with a scripted operator by default), the
//! scheme's master side from `teleop-core`, and the site shell of `teleop-shell`.
//!
//! This crate adds no control law and no safety rule: [`controller::MasterController`]
//! reads the device, calls the scheme's master side (the same `MasterRunner` the
//! lab runs) and writes the device. Configuration is [`config::MasterConfig`].

pub mod config;
pub mod controller;
pub mod device;

pub use config::MasterConfig;

/// Runs the operator's site with `cfg` until its duration ends or a signal stops it.
pub async fn run(
    cfg: MasterConfig,
) -> Result<teleop_shell::site::SiteReport, teleop_shell::ShellError> {
    let (spec, controller) = cfg.build()?;
    teleop_shell::site::run_site(spec, controller).await
}
