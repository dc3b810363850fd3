//! The filters and the estimator the schemes use. Two filters are discretized
//! with the bilinear (Tustin) transform s ← (2/T)(z−1)/(z+1) from the sample
//! period, so they stay correct at any fast-loop rate (1–10 kHz):
//!
//! - [`FilteredDerivative`]: s/(τc s + 1), the joint-velocity estimate of (4.1) and
//!   4.3 (τc = 2 ms on the slave, 25 ms on the master):
//!   `y(k) = ((2τc − T) y(k−1) + 2 (x(k) − x(k−1))) / (2τc + T)`.
//!   Tustin keeps the pole inside the unit circle for every τc > 0, T > 0 and gives
//!   the exact slope on a ramp in steady state.
//! - [`LowPass`]: 1/(s/ω_c + 1), the filter on outgoing waves (4.4, 4.5):
//!   `y(k) = ((2 − δ) y(k−1) + δ (x(k) + x(k−1))) / (2 + δ)`, δ = ω_c T.
//!   Its gain is ≤ 1 at every frequency (exactly 1 at DC, 0 at Nyquist), so on a
//!   wave it never adds energy (passivity notes §1).
//!
//! The estimator, [`VelocityObserver`], estimates a velocity from a quantized
//! position (a 1000-CPR encoder) *and the force the controller itself applied*:
//! per channel the model
//!
//!   ṗ = v,   v̇ = g (F + w),   ẇ = 0
//!
//! (F the known applied input, w the unknown rest — the hand, friction, damping —
//! g the acceleration per unit input: 100/m in cm/s² per N for a mass m in kg;
//! the master's supervisor runs it per joint with F the joint acceleration its
//! own motor torques cause and g = 1), discretized exactly over one period with F
//! held (zero-order hold):
//!
//!   x(k+1) = Φ x(k) + Γ F(k),  Φ = [1 T gT²/2; 0 1 gT; 0 0 1],  Γ = [gT²/2; gT; 0],
//!
//! and a current estimator (Franklin, Powell & Workman, *Digital Control of
//! Dynamic Systems*, §8.2): predict x̄ = Φ x̂ + Γ F, correct x̂ = x̄ + L (y − p̄).
//! The error obeys e(k+1) = (I − L C) Φ e(k), C = [1 0 0]; L places its three
//! poles at z = e^(−ω_o T) (Ackermann with C Φ for C: L = α(Φ) [CΦ; CΦ²; CΦ³]⁻¹
//! [0 0 1]ᵀ, α(z) = (z − e^(−ω_o T))³). Why it matters: a velocity estimate with
//! a low bandwidth lags, and a controller that feeds it back (the wave master's
//! b ẋ_m, a damping of 100 N·s/m on a 0.25 kg handle) then rings; here the
//! response to the controller's own force is predicted exactly, so the estimate's
//! lag acts on the error alone, whose dynamics do not depend on F (the separation
//! principle): the bandwidth ω_o can be set for the quantization noise (velocity
//! noise from position noise rolls off as 1/s above ω_o, where the filtered
//! derivative's stays at its full gain 1/τc) without making the loop ring.
//! A reading quantized to steps q only says that the position lies within q/2 of
//! it, so the innovation y − p̄ is taken beyond a dead band of ±q/2: a prediction
//! inside the reading's cell is left alone, and the counts themselves (the
//! quantization noise) no longer drive the estimate.
//!
//! The output is not v̂ itself: the correction moves p̂ without passing through
//! v̂, so the v̂ would not sum to the displacement, and a velocity integrated
//! downstream (the wave slave's) would drift from the master's position. The
//! output is v̂ plus the gap between p̂ and the sum of the outputs so far, paid
//! back over a time τ_s: out = v̂ + (p̂ − Σ T·out − T v̂)/τ_s, so Σ T·out follows p̂
//! with the first-order lag τ_s and never drifts away from it.
//!
//! The filters are `N` independent channels (one per joint or DOF) in fixed-size
//! arrays, and so is the observer: no allocation.
#![allow(clippy::needless_range_loop)] // per-channel loops over parallel arrays read best indexed

/// Errors building a filter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// The sample period is not a positive finite number of seconds.
    #[error("sample period must be positive and finite, got {0} s")]
    BadPeriod(f64),
    /// A time constant or cut-off is not positive and finite.
    #[error("{name} must be positive and finite, got {value}")]
    BadParameter {
        /// Which parameter (with its unit).
        name: &'static str,
        /// The value given.
        value: f64,
    },
}

fn check_period(t: f64) -> Result<(), FilterError> {
    if t.is_finite() && t > 0.0 {
        Ok(())
    } else {
        Err(FilterError::BadPeriod(t))
    }
}

/// Filtered derivative s/(τc s + 1) on `N` channels (thesis (4.1) and 4.3), Tustin
/// discretization. Input in any unit u, output in u/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilteredDerivative<const N: usize> {
    a: f64,
    g: f64,
    prev_x: [f64; N],
    y: [f64; N],
    primed: bool,
}

impl<const N: usize> FilteredDerivative<N> {
    /// A filtered derivative with time constant `tau_c` (s) at sample period `dt` (s).
    pub fn new(tau_c: f64, dt: f64) -> Result<Self, FilterError> {
        check_period(dt)?;
        if !(tau_c.is_finite() && tau_c > 0.0) {
            return Err(FilterError::BadParameter {
                name: "tau_c (s)",
                value: tau_c,
            });
        }
        let den = 2.0 * tau_c + dt;
        Ok(FilteredDerivative {
            a: (2.0 * tau_c - dt) / den,
            g: 2.0 / den,
            prev_x: [0.0; N],
            y: [0.0; N],
            primed: false,
        })
    }

    /// Restarts from rest at `x` (the first sample after a reset gives zero rate,
    /// never a step-sized spike).
    pub fn reset(&mut self, x: &[f64; N]) {
        self.prev_x = *x;
        self.y = [0.0; N];
        self.primed = true;
    }

    /// Feeds one sample and returns the rate estimate (u/s). The first sample ever
    /// primes the filter and returns zero. A non-finite input leaves the state
    /// untouched and returns the previous estimate.
    pub fn update(&mut self, x: &[f64; N]) -> [f64; N] {
        if x.iter().any(|v| !v.is_finite()) {
            return self.y;
        }
        if !self.primed {
            self.reset(x);
            return self.y;
        }
        for i in 0..N {
            self.y[i] = self.a * self.y[i] + self.g * (x[i] - self.prev_x[i]);
        }
        self.prev_x = *x;
        self.y
    }

    /// The last estimate (u/s).
    pub fn output(&self) -> [f64; N] {
        self.y
    }
}

/// Velocity observer on `N` channels from a quantized position and the known
/// input (module docs): three poles at e^(−ω_o T), a dead band of half a step.
/// Position in u, input in any unit f, `gain` in u/s² per f; output in u/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityObserver<const N: usize> {
    phi: [[f64; 3]; 3],
    gamma: [f64; 3],
    l: [f64; 3],
    deadband: f64,
    dt: f64,
    settle: f64,
    out: [f64; N],
    sum: [f64; N],
    /// Per channel, the change of p̂ over the last period ÷ T.
    rate: [f64; N],
    /// Per channel: position, velocity, unknown force.
    x: [[f64; 3]; N],
    primed: bool,
}

impl<const N: usize> VelocityObserver<N> {
    /// An observer for acceleration `gain` per unit input (u/s² per f; 100/m for
    /// cm and N), bandwidth `omega_o` (rad/s, the triple pole) at period `dt` (s),
    /// for readings quantized to steps of 2·`deadband` (u; 0 for none), paying
    /// back the gap between position and summed output over `settle_s` (s, at
    /// least one period).
    pub fn new(
        gain: f64,
        omega_o: f64,
        deadband: f64,
        settle_s: f64,
        dt: f64,
    ) -> Result<Self, FilterError> {
        check_period(dt)?;
        if !(deadband.is_finite() && deadband >= 0.0) {
            return Err(FilterError::BadParameter {
                name: "deadband (u)",
                value: deadband,
            });
        }
        for (name, value) in [
            ("observer gain (u/s² per f)", gain),
            ("omega_o (rad/s)", omega_o),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FilterError::BadParameter { name, value });
            }
        }
        use nalgebra::{Matrix3, RowVector3, Vector3};
        let (t, g) = (dt, gain);
        let phi = Matrix3::new(1.0, t, 0.5 * g * t * t, 0.0, 1.0, g * t, 0.0, 0.0, 1.0);
        let c = RowVector3::new(1.0, 0.0, 0.0);
        let (c1, c2) = (c * phi, c * phi * phi);
        let o = Matrix3::from_rows(&[c1, c2, c2 * phi]);
        let z = (-omega_o * dt).exp();
        let a = phi - Matrix3::identity() * z;
        let l = o
            .try_inverse()
            .map(|oi| a * a * a * oi * Vector3::new(0.0, 0.0, 1.0))
            .filter(|l| l.iter().all(|v| v.is_finite()))
            .ok_or(FilterError::BadParameter {
                name: "omega_o·dt (observer not placeable)",
                value: omega_o * dt,
            })?;
        let mut p = [[0.0; 3]; 3];
        for (i, row) in p.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = phi[(i, j)];
            }
        }
        Ok(VelocityObserver {
            phi: p,
            gamma: [0.5 * g * t * t, g * t, 0.0],
            l: [l[0], l[1], l[2]],
            deadband,
            dt,
            settle: settle_s.max(dt),
            out: [0.0; N],
            sum: [0.0; N],
            rate: [0.0; N],
            x: [[0.0; 3]; N],
            primed: false,
        })
    }

    /// Restarts from rest at position `y`, no unknown force.
    pub fn reset(&mut self, y: &[f64; N]) {
        for i in 0..N {
            self.x[i] = [y[i], 0.0, 0.0];
        }
        self.out = [0.0; N];
        self.rate = [0.0; N];
        self.sum = *y;
        self.primed = true;
    }

    /// Feeds the position `y` read now and the force `f` applied over the last
    /// period; returns the velocity estimate (u/s). The first sample primes the
    /// observer at rest. A non-finite input leaves the state untouched.
    pub fn update(&mut self, y: &[f64; N], f: &[f64; N]) -> [f64; N] {
        if y.iter().chain(f).any(|v| !v.is_finite()) {
            return self.output();
        }
        if !self.primed {
            self.reset(y);
            return self.output();
        }
        for i in 0..N {
            let x = self.x[i];
            let mut bar = [0.0; 3];
            for (r, b) in bar.iter_mut().enumerate() {
                *b = self.phi[r][0] * x[0]
                    + self.phi[r][1] * x[1]
                    + self.phi[r][2] * x[2]
                    + self.gamma[r] * f[i];
            }
            // A quantized reading says only that the position is within half a
            // step of it: a prediction inside that cell is not corrected.
            let e = y[i] - bar[0];
            let innovation = e - e.clamp(-self.deadband, self.deadband);
            for r in 0..3 {
                self.x[i][r] = bar[r] + self.l[r] * innovation;
            }
            self.rate[i] = (self.x[i][0] - x[0]) / self.dt;
            // Sum the outputs to the estimated position: the velocity plus the
            // deficit of the outputs' sum, paid back over `settle`.
            let v = self.x[i][1];
            let deficit = self.x[i][0] - self.sum[i] - self.dt * v;
            self.out[i] = v + deficit / self.settle;
            self.sum[i] += self.dt * self.out[i];
        }
        self.output()
    }

    /// The last velocity estimate (u/s): v̂ plus the payback of the gap between p̂
    /// and the sum of the estimates (module docs).
    pub fn output(&self) -> [f64; N] {
        self.out
    }

    /// The rate of the position estimate over the last period, (p̂(k) −
    /// p̂(k−1))/T (u/s): it sums to p̂ exactly, without the payback's lag, and
    /// changes only by the model's prediction and, when the prediction leaves
    /// the reading's cell, by a kick L₁·innovation/T.
    pub fn position_rate(&self) -> [f64; N] {
        self.rate
    }

    /// The estimator's error matrix (I − L C) Φ (for checks of its poles).
    pub fn error_matrix(&self) -> [[f64; 3]; 3] {
        let mut m = self.phi;
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] -= self.l[r] * self.phi[0][c];
            }
        }
        m
    }
}

/// First-order low-pass 1/(s/ω_c + 1) on `N` channels, Tustin discretization: the
/// LPF on outgoing waves (4.4, 4.5). Gain ≤ 1 at every frequency, hence passive on
/// waves. A channel with cut-off `None` passes its input through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass<const N: usize> {
    a: [f64; N],
    g: [f64; N],
    pass: [bool; N],
    prev_x: [f64; N],
    y: [f64; N],
}

impl<const N: usize> LowPass<N> {
    /// Per-channel cut-offs `omega_c` (rad/s; `None` = no filter) at period `dt` (s).
    pub fn new(omega_c: &[Option<f64>; N], dt: f64) -> Result<Self, FilterError> {
        check_period(dt)?;
        let mut a = [0.0; N];
        let mut g = [0.0; N];
        let mut pass = [true; N];
        for i in 0..N {
            if let Some(w) = omega_c[i] {
                if !(w.is_finite() && w > 0.0) {
                    return Err(FilterError::BadParameter {
                        name: "low-pass cut-off (rad/s)",
                        value: w,
                    });
                }
                let d = w * dt;
                a[i] = (2.0 - d) / (2.0 + d);
                g[i] = d / (2.0 + d);
                pass[i] = false;
            }
        }
        Ok(LowPass {
            a,
            g,
            pass,
            prev_x: [0.0; N],
            y: [0.0; N],
        })
    }

    /// Back to zero state.
    pub fn reset(&mut self) {
        self.prev_x = [0.0; N];
        self.y = [0.0; N];
    }

    /// Feeds one sample, returns the filtered one. Non-finite input counts as 0.
    pub fn update(&mut self, x: &[f64; N]) -> [f64; N] {
        for i in 0..N {
            let xi = if x[i].is_finite() { x[i] } else { 0.0 };
            self.y[i] = if self.pass[i] {
                xi
            } else {
                self.a[i] * self.y[i] + self.g[i] * (xi + self.prev_x[i])
            };
            self.prev_x[i] = xi;
        }
        self.y
    }

    /// The magnitude of the discrete frequency response of channel `i` at `omega`
    /// (rad/s) for period `dt`: |H(e^{jωT})|, ≤ 1 everywhere.
    pub fn gain(&self, i: usize, omega: f64, dt: f64) -> f64 {
        if i >= N || self.pass[i] {
            return 1.0;
        }
        // H(z) = g (1 + z⁻¹) / (1 − a z⁻¹)
        let (s, c) = (omega * dt).sin_cos();
        let num = ((1.0 + c).powi(2) + s * s).sqrt() * self.g[i];
        let den = ((1.0 - self.a[i] * c).powi(2) + (self.a[i] * s).powi(2)).sqrt();
        num / den
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filtered_derivative_of_a_ramp_converges_to_its_slope() {
        for &(tau, dt) in &[
            (0.002, 0.001),
            (0.025, 0.001),
            (0.002, 0.0001),
            (0.025, 0.0005),
        ] {
            let mut f = FilteredDerivative::<2>::new(tau, dt).unwrap();
            let mut y = [0.0; 2];
            for k in 0..5000 {
                let t = k as f64 * dt;
                y = f.update(&[3.0 * t, -0.5 * t + 1.0]);
            }
            assert!((y[0] - 3.0).abs() < 1e-9, "{tau} {dt}: {y:?}");
            assert!((y[1] + 0.5).abs() < 1e-9, "{tau} {dt}: {y:?}");
        }
    }

    #[test]
    fn low_pass_gain_never_exceeds_one() {
        for &w in &[1.0, 8.0, 20.0, 500.0, 5000.0] {
            for &dt in &[0.001, 0.0001] {
                let f = LowPass::<1>::new(&[Some(w)], dt).unwrap();
                for k in 0..=1000 {
                    let om = k as f64 / 1000.0 * std::f64::consts::PI / dt;
                    assert!(f.gain(0, om, dt) <= 1.0 + 1e-12);
                }
                assert!((f.gain(0, 0.0, dt) - 1.0).abs() < 1e-12);
            }
        }
    }

    /// One count of a 1000-CPR encoder (rad) and a reading quantized to it.
    const COUNT: f64 = std::f64::consts::TAU / 1000.0;
    fn quantized(x: f64) -> f64 {
        (x / COUNT).round() * COUNT
    }

    /// Buzz of a velocity estimate: its RMS deviation from its own centred moving
    /// average over 51 samples (what the lab calls chatter).
    fn buzz(e: &[f64]) -> f64 {
        let h = 25;
        let r: Vec<f64> = (h..e.len() - h)
            .map(|i| e[i] - e[i - h..=i + h].iter().sum::<f64>() / (2 * h + 1) as f64)
            .collect();
        (r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64).sqrt()
    }

    /// Over 1…5 s at 1 kHz on a quantized trajectory `x`, for the observer (5 Hz,
    /// dead band of half a count, 0.3 s payback; `a` is its known input) and for
    /// the master's filtered derivative (τc = 25 ms): the buzz of each, the RMS
    /// error of each one's 51-sample moving average against the true velocity,
    /// and how far the observer's summed estimates drifted from the position.
    fn errors(x: impl Fn(f64) -> f64, a: impl Fn(f64) -> f64) -> ([f64; 2], [f64; 2], f64) {
        let dt = 1e-3;
        let mut obs =
            VelocityObserver::<1>::new(1.0, std::f64::consts::TAU * 5.0, 0.5 * COUNT, 0.3, dt)
                .unwrap();
        let mut fd = FilteredDerivative::<1>::new(0.025, dt).unwrap();
        let (mut eo, mut ef, mut vt) = (Vec::new(), Vec::new(), Vec::new());
        let (mut sum, mut gap0) = (x(0.0), None);
        for k in 0..5000 {
            let t = k as f64 * dt;
            let y = [quantized(x(t))];
            // The input held over the period that ends at this reading.
            let o = obs.update(&y, &[a(t - 0.5 * dt)])[0];
            let d = fd.update(&y)[0];
            if k > 0 {
                sum += o * dt;
            }
            if t >= 1.0 {
                gap0.get_or_insert(sum - x(t));
                eo.push(o);
                ef.push(d);
                vt.push((x(t) - x(t - dt)) / dt);
            }
        }
        let slow = |e: &[f64]| {
            let h = 25;
            let s: f64 = (h..e.len() - h)
                .map(|i| {
                    let m = e[i - h..=i + h].iter().sum::<f64>() / (2 * h + 1) as f64;
                    (m - vt[i]).powi(2)
                })
                .sum();
            (s / (e.len() - 2 * h) as f64).sqrt()
        };
        let drift = (sum - x(4.999)) - gap0.unwrap_or(0.0);
        ([buzz(&eo), buzz(&ef)], [slow(&eo), slow(&ef)], drift)
    }

    #[test]
    fn observer_poles_are_where_they_were_placed() {
        for &(hz, dt) in &[(6.0, 1e-3), (20.0, 1e-4), (2.0, 1e-3), (6.0, 1e-2)] {
            let w = std::f64::consts::TAU * hz;
            let o = VelocityObserver::<1>::new(7.0, w, 0.0, 0.1, dt).unwrap();
            let z = (-w * dt).exp();
            let m = nalgebra::Matrix3::from_fn(|r, c| o.error_matrix()[r][c])
                - nalgebra::Matrix3::identity() * z;
            // (M − zI)³ = 0 exactly when every eigenvalue of M is z.
            let cube = m * m * m;
            assert!(cube.norm() < 1e-9, "{hz} Hz {dt} s: {cube}");
        }
    }

    #[test]
    fn observer_buzzes_a_fraction_of_the_filtered_derivative_on_a_quantized_ramp() {
        // 0.05 rad/s is one count every 126 ms.
        for v in [0.05, 0.5, -2.0] {
            let (buzz, slow, drift) = errors(|t| v * t + 0.3, |_| 0.0);
            eprintln!(
                "ramp {v} rad/s: buzz {buzz:.4?}, slow error {slow:.4?} rad/s, drift {drift:.1e} rad"
            );
            // At one count per 126 ms the observer's own steps are half the
            // filtered derivative's pulses; faster, a few per cent.
            let share = if v.abs() < 0.1 { 0.6 } else { 0.1 };
            assert!(buzz[0] < share * buzz[1], "ramp {v}: buzz {buzz:?}");
            // One count per 25 ms at most, slowly.
            assert!(slow[0] < COUNT / 0.025, "ramp {v}: slow error {slow:?}");
            assert!(drift.abs() < COUNT, "ramp {v}: the sum drifted {drift} rad");
        }
    }

    #[test]
    fn observer_buzzes_a_fraction_of_the_filtered_derivative_on_a_quantized_sine() {
        // 0.05 rad at 1 Hz (0.31 rad/s peak), hand-driven (input unknown, zero)
        // and driven by a known input (the true acceleration).
        let (a0, w) = (0.05, std::f64::consts::TAU);
        let x = move |t: f64| a0 * (w * t).sin();
        for known in [false, true] {
            let acc = move |t: f64| {
                if known {
                    -a0 * w * w * (w * t).sin()
                } else {
                    0.0
                }
            };
            let (buzz, slow, drift) = errors(x, acc);
            eprintln!(
                "sine, input known {known}: buzz {buzz:.4?}, slow error {slow:.4?} rad/s, drift {drift:.1e} rad"
            );
            assert!(buzz[0] < 0.25 * buzz[1], "known {known}: buzz {buzz:?}");
            assert!(
                slow[0] < 0.25 * a0 * w,
                "known {known}: slow error {slow:?}"
            );
            assert!(
                drift.abs() < 2.0 * COUNT,
                "known {known}: drift {drift} rad"
            );
        }
    }

    #[test]
    fn observer_position_rate_sums_to_the_position_without_the_paybacks_lag() {
        // A hand-driven (input unknown) quantized sine, 0.05 rad at 1 Hz, and a
        // ramp: the largest gap over 1…5 s between the true angle and the sum of
        // the position's rate, and the sum of the paid-back output; and the
        // rate's buzz against the filtered derivative's.
        let dt = 1e-3;
        let (a0, w) = (0.05, std::f64::consts::TAU);
        let sine = move |t: f64| a0 * (w * t).sin();
        let ramp = |t: f64| 0.5 * t + 0.3;
        for (what, x) in [
            ("sine", &sine as &dyn Fn(f64) -> f64),
            ("ramp", &ramp as &dyn Fn(f64) -> f64),
        ] {
            let mut obs =
                VelocityObserver::<1>::new(1.0, std::f64::consts::TAU * 5.0, 0.5 * COUNT, 0.3, dt)
                    .unwrap();
            let mut fd = FilteredDerivative::<1>::new(0.025, dt).unwrap();
            let (mut s_rate, mut s_out) = (x(0.0), x(0.0));
            let (mut gap_rate, mut gap_out) = (0.0_f64, 0.0_f64);
            let (mut rate, mut filt) = (Vec::new(), Vec::new());
            for k in 0..5000 {
                let t = k as f64 * dt;
                let y = [quantized(x(t))];
                let o = obs.update(&y, &[0.0])[0];
                let d = fd.update(&y)[0];
                let r = obs.position_rate()[0];
                if k > 0 {
                    s_rate += r * dt;
                    s_out += o * dt;
                }
                if t >= 1.0 {
                    gap_rate = gap_rate.max((s_rate - x(t)).abs());
                    gap_out = gap_out.max((s_out - x(t)).abs());
                    rate.push(r);
                    filt.push(d);
                }
            }
            let (br, bf) = (buzz(&rate), buzz(&filt));
            eprintln!(
                "{what}: gap of the summed rate {:.2} counts, of the summed output {:.2} counts; buzz rate {br:.4}, filtered {bf:.4} rad/s",
                gap_rate / COUNT,
                gap_out / COUNT
            );
            // The rate sums to p̂, within a count of the reading, itself within
            // half a count of the truth.
            assert!(gap_rate < 1.5 * COUNT, "{what}: {gap_rate}");
            assert!(gap_rate < gap_out, "{what}: {gap_rate} vs {gap_out}");
            assert!(br < bf, "{what}: buzz {br} vs {bf}");
        }
    }

    #[test]
    fn bad_filter_parameters_are_typed_errors() {
        assert!(FilteredDerivative::<1>::new(0.0, 0.001).is_err());
        assert!(FilteredDerivative::<1>::new(0.01, f64::NAN).is_err());
        assert!(LowPass::<1>::new(&[Some(-1.0)], 0.001).is_err());
        assert!(VelocityObserver::<1>::new(1.0, 0.0, 0.0, 0.1, 0.001).is_err());
        assert!(VelocityObserver::<1>::new(1.0, 10.0, -1.0, 0.1, 0.001).is_err());
    }
}
