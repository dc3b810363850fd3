//! The master device as the site sees it.
//!
//! A driver for real hardware implements [`MasterDriver`]: `read` returns the 7
//! joint angles in the order of `teleop_core::device::MasterReading` (rad, from the
//! encoders), the operator's button and the local e-stop input; `write` applies
//! motor torques (N·m, already saturated by the supervisor to
//! [`MasterDriver::torque_limits`]); `fault` reports a device fault (amplifier,
//! encoder), which the site treats as an e-stop. Both are called once per tick on
//! the real-time thread: they must not block, allocate or log. [`SimMaster`] is
//! the default: teleop-core's simulated pantograph held by its scripted operator,
//! stepped by one period per tick.

use teleop_core::device::{MasterCommand, MasterReading};
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::scheme::Mode;
use teleop_core::sim::{HandParams, MasterDevice, MasterParams, Operator, OperatorScript};
use teleop_shell::link::LinkState;

/// A haptic master device.
pub trait MasterDriver: Send + 'static {
    /// This tick's readings (rad, button, e-stop).
    fn read(&mut self) -> MasterReading;
    /// Applies motor torques (N·m) for this tick; `mode` and `link` are the site's
    /// state (a simulated operator reacts to them as a person watching the screen
    /// would).
    fn write(&mut self, cmd: &MasterCommand, mode: Mode, link: LinkState);
    /// Motor torque limits per joint (N·m).
    fn torque_limits(&self) -> [f64; 7];
    /// A device fault, if any (the site e-stops on it).
    fn fault(&self) -> bool {
        false
    }
    /// The wrench the last command put on the handle (N, N·m), for display and
    /// metrics; zeros if the driver cannot tell.
    fn displayed_wrench(&self) -> [f64; 6] {
        [0.0; 6]
    }
}

/// The simulated pantograph and its operator.
///
/// The operator's script starts when the link first engages (before that the hand
/// holds the handle with the button pressed, as a person waiting for the robot
/// would). When the site goes back to start-up after following (link lost, e-stop
/// cleared), the operator presses the button again after 0.5 s and releases it
/// 0.3 s later, inside the workspace: the start-up procedure of 5.6 item 3.
pub struct SimMaster {
    device: MasterDevice<Pantograph>,
    operator: Operator,
    dt: f64,
    t: f64,
    script_t0: Option<f64>,
    waiting_since: Option<f64>,
    repress_until: f64,
    was_following: bool,
    last_wrench: [f64; 6],
    estop_at_s: Option<f64>,
}

impl SimMaster {
    /// A simulated master at rate `rate_hz`.
    pub fn new(
        params: MasterParams,
        script: OperatorScript,
        hand: HandParams,
        rate_hz: f64,
        estop_at_s: Option<f64>,
    ) -> Result<Self, String> {
        let panto = Pantograph::default();
        let device = MasterDevice::new(params, panto.home_pose()).map_err(|e| e.to_string())?;
        let operator = Operator::try_new(script, hand).map_err(|e| e.to_string())?;
        Ok(SimMaster {
            device,
            operator,
            dt: 1.0 / rate_hz,
            t: 0.0,
            script_t0: None,
            waiting_since: None,
            repress_until: -1.0,
            was_following: false,
            last_wrench: [0.0; 6],
            estop_at_s,
        })
    }

    fn script_t(&self) -> f64 {
        self.script_t0.map_or(0.0, |t0| self.t - t0)
    }
}

impl MasterDriver for SimMaster {
    fn read(&mut self) -> MasterReading {
        let st = self.script_t();
        let button =
            self.operator.button(st) || self.t < self.repress_until || self.script_t0.is_none();
        let estop = self
            .estop_at_s
            .is_some_and(|at| st >= at && self.script_t0.is_some());
        MasterReading {
            q: self.device.encoders(),
            button,
            estop,
        }
    }

    fn write(&mut self, cmd: &MasterCommand, mode: Mode, link: LinkState) {
        if self.script_t0.is_none() && matches!(link, LinkState::Engaged | LinkState::Degraded) {
            self.script_t0 = Some(self.t);
        }
        // Start-up again after following: press, then release, like a person would.
        match mode {
            Mode::Following | Mode::Clutched => {
                self.was_following = true;
                self.waiting_since = None;
            }
            Mode::WaitingForStart
                if self.was_following
                    && matches!(link, LinkState::Engaged | LinkState::Degraded) =>
            {
                let since = *self.waiting_since.get_or_insert(self.t);
                if self.t - since >= 0.5 && self.t >= self.repress_until + 0.5 {
                    self.repress_until = self.t + 0.3;
                    self.waiting_since = None;
                }
            }
            _ => self.waiting_since = None,
        }
        let hand = self
            .operator
            .wrench(self.script_t(), &self.device.pose(), &self.device.twist());
        self.last_wrench = self.device.step(self.dt, &cmd.tau, &hand);
        self.t += self.dt;
    }

    fn torque_limits(&self) -> [f64; 7] {
        self.device.torque_limits()
    }

    fn displayed_wrench(&self) -> [f64; 6] {
        self.last_wrench
    }
}
