//! The robot's loop body: device → scheme slave side (with its safety) → device.

use crate::device::SlaveDriver;
use teleop_core::channel::Sample;
use teleop_core::energy::port_power;
use teleop_core::kinematics::crs::Crs;
use teleop_core::scheme::{BoxedSlave, pose_to_values};
use teleop_shell::clock::monotonic_ns;
use teleop_shell::site::{PoseFn, SiteController};
use teleop_shell::snapshot::Snapshot;

/// The robot site's controller.
pub struct SlaveController<D: SlaveDriver> {
    driver: D,
    side: BoxedSlave,
    crs: Crs,
    dt: f64,
    energy: f64,
    /// The F/T reading's bias for the displayed force: the first reading
    /// that is all numbers.
    bias: Option<[f64; 6]>,
    /// The arm's torque limits as its driver reports them, finite and ≥ 0
    /// (one that is not: 0).
    limits: [f64; 6],
    /// The arm's own e-stop input or its fault, at the last tick.
    device_estop: bool,
    /// Clamp each command to the driver's own limits (off only to replay a
    /// recording made before the clamp).
    driver_clamp: bool,
}

impl<D: SlaveDriver> SlaveController<D> {
    /// The arm `driver` and the scheme's slave side `side` at period `dt` (s).
    pub fn new(driver: D, side: BoxedSlave, dt: f64) -> Self {
        let limits = driver
            .torque_limits()
            .map(|l| if l.is_finite() { l.abs() } else { 0.0 });
        SlaveController {
            driver,
            side,
            crs: Crs::default(),
            dt,
            energy: 0.0,
            bias: None,
            limits,
            device_estop: false,
            driver_clamp: true,
        }
    }
}

impl<D: SlaveDriver> SlaveController<D> {
    /// Whether to clamp each command to the driver's own torque limits (on by
    /// default; off only to replay a recording made before the clamp).
    pub fn with_driver_clamp(mut self, on: bool) -> Self {
        self.driver_clamp = on;
        self
    }
}

impl<D: SlaveDriver> SiteController for SlaveController<D> {
    fn tick(&mut self, tick: u64, rx: Option<&Sample>, estop: bool, snap: &mut Snapshot) -> Sample {
        let d0 = monotonic_ns();
        let mut reading = self.driver.read();
        let d1 = monotonic_ns();
        let fault = self.driver.fault();
        let io = &mut snap.io;
        io.q[..6].copy_from_slice(&reading.q);
        io.wrench = reading.wrench;
        io.device_estop = reading.estop;
        io.fault = fault;
        io.estop = estop;
        io.rx = rx.copied();
        self.device_estop = reading.estop || fault;
        reading.estop |= estop || fault;
        let (mut cmd, out) = self.side.step(tick, &reading, rx);
        // Never more than the arm's driver says it takes, whatever the
        // configuration's limits (the supervisor saturates to those).
        if self.driver_clamp {
            teleop_shell::site::clamp_to(&mut cmd.tau, &self.limits);
        }
        let status = self.side.status();
        snap.io.tau[..6].copy_from_slice(&cmd.tau);
        snap.io.out = out;
        let d2 = monotonic_ns();
        self.driver.write(&cmd);
        let d3 = monotonic_ns();
        snap.device_ns = (d1 - d0) + (d3 - d2);
        let port = self.side.port();
        let p = port_power(&port);
        if p.is_finite() {
            self.energy += self.dt * p;
        }
        if self.bias.is_none() && reading.wrench.iter().all(|v| v.is_finite()) {
            self.bias = Some(reading.wrench);
        }
        let bias = self.bias.unwrap_or([0.0; 6]);
        snap.mode = status.mode;
        snap.events = status.events;
        snap.tracking_error = status.tracking_error;
        snap.port_power_w = p;
        snap.port_energy_j = self.energy;
        snap.f_env = self.driver.environment_wrench();
        snap.contact = self.driver.in_contact();
        for ((f, w), b) in snap.force.iter_mut().zip(&reading.wrench).zip(&bias) {
            *f = w - b;
        }
        out
    }

    fn pose_of(&self) -> Option<PoseFn> {
        let crs = self.crs;
        Some(Box::new(move |q| {
            let q6: [f64; 6] = core::array::from_fn(|i| q[i]);
            Some(pose_to_values(&crs.fk(&q6)))
        }))
    }

    fn restart(&mut self, clear_estop: bool) {
        self.side.restart(clear_estop);
    }

    fn warm(&mut self) {
        self.side.warm();
    }

    fn torque_limits(&self) -> Vec<f64> {
        self.driver.torque_limits().to_vec()
    }

    fn local_estop(&self) -> bool {
        self.device_estop
    }
}
