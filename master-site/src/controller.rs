//! The master's loop body: device → scheme master side → device, and the fade of
//! the force when the link goes (the only thing the site adds to the scheme).

use crate::device::{MasterDriver, SiteView};
use teleop_core::channel::Sample;
use teleop_core::energy::port_power;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::scheme::{BoxedMaster, Mode, pose_to_values};
use teleop_shell::clock::monotonic_ns;
use teleop_shell::link::LinkState;
use teleop_shell::site::{PoseFn, SiteController};
use teleop_shell::snapshot::Snapshot;

/// When the link goes, the force the operator felt fades to zero instead of
/// vanishing in one tick (a step in the displayed force jolts the hand): the
/// scheme's own torques of the last tick with the link up are added to its
/// start-up output with a weight falling linearly from 1 to 0 over the fade,
/// saturated to the device's limits. The fade lasts only while the site is in
/// start-up: following again, holding or an e-stop end it at once. It never
/// holds a received sample: it only releases what was already displayed.
#[derive(Debug, Clone)]
pub struct ForceFade {
    ticks: u64,
    held: [f64; 7],
    fading: Option<(u64, [f64; 7])>,
    was_up: bool,
}

impl ForceFade {
    /// A fade over `ticks` loop ticks (0: none).
    pub fn new(ticks: u64) -> Self {
        ForceFade {
            ticks,
            held: [0.0; 7],
            fading: None,
            was_up: false,
        }
    }

    /// Applies the fade to this tick's torques `tau` (the scheme's output); `up`:
    /// the link is engaged or degraded; `startup`: the site waits for start-up
    /// (where a lost link puts it); `limits`: per-joint |τ| limits (finite, ≥ 0).
    pub fn apply(&mut self, tau: &mut [f64; 7], up: bool, startup: bool, limits: &[f64; 7]) {
        let own = *tau;
        if !startup {
            self.fading = None;
        } else if self.was_up && !up && self.ticks > 0 {
            self.fading = Some((0, self.held));
        }
        if let Some((k, tau0)) = self.fading.as_mut() {
            if *k >= self.ticks {
                self.fading = None;
            } else {
                let w = 1.0 - *k as f64 / self.ticks as f64;
                for i in 0..7 {
                    let v = tau[i] + w * tau0[i];
                    tau[i] = if v.is_finite() {
                        v.clamp(-limits[i], limits[i])
                    } else {
                        0.0
                    };
                }
                *k += 1;
            }
        }
        if up {
            self.held = own.map(|v| if v.is_finite() { v } else { 0.0 });
        }
        self.was_up = up;
    }

    /// A fade is in progress.
    pub fn active(&self) -> bool {
        self.fading.is_some()
    }
}

/// The operator site's controller.
pub struct MasterController<D: MasterDriver> {
    driver: D,
    side: BoxedMaster,
    panto: Pantograph,
    dt: f64,
    energy: f64,
    fade: ForceFade,
    limits: [f64; 7],
    /// The robot's last received sample said it waits for a start-up.
    robot_waits: bool,
    /// Ticks this site has followed, the link up, while the robot did not.
    robot_waiting: u64,
    /// The device's own e-stop input or its fault, at the last tick.
    device_estop: bool,
    /// Clamp each command to the driver's own limits (off only to replay a
    /// recording made before the clamp).
    driver_clamp: bool,
}

impl<D: MasterDriver> MasterController<D> {
    /// The device `driver` and the scheme's master side `side` at period `dt` (s).
    pub fn new(driver: D, side: BoxedMaster, dt: f64) -> Self {
        // Limits as the fade needs them: finite and non-negative.
        let limits = driver
            .torque_limits()
            .map(|l| if l.is_finite() { l.abs() } else { 0.0 });
        MasterController {
            driver,
            side,
            panto: Pantograph::default(),
            dt,
            energy: 0.0,
            fade: ForceFade::new(0),
            limits,
            robot_waits: false,
            robot_waiting: 0,
            device_estop: false,
            driver_clamp: true,
        }
    }

    /// Whether to clamp each command to the driver's own torque limits (on by
    /// default; off only to replay a recording made before the clamp).
    pub fn with_driver_clamp(mut self, on: bool) -> Self {
        self.driver_clamp = on;
        self
    }

    /// Fades the force over `fade_s` seconds when the link goes.
    pub fn with_force_fade(mut self, fade_s: f64) -> Self {
        self.fade = ForceFade::new((fade_s / self.dt).round().max(0.0) as u64);
        self
    }
}

impl<D: MasterDriver> SiteController for MasterController<D> {
    fn tick(&mut self, tick: u64, rx: Option<&Sample>, estop: bool, snap: &mut Snapshot) -> Sample {
        let d0 = monotonic_ns();
        let mut reading = self.driver.read();
        let d1 = monotonic_ns();
        let fault = self.driver.fault();
        let io = &mut snap.io;
        io.q = reading.q;
        io.button = reading.button;
        io.device_estop = reading.estop;
        io.fault = fault;
        io.estop = estop;
        io.rx = rx.copied();
        self.device_estop = reading.estop || fault;
        reading.estop |= estop || fault;
        let (mut cmd, out) = self.side.step(tick, &reading, rx);
        let status = self.side.status();
        let up = matches!(snap.link, LinkState::Engaged | LinkState::Degraded);
        // Encoders that read no number end a fade at once: the supervisor
        // commands no torque then, and neither does the fade.
        let read = reading.q.iter().all(|v| v.is_finite());
        self.fade.apply(
            &mut cmd.tau,
            up,
            status.mode == Mode::WaitingForStart && read,
            &self.limits,
        );
        // Never more than the device says it takes, whatever the
        // configuration's limits (the supervisor saturates to those).
        if self.driver_clamp {
            teleop_shell::site::clamp_to(&mut cmd.tau, &self.limits);
        }
        snap.io.tau = cmd.tau;
        snap.io.out = out;
        // The robot sets its button bit while it waits for a start-up.
        if let Some(s) = rx {
            self.robot_waits = s.flags.button;
        }
        if status.mode == Mode::Following && up && self.robot_waits {
            self.robot_waiting += 1;
        } else {
            self.robot_waiting = 0;
        }
        let view = SiteView {
            mode: status.mode,
            link: snap.link,
            robot_waiting_s: self.robot_waiting as f64 * self.dt,
        };
        let d2 = monotonic_ns();
        self.driver.write(&cmd, &view);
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
        snap.peer_waiting_ticks = self.robot_waiting;
        snap.force = self.driver.displayed_wrench();
        out
    }

    fn pose_of(&self) -> Option<PoseFn> {
        let panto = self.panto;
        Some(Box::new(move |q| {
            panto.fk(q).ok().map(|p| pose_to_values(&p))
        }))
    }

    fn restart(&mut self, clear_estop: bool) {
        self.side.restart(clear_estop);
        // The robot's word from before the restart says nothing now.
        self.robot_waits = false;
        self.robot_waiting = 0;
    }

    fn warm(&mut self) {
        self.side.warm();
    }

    fn torque_limits(&self) -> Vec<f64> {
        self.limits.to_vec()
    }

    fn local_estop(&self) -> bool {
        self.device_estop
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: [f64; 7] = [1.0; 7];

    #[test]
    fn the_force_fades_linearly_to_zero_when_the_link_goes() {
        let mut f = ForceFade::new(100);
        let mut tau = [0.5; 7];
        f.apply(&mut tau, true, false, &LIM); // following
        assert_eq!(tau, [0.5; 7]);
        // Link lost: start-up, whose output is zero; the held torque fades.
        let mut felt = Vec::new();
        for _ in 0..120 {
            let mut t = [0.0; 7];
            f.apply(&mut t, false, true, &LIM);
            felt.push(t[0]);
        }
        assert!((felt[0] - 0.5).abs() < 1e-12, "first tick {}", felt[0]);
        assert!((felt[50] - 0.25).abs() < 1e-12, "half-way {}", felt[50]);
        assert!(felt.windows(2).all(|w| w[1] <= w[0]), "not monotone");
        assert_eq!(felt[100], 0.0);
        assert!(felt[100..].iter().all(|&x| x == 0.0));
        assert!(!f.active());
    }

    /// A driver the test reads out: its readings set by the test, the last
    /// command kept.
    struct Scripted {
        q: [f64; 7],
        button: bool,
        estop: bool,
        limit: f64,
        last: [f64; 7],
    }

    /// A wave scheme's master side at 1 kHz, and the handle's home pose.
    fn wave_master() -> (BoxedMaster, [f64; 7]) {
        use teleop_core::kinematics::crs::Crs;
        use teleop_core::scheme::{SchemeConfig, SupervisorConfig, build, wave::WaveConfig};
        let panto = Pantograph::default();
        let home = panto.ik(&panto.home_pose()).unwrap();
        let (side, _) = build(
            &SchemeConfig::Wave(WaveConfig::default()),
            1000.0,
            &SupervisorConfig::default(),
            panto,
            Crs::default(),
        )
        .unwrap();
        (side, home)
    }

    impl Scripted {
        fn at(q: [f64; 7], limit: f64) -> Self {
            Scripted {
                q,
                button: true,
                estop: false,
                limit,
                last: [0.0; 7],
            }
        }
    }

    impl MasterDriver for Scripted {
        fn read(&mut self) -> teleop_core::device::MasterReading {
            teleop_core::device::MasterReading {
                q: self.q,
                button: self.button,
                estop: self.estop,
            }
        }
        fn write(&mut self, cmd: &teleop_core::device::MasterCommand, _: &SiteView) {
            self.last = cmd.tau;
        }
        fn torque_limits(&self) -> [f64; 7] {
            [self.limit; 7]
        }
    }

    /// A wave master following a large wave on a driver with small torque
    /// limits (below the supervisor's own): the motors never get more than the
    /// driver says they take. The device's e-stop input latches the site's
    /// e-stop ([`SiteController::local_estop`]), which the site sends its peer.
    #[test]
    fn the_command_stays_within_the_drivers_own_limits_and_its_estop_is_the_sites() {
        let (side, home) = wave_master();
        let mut c = MasterController::new(Scripted::at(home, 0.01), side, 1e-3);
        let rx = Sample {
            value: [40.0, 0.0, -40.0, 0.0, 0.0, 0.0],
            ..Sample::default()
        };
        let mut snap = Snapshot {
            link: LinkState::Engaged,
            ..Snapshot::default()
        };
        let mut peak = 0.0_f64;
        for k in 0..300 {
            c.driver.button = k < 10;
            c.tick(k, Some(&rx), false, &mut snap);
            peak = c.driver.last.iter().fold(peak, |m, t| m.max(t.abs()));
            assert_eq!(snap.io.tau, c.driver.last, "recorded as written");
        }
        assert_eq!(snap.mode, Mode::Following);
        assert_eq!(
            peak, 0.01,
            "the command reached the driver's limit, no more"
        );
        assert!(!c.local_estop());
        c.driver.estop = true;
        c.tick(300, Some(&rx), false, &mut snap);
        assert!(c.local_estop());
        assert_eq!(c.driver.last, [0.0; 7]);
    }

    /// Encoders that read NaN while the force fades: the motors get no torque
    /// at once, and the fade does not come back with the next good reading.
    #[test]
    fn encoders_that_read_no_number_end_a_fade_at_once() {
        let (side, home) = wave_master();
        let driver = Scripted::at(home, 1.0);
        let mut c = MasterController::new(driver, side, 1e-3).with_force_fade(0.5);
        let rx = Sample {
            value: [2.0, 0.0, -2.0, 0.0, 0.0, 0.0],
            ..Sample::default()
        };
        let mut snap = Snapshot {
            link: LinkState::Engaged,
            ..Snapshot::default()
        };
        // Start-up (button pressed, then released at home), then following
        // against the received wave: a torque on the motors.
        for k in 0..300 {
            c.driver.button = k < 10;
            c.tick(k, Some(&rx), false, &mut snap);
        }
        assert_eq!(snap.mode, Mode::Following);
        let held = c.driver.last;
        assert!(held.iter().any(|t| t.abs() > 1e-3), "{held:?}");
        // The link goes: start-up, and the held torque fades.
        snap.link = LinkState::Lost;
        c.restart(false);
        for k in 300..310 {
            c.tick(k, None, false, &mut snap);
        }
        assert!(c.fade.active());
        assert!(c.driver.last.iter().any(|t| t.abs() > 1e-3));
        // The encoders read NaN: nothing on the motors, this tick and after.
        c.driver.q[2] = f64::NAN;
        c.tick(310, None, false, &mut snap);
        assert_eq!(c.driver.last, [0.0; 7]);
        c.driver.q = home;
        c.tick(311, None, false, &mut snap);
        assert_eq!(c.driver.last, [0.0; 7]);
        assert!(!c.fade.active());
    }

    #[test]
    fn leaving_start_up_ends_the_fade_and_a_fade_never_exceeds_the_limits() {
        let mut f = ForceFade::new(100);
        let mut tau = [0.9; 7];
        f.apply(&mut tau, true, false, &LIM);
        let mut t = [0.8; 7]; // start-up output on top of the held 0.9
        f.apply(&mut t, false, true, &LIM);
        assert_eq!(t, [1.0; 7], "saturated to the limits");
        // An e-stop (not start-up) cuts it at once.
        let mut t = [0.0; 7];
        f.apply(&mut t, false, false, &LIM);
        assert_eq!(t, [0.0; 7], "e-stop: no fade");
        assert!(!f.active());
        // The link back and following again mid-fade: the fade ends, nothing of
        // the old torque is added to the live one, and the held torque is the
        // scheme's own.
        let mut f = ForceFade::new(1000);
        let mut t = [0.6; 7];
        f.apply(&mut t, true, false, &LIM);
        for _ in 0..10 {
            let mut t = [0.0; 7];
            f.apply(&mut t, false, true, &LIM);
        }
        let mut t = [0.0; 7];
        f.apply(&mut t, true, true, &LIM); // link back, still in start-up: fading on
        assert!(f.active() && t[0] > 0.5);
        let mut t = [0.2; 7];
        f.apply(&mut t, true, false, &LIM); // start-up done: following
        assert_eq!(t, [0.2; 7]);
        assert!(!f.active());
        let mut t = [0.0; 7];
        f.apply(&mut t, false, true, &LIM); // lost again: fades from 0.2, not 0.6 + 0.2
        assert!((t[0] - 0.2).abs() < 1e-12, "{}", t[0]);
        // No fade configured: the force goes in one tick, as before.
        let mut g = ForceFade::new(0);
        let mut t = [0.5; 7];
        g.apply(&mut t, true, false, &LIM);
        let mut t = [0.0; 7];
        g.apply(&mut t, false, true, &LIM);
        assert_eq!(t, [0.0; 7]);
    }
}
