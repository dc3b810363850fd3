//! The robot's site: the arm behind [`device::SlaveDriver`] (the simulated CRS
//! A465 with its environment and force/torque sensor by default), the scheme's
//! slave side from `teleop-core`, and the site shell of `teleop-shell`.
//!
//! Safety is local and is teleop-core's supervisor (`SlaveRunner`: table 4.3
//! joint limits, velocity and torque limits, stale commands, non-finite input →
//! hold, the latched e-stop), run unchanged here, with the shell's link gate in
//! front of it: no sample reaches it unless the link is engaged or degraded, and
//! after the link is lost it holds until the master's start-up is seen again.

pub mod config;
pub mod controller;
pub mod device;

pub use config::SlaveConfig;

/// Runs the robot's site with `cfg` until its duration ends or a signal stops it.
pub async fn run(
    cfg: SlaveConfig,
) -> Result<teleop_shell::site::SiteReport, teleop_shell::ShellError> {
    let (spec, controller) = cfg.build()?;
    teleop_shell::site::run_site(spec, controller).await
}
