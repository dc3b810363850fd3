//! The two filters the schemes use, both discretized with the bilinear (Tustin)
//! transform s ← (2/T)(z−1)/(z+1) from the sample period, so they stay correct at
//! any fast-loop rate (1–10 kHz):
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
//! Both are `N` independent channels (one per joint or DOF) in fixed-size arrays:
//! no allocation.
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

    #[test]
    fn bad_filter_parameters_are_typed_errors() {
        assert!(FilteredDerivative::<1>::new(0.0, 0.001).is_err());
        assert!(FilteredDerivative::<1>::new(0.01, f64::NAN).is_err());
        assert!(LowPass::<1>::new(&[Some(-1.0)], 0.001).is_err());
    }
}
