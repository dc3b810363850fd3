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

/// What the operator's site shows its operator this tick: a driver for real
/// hardware may light a lamp from it or ignore it; the simulated operator reacts
/// to it as a person watching the screen would.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiteView {
    /// This site's mode.
    pub mode: Mode,
    /// The link's state.
    pub link: LinkState,
    /// For how long (s) the robot has reported that it waits for a start-up while
    /// this site follows with the link up (its own safety stopped it, e.g. its
    /// contact-force guard, and it waits for a start-up); 0 otherwise. The site
    /// warns at 2 s.
    pub robot_waiting_s: f64,
}

/// A haptic master device.
pub trait MasterDriver: Send + 'static {
    /// This tick's readings (rad, button, e-stop).
    fn read(&mut self) -> MasterReading;
    /// Applies motor torques (N·m) for this tick; `view` is the site's state.
    fn write(&mut self, cmd: &MasterCommand, view: &SiteView);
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

/// After how long (s) of the robot waiting while this site follows the
/// simulated operator gives it a start-up: the site's warning and a person's
/// half second to read it.
const ROBOT_WAITING_REACT_S: f64 = teleop_shell::snapshot::PEER_WAITING_WARN_S + 0.5;

/// The simulated pantograph and its operator.
///
/// The operator's script starts when the link first engages (before that the hand
/// holds the handle with the button pressed, as a person waiting for the robot
/// would). When the site goes back to start-up after following (link lost, e-stop
/// cleared), the operator presses the button again after 0.5 s and releases it
/// 0.3 s later, inside the workspace: the start-up procedure of 5.6 item 3. When
/// the robot stops following on its own while this site follows (its
/// contact-force guard), the operator presses and releases the button the same
/// way 0.5 s after the site's warning ([`SiteView::robot_waiting_s`] at 2 s):
/// the start-up the robot waits for.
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

    fn write(&mut self, cmd: &MasterCommand, view: &SiteView) {
        let link = view.link;
        if self.script_t0.is_none() && matches!(link, LinkState::Engaged | LinkState::Degraded) {
            self.script_t0 = Some(self.t);
        }
        // Start-up again after following: press, then release, like a person would.
        match view.mode {
            Mode::Following
                if view.robot_waiting_s >= ROBOT_WAITING_REACT_S
                    && self.t >= self.repress_until + 0.5 =>
            {
                // The robot waits for a start-up: give it one.
                self.repress_until = self.t + 0.3;
                self.waiting_since = None;
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn view(mode: Mode, robot_waiting_s: f64) -> SiteView {
        SiteView {
            mode,
            link: LinkState::Engaged,
            robot_waiting_s,
        }
    }

    /// The scripted operator gives a robot that waits for a start-up one: 0.5 s
    /// after the site's warning (2 s) it presses the button for 0.3 s and
    /// releases it, and not before; a robot that waits less gets nothing.
    #[test]
    fn the_scripted_operator_answers_a_waiting_robot_with_a_start_up() {
        let mut m = SimMaster::new(
            MasterParams::default(),
            OperatorScript::press_and_glide(2.0),
            HandParams::default(),
            1000.0,
            None,
        )
        .unwrap();
        let cmd = MasterCommand::default();
        // Engaged and following, the script's own button released.
        let mut pressed = Vec::new();
        for k in 0..6000u32 {
            let waiting = if k < 1000 {
                0.0
            } else if k < 3000 {
                // The robot waits 2 s, then follows again (its samples clear).
                f64::from(k - 1000) * 1e-3
            } else {
                f64::from(k - 3000) * 1e-3
            };
            let script_button = m.operator.button(m.script_t());
            let r = m.read();
            pressed.push(r.button && !script_button);
            let mode = if r.button {
                Mode::Clutched
            } else {
                Mode::Following
            };
            // While the operator presses, the site clutches and the count ends.
            let waiting = if r.button { 0.0 } else { waiting };
            m.write(&cmd, &view(mode, waiting));
        }
        // Nothing for the robot that waited 2 s and then followed (k < 3000).
        assert!(!pressed[..3000].iter().any(|&p| p), "pressed too early");
        // The one that kept waiting: a press from 2.5 s on, for 0.3 s.
        let first = pressed.iter().position(|&p| p).expect("never pressed");
        assert!((5500..=5502).contains(&first), "pressed at tick {first}");
        // 0.3 s on a clock summed from 1 ms steps: 300 ticks, one either way.
        let len = pressed[first..].iter().take_while(|&&p| p).count();
        assert!((299..=301).contains(&len), "held for {len} ticks");
        assert!(!pressed[first + len..].iter().any(|&p| p), "pressed twice");
    }
}
