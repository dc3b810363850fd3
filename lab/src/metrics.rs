//! Judging a run from its signals: RMSE per axis, oscillation (a sustained limit
//! cycle or growth), stability (finite and bounded), the stiffness the
//! operator feels against the wave theory 1/(1/k + T_d/b) (passivity notes §1),
//! and the chatter of the displayed force.
//!
//! These work on recorded rows (or the per-tick accumulators) after the run; they
//! allocate freely.

use crate::record::{Recording, Row, norm3};
use crate::scenario::AnalysisSection;
use serde::Serialize;

/// One value per Cartesian axis: x y z in cm (or N), φ θ ψ in rad (or N·m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PerAxis {
    /// x (cm).
    pub x_cm: f64,
    /// y (cm).
    pub y_cm: f64,
    /// z (cm).
    pub z_cm: f64,
    /// φ, yaw (rad).
    pub phi_rad: f64,
    /// θ, pitch (rad).
    pub theta_rad: f64,
    /// ψ, roll (rad).
    pub psi_rad: f64,
}

impl PerAxis {
    /// From an array in axis order.
    pub fn from_array(a: [f64; 6]) -> Self {
        PerAxis {
            x_cm: a[0],
            y_cm: a[1],
            z_cm: a[2],
            phi_rad: a[3],
            theta_rad: a[4],
            psi_rad: a[5],
        }
    }

    /// The translational part's Euclidean norm (cm).
    pub fn position_norm(&self) -> f64 {
        (self.x_cm * self.x_cm + self.y_cm * self.y_cm + self.z_cm * self.z_cm).sqrt()
    }
}

/// RMSE of the controller's error over the following ticks, per axis.
pub fn rmse_controller(rec: &Recording) -> PerAxis {
    if rec.err_ctrl_n == 0 {
        return PerAxis::default();
    }
    let n = rec.err_ctrl_n as f64;
    PerAxis::from_array(rec.err_ctrl_sq.map(|s| (s / n).sqrt()))
}

/// The displayed force's chatter per axis: the RMS over the following ticks of
/// F_display/scale minus its own centred moving average of
/// [`CHATTER_WINDOW_S`](crate::record::CHATTER_WINDOW_S) (50 ms), measured at
/// every tick ([`crate::record::ChatterMeter`]). What the operator feels as buzz:
/// force information (contact, the wave line's response) is slower than 20 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Chatter {
    /// Along x (N).
    pub x_n: f64,
    /// Along y (N).
    pub y_n: f64,
    /// Along z (N).
    pub z_n: f64,
    /// About x (N·m).
    pub mx_nm: f64,
    /// About y (N·m).
    pub my_nm: f64,
    /// About z (N·m).
    pub mz_nm: f64,
}

impl Chatter {
    /// The largest of the three force axes (N).
    pub fn max_force_n(&self) -> f64 {
        self.x_n.max(self.y_n).max(self.z_n)
    }
}

/// The chatter a recording accumulated; zero when no tick was counted.
pub fn chatter(rec: &Recording) -> Chatter {
    let c = &rec.chatter;
    if c.n == 0 {
        return Chatter::default();
    }
    let r = c.sq.map(|s| (s / c.n as f64).sqrt());
    Chatter {
        x_n: r[0],
        y_n: r[1],
        z_n: r[2],
        mx_nm: r[3],
        my_nm: r[4],
        mz_nm: r[5],
    }
}

/// RMSE of the forward-kinematics error over the following rows, per axis.
pub fn rmse_fk(rows: &[Row]) -> PerAxis {
    let mut sq = [0.0; 6];
    let mut n = 0usize;
    for r in rows.iter().filter(|r| r.following) {
        for (s, e) in sq.iter_mut().zip(&r.err_fk) {
            *s += e * e;
        }
        n += 1;
    }
    if n == 0 {
        return PerAxis::default();
    }
    PerAxis::from_array(sq.map(|s| (s / n as f64).sqrt()))
}

/// What the oscillation detector found in one signal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Oscillation {
    /// Analysed windows.
    pub windows: usize,
    /// Windows whose detrended signal had at least the threshold RMS amplitude and
    /// crossed zero at least 2·f_min·window times.
    pub oscillating_windows: usize,
    /// Largest window RMS amplitude of the detrended signal (signal units).
    pub max_amplitude: f64,
    /// Mean window amplitude of the last quarter over that of the first quarter
    /// (the latter floored at the amplitude threshold).
    pub growth: f64,
    /// A sustained limit cycle: the oscillating fraction reached the threshold.
    pub sustained: bool,
    /// Growing: the amplitude more than doubled from the first to the last quarter
    /// and at least half the last quarter's windows oscillate.
    pub growing: bool,
}

impl Oscillation {
    /// Either a sustained limit cycle or growth.
    pub fn oscillating(&self) -> bool {
        self.sustained || self.growing
    }
}

/// Detects a sustained oscillation or growth in `x` sampled at `rate_hz`, from
/// index `start` on. The signal is detrended by a centred moving average of
/// 1/f_min seconds (scripted motion, slower than f_min, is removed), cut into
/// windows of `window_s`, and each window's RMS amplitude and zero crossings (with
/// a hysteresis band of a quarter of the amplitude threshold) are counted.
pub fn detect_oscillation(
    x: &[f64],
    rate_hz: f64,
    start: usize,
    cfg: &AnalysisSection,
    amplitude_threshold: f64,
) -> Oscillation {
    detect_oscillation_masked(x, None, rate_hz, start, cfg, amplitude_threshold)
}

/// [`detect_oscillation`] counting only the windows in which at least half the rows
/// are `active` (e.g. in contact, for the contact force): the sustained fraction and
/// the growth are judged over those windows alone.
pub fn detect_oscillation_masked(
    x: &[f64],
    active: Option<&[bool]>,
    rate_hz: f64,
    start: usize,
    cfg: &AnalysisSection,
    amplitude_threshold: f64,
) -> Oscillation {
    let n = x.len();
    if start >= n {
        return Oscillation::default();
    }
    let half = ((0.5 * rate_hz / cfg.min_frequency_hz).round() as usize).max(1);
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    let mut acc = 0.0;
    for v in x {
        acc += v;
        prefix.push(acc);
    }
    let detrended: Vec<f64> = (start..n)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(n);
            x[i] - (prefix[hi] - prefix[lo]) / (hi - lo) as f64
        })
        .collect();
    let w = ((cfg.window_s * rate_hz).round() as usize).max(2);
    let min_crossings = (2.0 * cfg.min_frequency_hz * cfg.window_s).floor() as usize;
    let band = 0.25 * amplitude_threshold;
    let mut amps = Vec::new();
    let mut flags = Vec::new();
    let mut oscillating_windows = 0;
    for (wi, win) in detrended.chunks_exact(w).enumerate() {
        if let Some(mask) = active {
            let lo = start + wi * w;
            let on = mask[lo..(lo + w).min(mask.len())]
                .iter()
                .filter(|&&a| a)
                .count();
            if 2 * on < w {
                continue;
            }
        }
        let rms = (win.iter().map(|v| v * v).sum::<f64>() / win.len() as f64).sqrt();
        let mut sign = 0i8;
        let mut crossings = 0usize;
        for &v in win {
            let s = if v > band {
                1
            } else if v < -band {
                -1
            } else {
                0
            };
            if s != 0 {
                if sign != 0 && s != sign {
                    crossings += 1;
                }
                sign = s;
            }
        }
        let osc = rms >= amplitude_threshold && crossings >= min_crossings;
        if osc {
            oscillating_windows += 1;
        }
        amps.push(if rms.is_finite() { rms } else { f64::MAX });
        flags.push(osc);
    }
    let windows = amps.len();
    if windows == 0 {
        return Oscillation::default();
    }
    let q = (windows / 4).max(1);
    let first = amps[..q].iter().sum::<f64>() / q as f64;
    let last = amps[windows - q..].iter().sum::<f64>() / q as f64;
    // Growth is measured against the first quarter's amplitude floored at the
    // threshold, so a signal that starts at rest does not count as growing.
    let growth = last / first.max(amplitude_threshold);
    let last_oscillating = flags[windows - q..].iter().filter(|&&f| f).count();
    let max_amplitude = amps.iter().copied().fold(0.0, f64::max);
    let sustained = oscillating_windows as f64 >= cfg.sustained_fraction * windows as f64;
    let growing = windows >= 4 && growth > 2.0 && 2 * last_oscillating >= q;
    Oscillation {
        windows,
        oscillating_windows,
        max_amplitude,
        growth: growth.min(1e12),
        sustained,
        growing,
    }
}

/// The stiffness the operator feels, measured beside the wave theory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FeltStiffness {
    /// Measured: −slope of the displayed normal force (divided by the force
    /// scaling) against the master's position along the normal over the contact
    /// rows (N/m).
    pub measured_n_per_m: f64,
    /// The environment's stiffness k (N/m).
    pub environment_n_per_m: f64,
    /// Theory 1/(1/k + T_d/b) (N/m), with b in N·s/m and T_d the one-way delay (s):
    /// an ideal velocity-controlled slave, as in the 1-DOF channel test.
    pub theory_n_per_m: f64,
    /// The slave servo's stiffness K_i along the normal (N/m), when it has one.
    pub servo_n_per_m: Option<f64>,
    /// Theory with the servo in series: 1/(1/k + 1/K_i + T_d/b) (N/m). The lab's
    /// slave is a PI-controlled arm, not an ideal velocity source, so this is the
    /// figure to compare the measurement with; the remaining gap is the operator's
    /// finite press, the wave filters and the arm's dynamics. The complete
    /// quasi-static model, the filters' lag included, and its measurement from the
    /// holds of a staircase are [`crate::stiffness`].
    pub theory_with_servo_n_per_m: Option<f64>,
    /// Contact rows used in the fit.
    pub rows: usize,
}

/// Wave theory of the stiffness displayed through a lossless line of impedance
/// `b` (N·s/m) with one-way delay `td` (s) in front of a spring `k` (N/m):
/// 1/(1/k + T_d/b) (passivity notes §1).
pub fn wave_felt_stiffness(k: f64, td: f64, b: f64) -> f64 {
    1.0 / (1.0 / k + td / b)
}

/// Fits the felt stiffness on axis `axis` (0 = x … 2 = z) over the contact rows
/// (least squares of F_display against master position; cm → m). `None` with
/// fewer than 20 contact rows or less than 0.5 mm of motion.
pub fn felt_stiffness_fit(rows: &[Row], axis: usize) -> Option<(f64, usize)> {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.contact && r.following)
        .map(|r| (r.master[axis] * 0.01, r.f_display[axis]))
        .collect();
    if pts.len() < 20 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum::<f64>();
    let sxy = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>();
    let (lo, hi) = pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p.0), hi.max(p.0))
    });
    if hi - lo < 5e-4 || sxx <= 0.0 {
        return None;
    }
    Some((-(sxy / sxx), pts.len()))
}

/// Signals the oscillation detector looks at: the contact force magnitude (N) and
/// the forward-kinematics position error per linear axis (cm).
pub fn oscillation_signals(rows: &[Row]) -> (Vec<f64>, [Vec<f64>; 3]) {
    let force = rows.iter().map(|r| norm3(&r.f_env)).collect();
    let err = [0, 1, 2].map(|a| rows.iter().map(|r| r.err_fk[a]).collect());
    (force, err)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> AnalysisSection {
        AnalysisSection::default()
    }

    #[test]
    fn a_sustained_sine_is_an_oscillation_and_a_slow_ramp_is_not() {
        let rate = 200.0;
        let sine: Vec<f64> = (0..2000)
            .map(|i| 5.0 + 2.0 * (2.0 * std::f64::consts::PI * 6.0 * i as f64 / rate).sin())
            .collect();
        let o = detect_oscillation(&sine, rate, 200, &cfg(), 0.5);
        assert!(o.sustained && o.oscillating(), "{o:?}");
        let slow: Vec<f64> = (0..2000)
            .map(|i| 3.0 * (2.0 * std::f64::consts::PI * 0.2 * i as f64 / rate).sin())
            .collect();
        let o = detect_oscillation(&slow, rate, 200, &cfg(), 0.5);
        assert!(!o.oscillating(), "{o:?}");
    }

    #[test]
    fn a_decaying_ring_is_not_sustained_but_growth_is_growing() {
        let rate = 200.0;
        let ring: Vec<f64> = (0..2000)
            .map(|i| {
                let t = i as f64 / rate;
                4.0 * (-3.0 * t).exp() * (2.0 * std::f64::consts::PI * 8.0 * t).sin()
            })
            .collect();
        let o = detect_oscillation(&ring, rate, 0, &cfg(), 0.5);
        assert!(!o.oscillating(), "{o:?}");
        let grow: Vec<f64> = (0..2000)
            .map(|i| {
                let t = i as f64 / rate;
                0.2 * (0.5 * t).exp() * (2.0 * std::f64::consts::PI * 8.0 * t).sin()
            })
            .collect();
        let o = detect_oscillation(&grow, rate, 0, &cfg(), 0.5);
        assert!(o.growing, "{o:?}");
    }

    #[test]
    fn felt_stiffness_fit_recovers_a_linear_spring() {
        let rows: Vec<Row> = (0..100)
            .map(|i| {
                let z = 10.0 - 0.01 * i as f64; // cm, pressing down
                let mut r = Row {
                    contact: true,
                    following: true,
                    ..Row::default()
                };
                r.master[2] = z;
                r.f_display[2] = 500.0 * (10.0 - z) * 0.01; // 500 N/m
                r
            })
            .collect();
        let (k, n) = felt_stiffness_fit(&rows, 2).unwrap();
        assert_eq!(n, 100);
        assert!((k - 500.0).abs() < 1e-6, "{k}");
        assert!((wave_felt_stiffness(2e4, 0.05, 100.0) - 1818.18).abs() < 0.1);
    }
}
