//! The master's loop body: device → scheme master side → device, nothing else.

use crate::device::MasterDriver;
use teleop_core::channel::Sample;
use teleop_core::energy::port_power;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::scheme::{BoxedMaster, pose_to_values};
use teleop_shell::clock::monotonic_ns;
use teleop_shell::site::SiteController;
use teleop_shell::snapshot::Snapshot;

/// The operator site's controller.
pub struct MasterController<D: MasterDriver> {
    driver: D,
    side: BoxedMaster,
    panto: Pantograph,
    dt: f64,
    energy: f64,
}

impl<D: MasterDriver> MasterController<D> {
    /// The device `driver` and the scheme's master side `side` at period `dt` (s).
    pub fn new(driver: D, side: BoxedMaster, dt: f64) -> Self {
        MasterController {
            driver,
            side,
            panto: Pantograph::default(),
            dt,
            energy: 0.0,
        }
    }
}

impl<D: MasterDriver> SiteController for MasterController<D> {
    fn tick(&mut self, tick: u64, rx: Option<&Sample>, estop: bool, snap: &mut Snapshot) -> Sample {
        let d0 = monotonic_ns();
        let mut reading = self.driver.read();
        let d1 = monotonic_ns();
        reading.estop |= estop || self.driver.fault();
        let (cmd, out) = self.side.step(tick, &reading, rx);
        let status = self.side.status();
        let d2 = monotonic_ns();
        self.driver.write(&cmd, status.mode, snap.link);
        let d3 = monotonic_ns();
        snap.device_ns = (d1 - d0) + (d3 - d2);
        let port = self.side.port();
        let p = port_power(&port);
        if p.is_finite() {
            self.energy += self.dt * p;
        }
        snap.mode = status.mode;
        snap.events = status.events;
        snap.port_power_w = p;
        snap.port_energy_j = self.energy;
        snap.force = self.driver.displayed_wrench();
        if let Ok(pose) = self.panto.fk(&reading.q) {
            snap.pose = pose_to_values(&pose);
        }
        out
    }

    fn restart(&mut self, clear_estop: bool) {
        self.side.restart(clear_estop);
    }
}
