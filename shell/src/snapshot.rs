//! What the loop thread reports after every tick: one [`Snapshot`], copied into a
//! ring (no allocation), from which the async side feeds the metrics, the state
//! stream, the series file and the live view.

use crate::link::LinkState;
use teleop_core::scheme::{Mode, SafetyEvents};
use teleop_net::endpoint::ReceiveStats;

/// Which site.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Role {
    /// The operator's site (haptic master).
    #[default]
    Master,
    /// The robot's site (slave arm).
    Slave,
}

impl Role {
    /// `master` or `slave` (keys, labels, file names).
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Master => "master",
            Role::Slave => "slave",
        }
    }
    /// The other site.
    pub fn peer(self) -> Role {
        match self {
            Role::Master => Role::Slave,
            Role::Slave => Role::Master,
        }
    }
}

/// After how long (s) of a robot waiting for a start-up while it follows the
/// operator's site warns ([`Snapshot::peer_waiting_ticks`]).
pub const PEER_WAITING_WARN_S: f64 = 2.0;

/// How many safety counters [`safety_counts`] lists.
pub const SAFETY_COUNTERS: usize = 8;

/// The safety counters by name (the metrics' `kind` label, the recording's
/// events), in a fixed order.
pub fn safety_counts(e: &SafetyEvents) -> [(&'static str, u64); SAFETY_COUNTERS] {
    [
        ("non_finite_input", e.non_finite_input),
        ("stale_command", e.stale_command),
        ("ik_infeasible", e.ik_infeasible),
        ("joint_limit", e.joint_limit),
        ("velocity_limit", e.velocity_limit),
        ("saturated", e.saturated),
        ("kinematics_fault", e.kinematics_fault),
        ("force_limit", e.force_limit),
    ]
}

/// The mode as a lower-case name.
pub fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::WaitingForStart => "waiting_for_start",
        Mode::Following => "following",
        Mode::Clutched => "clutched",
        Mode::Holding => "holding",
        Mode::EStopped => "estopped",
        Mode::ForceLimited => "force_limited",
    }
}

/// One tick as the loop saw it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Snapshot {
    /// Tick index.
    pub tick: u64,
    /// Start of the tick (ns, monotonic clock shared by the host's processes).
    pub t_ns: u64,
    /// Time since the previous tick's start (ns).
    pub period_ns: u64,
    /// Controller compute time this tick: receive, scheme, send (ns).
    pub compute_ns: u64,
    /// Device time this tick: read and write (for the simulated devices, the
    /// simulation step) (ns).
    pub device_ns: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Overruns so far.
    pub overruns: u64,
    /// The side's mode.
    pub mode: Mode,
    /// The link's state.
    pub link: LinkState,
    /// Times the link went to `lost` in this session.
    pub link_losses: u64,
    /// Session id in use (0: none).
    pub session: u64,
    /// E-stop latched at this site.
    pub estop: bool,
    /// Power into the channel at this port (master) or out of it (slave), W.
    pub port_power_w: f64,
    /// Cumulative port energy (J): T·Σ port power since the site started.
    pub port_energy_j: f64,
    /// Local passivity margin of the receiving block (J): wave integral: energy
    /// received minus energy released, summed over DOF; NaN where the block keeps
    /// no ledger.
    pub margin_j: f64,
    /// Device pose by forward kinematics of its encoders: x y z (cm), yaw pitch roll (rad).
    pub pose: [f64; 6],
    /// Master: the force displayed at the handle (N, N·m). Slave: the F/T reading,
    /// bias removed by the supervisor's estimate (N, N·m).
    pub force: [f64; 6],
    /// Slave: the true environment wrench of the simulated environment (N, N·m);
    /// the F/T reading on real hardware. Master: zero.
    pub f_env: [f64; 6],
    /// Slave: tool in contact (simulation) or |F| above the contact threshold.
    pub contact: bool,
    /// The scheme's own tracking error (cm, rad; slave).
    pub tracking_error: [f64; 6],
    /// Latest round-trip time (µs), 0 before the first.
    pub rtt_us: u64,
    /// µs since the newest valid packet (u64::MAX before the first).
    pub since_packet_us: u64,
    /// Packets sent.
    pub sent: u64,
    /// Outgoing datagrams dropped because the send queue was full.
    pub send_queue_drops: u64,
    /// What the receive endpoint did with the datagrams.
    pub rx: ReceiveStats,
    /// Packets the peer sent that never arrived, from index gaps.
    pub lost: u64,
    /// CSM jitter-buffer fill fraction (0 ..= 1); 0 without CSM.
    pub buffer_fill: f64,
    /// CSM compressions (1.15) so far.
    pub compressions: u64,
    /// CSM expansions (1.16) so far.
    pub expansions: u64,
    /// Safety event counters.
    pub events: SafetyEvents,
    /// Master: ticks in a row this site has followed, the link up, while the
    /// robot's samples said it does not follow (its own safety stopped it and it
    /// waits for a start-up); 0 on the slave. The site warns at
    /// [`PEER_WAITING_WARN_S`].
    pub peer_waiting_ticks: u64,
    /// The controller's inputs and outputs this tick, exactly (recording, replay).
    pub io: ControllerIo,
}

/// A restart of the controller the loop made before this tick's step.
pub const RESTART: u8 = 1;
/// A restart that also clears the e-stop (a local clear).
pub const RESTART_CLEAR: u8 = 2;

/// What went into the site's controller in one tick and what came out: the
/// device's reading (as the driver returned it), the gated sample, the e-stop and
/// link it was given and the restarts before it; the torques written and the
/// sample returned. A recording of these replays bit for bit (`teleop replay`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerIo {
    /// Joint angles read (rad): 7 on the master, 6 (and a 0) on the slave.
    pub q: [f64; 7],
    /// Slave: the F/T reading (N, N·m); master: zero.
    pub wrench: [f64; 6],
    /// Master: the operator's button.
    pub button: bool,
    /// The device's own e-stop input.
    pub device_estop: bool,
    /// The driver's fault flag.
    pub fault: bool,
    /// The site's latched e-stop given to the controller.
    pub estop: bool,
    /// Restarts before the step, in order ([`RESTART`], [`RESTART_CLEAR`]); 0 ends.
    pub restarts: [u8; 4],
    /// The gated sample given to the scheme (`None`: nothing or the link is down).
    pub rx: Option<teleop_core::channel::Sample>,
    /// Torques written to the device (N·m): 7 on the master, 6 (and a 0) on the slave.
    pub tau: [f64; 7],
    /// The sample the controller returned for sending.
    pub out: teleop_core::channel::Sample,
}

/// What [`TripWatch`] saw in one snapshot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trip {
    /// The contact-force guard tripped at this tick; the force it read (N,
    /// bias removed; ∞ when the sensor read no number).
    Started {
        /// |F| at the tripping tick (N).
        force_n: f64,
    },
    /// The yield ended at this tick (the arm holds, or an e-stop took over).
    Ended {
        /// The largest |F| from the trip to here (N).
        peak_n: f64,
        /// Ticks from the trip to here.
        ticks: u64,
        /// The mode the arm left the yield for.
        to: Mode,
    },
}

/// Follows the robot site's contact-force guard through its snapshots, every
/// one of them: a trip starts when the `force_limit` counter grows outside a
/// yield and ends when the mode leaves `force_limited`; in between it keeps the
/// peak force, which the tripping tick's reading alone does not tell.
#[derive(Debug, Clone, Copy, Default)]
pub struct TripWatch {
    seen: u64,
    active: Option<(u64, f64)>,
}

impl TripWatch {
    /// One snapshot, in tick order.
    pub fn observe(&mut self, s: &Snapshot) -> Option<Trip> {
        let f = force_norm(&s.force);
        let grew = s.events.force_limit > self.seen;
        self.seen = s.events.force_limit;
        match &mut self.active {
            None if grew => {
                self.active = Some((s.tick, f));
                Some(Trip::Started { force_n: f })
            }
            None => None,
            Some((start, peak)) => {
                *peak = peak.max(f);
                if s.mode == Mode::ForceLimited {
                    return None;
                }
                let t = Trip::Ended {
                    peak_n: *peak,
                    ticks: s.tick.saturating_sub(*start),
                    to: s.mode,
                };
                self.active = None;
                Some(t)
            }
        }
    }
}

/// |F| of a wrench's force (N); ∞ when any of it reads no number (as the guard
/// counts it).
fn force_norm(w: &[f64; 6]) -> f64 {
    if w[..3].iter().all(|v| v.is_finite()) {
        w[..3].iter().map(|v| v * v).sum::<f64>().sqrt()
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snap(tick: u64, mode: Mode, trips: u64, fz: f64) -> Snapshot {
        let mut s = Snapshot {
            tick,
            mode,
            ..Default::default()
        };
        s.events.force_limit = trips;
        s.force[2] = fz;
        s
    }

    #[test]
    fn a_trip_reports_its_first_reading_then_its_peak_and_length() {
        let mut w = TripWatch::default();
        assert_eq!(w.observe(&snap(10, Mode::Following, 0, 30.0)), None);
        assert_eq!(
            w.observe(&snap(11, Mode::ForceLimited, 1, 41.0)),
            Some(Trip::Started { force_n: 41.0 })
        );
        // Over the limit again, then under it, the yield going on.
        assert_eq!(w.observe(&snap(12, Mode::ForceLimited, 2, 55.0)), None);
        assert_eq!(w.observe(&snap(13, Mode::ForceLimited, 2, 25.0)), None);
        assert_eq!(
            w.observe(&snap(14, Mode::WaitingForStart, 2, 15.0)),
            Some(Trip::Ended {
                peak_n: 55.0,
                ticks: 3,
                to: Mode::WaitingForStart
            })
        );
        assert_eq!(w.observe(&snap(15, Mode::WaitingForStart, 2, 15.0)), None);
        // The next trip starts afresh.
        assert_eq!(
            w.observe(&snap(16, Mode::ForceLimited, 3, 42.0)),
            Some(Trip::Started { force_n: 42.0 })
        );
        assert_eq!(
            w.observe(&snap(17, Mode::EStopped, 3, 60.0)),
            Some(Trip::Ended {
                peak_n: 60.0,
                ticks: 1,
                to: Mode::EStopped
            })
        );
    }

    #[test]
    fn a_force_that_reads_no_number_is_an_infinite_one_and_the_yield_back_after_an_estop_is_no_new_trip()
     {
        let mut w = TripWatch::default();
        assert_eq!(
            w.observe(&snap(1, Mode::ForceLimited, 1, f64::NAN)),
            Some(Trip::Started {
                force_n: f64::INFINITY
            })
        );
        assert!(matches!(
            w.observe(&snap(2, Mode::EStopped, 1, 0.0)),
            Some(Trip::Ended { peak_n, .. }) if peak_n == f64::INFINITY
        ));
        // Cleared, the supervisor still yields: the counter did not grow.
        assert_eq!(w.observe(&snap(3, Mode::ForceLimited, 1, 0.0)), None);
        assert_eq!(w.observe(&snap(4, Mode::WaitingForStart, 1, 0.0)), None);
    }
}
