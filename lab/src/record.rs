//! What a run records: one [`Row`] per output period (decimated), preallocated,
//! and per-tick accumulators for the quantities that must be judged at every tick
//! (channel energy minimum, finiteness, peak force, controller error RMSE).
//!
//! Nothing here allocates after [`Recording::with_capacity`] (and
//! [`Recording::with_chatter_window`]): rows go into a `Vec` whose capacity covers
//! the whole run, the chatter meter into a ring sized up front.

/// Names of the six Cartesian axes in output columns: x y z (cm, N) and the
/// orientation angles φ θ ψ = yaw, pitch, roll (Z–Y–X, thesis (3.10); rad, N·m).
pub const AXES: [&str; 6] = ["x", "y", "z", "phi", "theta", "psi"];

/// One recorded instant. Poses are by forward kinematics of each device's encoder
/// angles (figure 5.2: independent of the controllers), in the shared base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    /// Time (s).
    pub t: f64,
    /// Master pose by FK: x y z (cm), φ θ ψ (rad).
    pub master: [f64; 6],
    /// Slave pose by FK: x y z (cm), φ θ ψ (rad).
    pub slave: [f64; 6],
    /// The controller's own error (what the scheme's integrator or PD sees; for
    /// PEB ∫(ẋ_sd − ẋ_s) of (4.3)), cm and rad.
    pub err_ctrl: [f64; 6],
    /// The error by forward kinematics, master − slave (live, not delay-aware), cm
    /// and rad (angles wrapped to (−π, π]).
    pub err_fk: [f64; 6],
    /// Wrench the environment exerts on the slave's tool (true, before the sensor), N, N·m.
    pub f_env: [f64; 6],
    /// Force displayed at the master (what the master side commands its motors to
    /// render, after saturation), N, N·m.
    pub f_display: [f64; 6],
    /// Channel energy E(k) accounted at the two ports (J): energy that entered at the
    /// master port minus energy that left at the slave port (passivity notes §1).
    pub energy_j: f64,
    /// The tool is in contact with the environment.
    pub contact: bool,
    /// The slave follows the master (start-up done, not clutched, not e-stopped).
    pub following: bool,
}

/// Everything a run recorded.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Output rows at the decimated rate.
    pub rows: Vec<Row>,
    /// Fast-loop ticks run.
    pub ticks: u64,
    /// Smallest channel energy over every tick (J) and its time (s).
    pub min_energy_j: f64,
    /// Time of [`Recording::min_energy_j`] (s).
    pub min_energy_t: f64,
    /// Sum over ticks of the squared controller error per axis.
    pub err_ctrl_sq: [f64; 6],
    /// Ticks counted in [`Recording::err_ctrl_sq`] (following ticks).
    pub err_ctrl_n: u64,
    /// Sum over contact ticks of |F_display/scale − F_env|² (linear part, N²).
    pub force_err_sq: f64,
    /// Contact ticks.
    pub contact_ticks: u64,
    /// Largest contact force magnitude seen at any tick (N).
    pub max_contact_force_n: f64,
    /// First tick at which a recorded signal was NaN or infinite, if any.
    pub first_non_finite: Option<u64>,
    /// The displayed force's chatter, accumulated at every tick.
    pub chatter: ChatterMeter,
}

/// The length of the moving average the chatter is measured against (s): what
/// changes faster than this is buzz at the operator's hand, not force information.
pub const CHATTER_WINDOW_S: f64 = 0.05;

/// Per-tick accumulator of the displayed force's *chatter*: on every axis,
/// F_display/scale minus its own centred moving average over 2h + 1 ticks, squared
/// and summed over the ticks whose whole window follows (start-up, clutch and
/// e-stop steps are not chatter). The residual of tick k − h is formed at tick k,
/// so the average is centred (a steady ramp leaves no residual). The ring is
/// allocated once; [`ChatterMeter::push`] never allocates.
#[derive(Debug, Clone, Default)]
pub struct ChatterMeter {
    half: usize,
    ring: Vec<([f64; 6], bool)>,
    next: usize,
    filled: usize,
    sum: [f64; 6],
    following: usize,
    /// Sum over the counted ticks of the squared residual per axis (N², (N·m)²).
    pub sq: [f64; 6],
    /// Ticks counted in [`ChatterMeter::sq`].
    pub n: u64,
}

impl ChatterMeter {
    /// A meter with a centred window of 2·`half` + 1 ticks.
    pub fn new(half: usize) -> Self {
        ChatterMeter {
            half,
            ring: vec![([0.0; 6], false); 2 * half + 1],
            ..ChatterMeter::default()
        }
    }

    /// The half window (ticks) for a [`CHATTER_WINDOW_S`] average at `rate_hz`.
    pub fn half_window(rate_hz: f64) -> usize {
        (0.5 * CHATTER_WINDOW_S * rate_hz).round().max(1.0) as usize
    }

    /// Feeds one tick's displayed force (already divided by the force scale).
    pub fn push(&mut self, f: &[f64; 6], following: bool) {
        let len = self.ring.len();
        if len == 0 {
            return;
        }
        let (old, old_following) = self.ring[self.next];
        if self.filled == len {
            for (s, o) in self.sum.iter_mut().zip(&old) {
                *s -= o;
            }
            self.following -= usize::from(old_following);
        } else {
            self.filled += 1;
        }
        self.ring[self.next] = (*f, following);
        for (s, v) in self.sum.iter_mut().zip(f) {
            *s += v;
        }
        self.following += usize::from(following);
        self.next = (self.next + 1) % len;
        if self.filled == len && self.following == len {
            // The centre of the window: `half` ticks before the newest.
            let (centre, _) = self.ring[(self.next + self.half) % len];
            for ((sq, c), s) in self.sq.iter_mut().zip(&centre).zip(&self.sum) {
                let r = c - s / len as f64;
                *sq += r * r;
            }
            self.n += 1;
        }
    }
}

impl Recording {
    /// An empty recording with room for `rows` rows.
    pub fn with_capacity(rows: usize) -> Self {
        Recording {
            rows: Vec::with_capacity(rows),
            ticks: 0,
            min_energy_j: 0.0,
            min_energy_t: 0.0,
            err_ctrl_sq: [0.0; 6],
            err_ctrl_n: 0,
            force_err_sq: 0.0,
            contact_ticks: 0,
            max_contact_force_n: 0.0,
            first_non_finite: None,
            chatter: ChatterMeter::default(),
        }
    }

    /// Measures the displayed force's chatter against a centred moving average of
    /// 2·`half` + 1 ticks ([`ChatterMeter::half_window`]); without, none is measured.
    pub fn with_chatter_window(mut self, half: usize) -> Self {
        self.chatter = ChatterMeter::new(half);
        self
    }

    /// Accounts one fast-loop tick at time `t` (s). `force_scale` divides the
    /// displayed force before comparing it with the environment's (the scheme's
    /// force scaling; 1 without). Never allocates.
    #[allow(clippy::too_many_arguments)]
    pub fn account_tick(
        &mut self,
        tick: u64,
        t: f64,
        err_ctrl: &[f64; 6],
        f_env: &[f64; 6],
        f_display: &[f64; 6],
        energy_j: f64,
        contact: bool,
        following: bool,
        force_scale: f64,
    ) {
        self.ticks = tick + 1;
        let finite = energy_j.is_finite()
            && err_ctrl.iter().all(|v| v.is_finite())
            && f_env.iter().all(|v| v.is_finite())
            && f_display.iter().all(|v| v.is_finite());
        if !finite {
            self.first_non_finite.get_or_insert(tick);
            return;
        }
        if energy_j < self.min_energy_j {
            self.min_energy_j = energy_j;
            self.min_energy_t = t;
        }
        if following {
            for (acc, e) in self.err_ctrl_sq.iter_mut().zip(err_ctrl) {
                *acc += e * e;
            }
            self.err_ctrl_n += 1;
        }
        let f = norm3(f_env);
        if f > self.max_contact_force_n {
            self.max_contact_force_n = f;
        }
        let mut scaled = [0.0; 6];
        for (s, f) in scaled.iter_mut().zip(f_display) {
            *s = if force_scale > 0.0 {
                f / force_scale
            } else {
                0.0
            };
        }
        self.chatter.push(&scaled, following);
        if contact {
            let mut d2 = 0.0;
            for i in 0..3 {
                let d = f_display[i] / force_scale - f_env[i];
                d2 += d * d;
            }
            self.force_err_sq += d2;
            self.contact_ticks += 1;
        }
    }

    /// Records one output row (capacity reserved up front: never reallocates within
    /// the planned number of rows). Non-finite rows mark the run.
    pub fn push_row(&mut self, tick: u64, row: Row) {
        let finite = row
            .master
            .iter()
            .chain(&row.slave)
            .chain(&row.err_fk)
            .all(|v| v.is_finite());
        if !finite {
            self.first_non_finite.get_or_insert(tick);
        }
        if self.rows.len() < self.rows.capacity() {
            self.rows.push(row);
        }
    }
}

/// Euclidean norm of the first three components (N or cm).
#[inline]
pub fn norm3(v: &[f64; 6]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chatter_of_a_ramp_is_zero_and_of_an_alternating_buzz_its_amplitude() {
        let half = ChatterMeter::half_window(1000.0);
        assert_eq!(half, 25);
        let mut r = Recording::with_capacity(0).with_chatter_window(half);
        let z = [0.0; 6];
        for k in 0..2000u64 {
            let t = k as f64 * 1e-3;
            let buzz = if k % 2 == 0 { 0.5 } else { -0.5 };
            // x: a steady ramp; y: the ramp plus a ±0.5 N buzz; not following for
            // the first 100 ticks (not counted) and scaled by 1/4.
            let f = [3.0 * t, 3.0 * t + buzz, 0.0, 0.0, 0.0, 0.0].map(|v| 0.25 * v);
            r.account_tick(k, t, &z, &z, &f, 0.0, false, k >= 100, 0.25);
        }
        let c = &r.chatter;
        assert_eq!(c.n, 2000 - 100 - 2 * half as u64);
        let rms = c.sq.map(|s| (s / c.n as f64).sqrt());
        assert!(rms[0] < 1e-9, "{rms:?}");
        // The centred mean of 51 alternating samples is ∓0.5/51.
        assert!((rms[1] - 0.5 * (1.0 + 1.0 / 51.0)).abs() < 1e-9, "{rms:?}");
    }

    #[test]
    fn accounting_tracks_minimum_energy_peak_force_and_non_finite_ticks() {
        let mut r = Recording::with_capacity(2);
        let z = [0.0; 6];
        let mut f = [0.0; 6];
        f[2] = 3.0;
        r.account_tick(0, 0.0, &z, &f, &z, -0.5, true, true, 1.0);
        r.account_tick(1, 0.001, &z, &z, &z, -0.1, false, true, 1.0);
        assert_eq!(r.min_energy_j, -0.5);
        assert_eq!(r.max_contact_force_n, 3.0);
        assert_eq!(r.contact_ticks, 1);
        assert_eq!(r.force_err_sq, 9.0);
        assert_eq!(r.first_non_finite, None);
        r.account_tick(2, 0.002, &z, &z, &z, f64::NAN, false, true, 1.0);
        assert_eq!(r.first_non_finite, Some(2));
        for k in 0..5 {
            r.push_row(k, Row::default());
        }
        assert_eq!(
            r.rows.len(),
            2,
            "rows beyond the planned capacity are not stored"
        );
    }
}
