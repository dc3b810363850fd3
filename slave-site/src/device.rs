//! The arm as the site sees it.
//!
//! A driver for a real arm implements [`SlaveDriver`]: `read` returns the joint
//! angles θ1…θ6 (rad, encoders, in the DH convention of the README), the
//! force/torque sensor's wrench in the base frame (N, N·m, bias included: the
//! supervisor removes it at start-up) and the local e-stop input; `write` applies
//! joint torques (N·m at the joint, already through the supervisor's limits);
//! `fault` reports an amplifier or encoder fault, which the site treats as an
//! e-stop. Both run on the real-time thread once per tick: no blocking, no
//! allocation, no logging. [`SimSlave`] is the default: teleop-core's simulated
//! CRS A465 with its environment and sensor, stepped by one period per tick.

use teleop_core::device::{SlaveCommand, SlaveReading};
use teleop_core::rng::Rng;
use teleop_core::sim::{
    ArmParams, Environment, EnvironmentConfig, EnvironmentKind, FtSensor, FtSensorConfig, SlaveArm,
};

/// A robot arm with a force/torque sensor.
pub trait SlaveDriver: Send + 'static {
    /// This tick's readings.
    fn read(&mut self) -> SlaveReading;
    /// Applies joint torques (N·m) for this tick.
    fn write(&mut self, cmd: &SlaveCommand);
    /// Joint torque limits (N·m).
    fn torque_limits(&self) -> [f64; 6];
    /// A device fault, if any (the site e-stops on it).
    fn fault(&self) -> bool {
        false
    }
    /// The wrench the environment exerts on the tool (N, N·m): the simulation's
    /// true value; on hardware, the sensor reading.
    fn environment_wrench(&self) -> [f64; 6];
    /// The tool touches something (simulation: the environment says so).
    fn in_contact(&self) -> bool;
}

/// The simulated arm, environment and sensor.
pub struct SimSlave {
    arm: SlaveArm,
    env: EnvironmentKind,
    sensor: FtSensor,
    dt: f64,
    f_env: [f64; 6],
    torque_max: [f64; 6],
}

impl SimSlave {
    /// A simulated arm starting at `q0` (rad) at rate `rate_hz`.
    pub fn new(
        params: ArmParams,
        q0: [f64; 6],
        env: &EnvironmentConfig,
        sensor: FtSensorConfig,
        seed: u64,
        rate_hz: f64,
        torque_max: [f64; 6],
    ) -> Result<Self, String> {
        Ok(SimSlave {
            arm: SlaveArm::try_new(params, q0).map_err(|e| e.to_string())?,
            env: env.build().map_err(|e| e.to_string())?,
            sensor: FtSensor::try_new(sensor, Rng::new(seed)).map_err(|e| e.to_string())?,
            dt: 1.0 / rate_hz,
            f_env: [0.0; 6],
            torque_max,
        })
    }
}

impl SlaveDriver for SimSlave {
    fn read(&mut self) -> SlaveReading {
        let tool = self.arm.tool_pose();
        let twist = self.arm.tool_twist();
        self.f_env = self.env.wrench(&tool, &twist, self.dt);
        SlaveReading {
            q: self.arm.encoders(),
            wrench: self.sensor.read(&self.f_env),
            estop: false,
        }
    }

    fn write(&mut self, cmd: &SlaveCommand) {
        self.arm.step(self.dt, &cmd.tau, &self.f_env);
    }

    fn torque_limits(&self) -> [f64; 6] {
        self.torque_max
    }

    fn environment_wrench(&self) -> [f64; 6] {
        self.f_env
    }

    fn in_contact(&self) -> bool {
        self.env.in_contact()
    }
}
