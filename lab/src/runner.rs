//! The virtual-time loop: ticks a composed [`Rig`] for the scenario's duration and
//! records what the judges need.
//!
//! Time is the tick counter: t = k·T. Nothing reads a clock; the same rig built
//! from the same scenario and seed gives the same recording, bit for bit. After
//! [`Recording::with_capacity`] nothing allocates per tick (the rows' capacity is
//! reserved for the whole run); `lab/tests/allocation.rs` checks it with a
//! counting allocator.

use crate::record::{ChatterMeter, Recording, Row};
use crate::scenario::Scenario;

/// What one tick of a composed loop reports.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickOut {
    /// The controller's own error (cm, rad).
    pub err_ctrl: [f64; 6],
    /// Wrench of the environment on the tool (N, N·m).
    pub f_env: [f64; 6],
    /// Force displayed at the master (N, N·m).
    pub f_display: [f64; 6],
    /// Channel energy E(k) after this tick (J).
    pub energy_j: f64,
    /// Tool in contact.
    pub contact: bool,
    /// Slave following the master.
    pub following: bool,
}

/// A composed teleoperation loop that advances one fast-loop tick at a time.
pub trait Rig {
    /// Advances tick `tick` (time `tick`·T) and reports it in `out`. Must not allocate.
    fn step(&mut self, tick: u64, out: &mut TickOut);
    /// Poses of master and slave by forward kinematics of their encoder angles:
    /// x y z (cm), φ θ ψ = yaw pitch roll (rad). Called once per recorded row.
    fn fk_poses(&self) -> ([f64; 6], [f64; 6]);
}

/// Reports progress of long runs: called with the fraction done, about every 10 %.
pub type Progress<'a> = &'a mut dyn FnMut(f64);

/// Runs `rig` for the scenario's ticks and returns the recording. `force_scale`
/// divides the displayed force before comparing it with the environment's.
pub fn run_rig<R: Rig + ?Sized>(
    s: &Scenario,
    rig: &mut R,
    force_scale: f64,
    mut progress: Option<Progress<'_>>,
) -> Recording {
    let ticks = s.ticks();
    let per_row = s.ticks_per_row();
    let dt = s.period();
    let mut rec = Recording::with_capacity((ticks / per_row + 1) as usize)
        .with_chatter_window(ChatterMeter::half_window(s.rate_hz));
    let mut out = TickOut::default();
    let report_every = (ticks / 10).max(1);
    for k in 0..ticks {
        rig.step(k, &mut out);
        let t = k as f64 * dt;
        rec.account_tick(
            k,
            t,
            &out.err_ctrl,
            &out.f_env,
            &out.f_display,
            out.energy_j,
            out.contact,
            out.following,
            force_scale,
        );
        if k % per_row == 0 {
            let (master, slave) = rig.fk_poses();
            rec.push_row(k, make_row(t, &master, &slave, &out));
        }
        if let Some(p) = progress.as_mut()
            && (k + 1) % report_every == 0
        {
            p((k + 1) as f64 / ticks as f64);
        }
    }
    rec
}

/// A row from the poses and the tick's report; the FK error is master − slave with
/// angles wrapped to (−π, π].
pub fn make_row(t: f64, master: &[f64; 6], slave: &[f64; 6], out: &TickOut) -> Row {
    let mut err_fk = [0.0; 6];
    for i in 0..6 {
        let d = master[i] - slave[i];
        err_fk[i] = if i < 3 {
            d
        } else {
            teleop_core::kinematics::wrap_angle(d)
        };
    }
    Row {
        t,
        master: *master,
        slave: *slave,
        err_ctrl: out.err_ctrl,
        err_fk,
        f_env: out.f_env,
        f_display: out.f_display,
        energy_j: out.energy_j,
        contact: out.contact,
        following: out.following,
    }
}
