//! Channel energy accounting: one passivity figure for every scheme
//! (passivity notes §1).
//!
//! At the ports: E(k) = T Σ_{j≤k} (power into the channel at the master port −
//! power out of it at the slave port), with each side's [`Port`] giving the force
//! and velocity at its channel port. On the wave schemes this equals the wave
//! energy S(k) = (T/2) Σ (u_m² + u_s² − v_m² − v_s²) ([`WaveEnergy`]), checked in
//! `core/tests/scheme_wave.rs`. A passive channel keeps E(k) ≥ 0 at every tick.
//!
//! Powers are converted to watts: the linear rows are N × cm/s (× 0.01 → W), the
//! angular rows N·m × rad/s (W); energies are in joules.

use crate::scheme::Port;

/// Weights that turn F·ẋ per row into watts: 0.01 on x y z (N·cm/s), 1 on φ θ ψ.
pub const SI_POWER_WEIGHTS: [f64; 6] = [0.01, 0.01, 0.01, 1.0, 1.0, 1.0];

/// Power (W) through a port: Σ wᵢ Fᵢ ẋᵢ with [`SI_POWER_WEIGHTS`].
#[inline]
pub fn port_power(p: &Port) -> f64 {
    (0..6)
        .map(|i| SI_POWER_WEIGHTS[i] * p.force[i] * p.velocity[i])
        .sum()
}

/// Running E(k) (J) from the two ports, with its minimum so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelEnergy {
    dt: f64,
    e: f64,
    min: f64,
}

impl ChannelEnergy {
    /// Zero energy, sample period `dt` (s).
    pub fn new(dt: f64) -> Self {
        ChannelEnergy {
            dt,
            e: 0.0,
            min: 0.0,
        }
    }

    /// Adds one tick: T·(P_in at `master` − P_out at `slave`); returns E(k) (J).
    pub fn update(&mut self, master: &Port, slave: &Port) -> f64 {
        let de = self.dt * (port_power(master) - port_power(slave));
        if de.is_finite() {
            self.e += de;
        }
        self.min = self.min.min(self.e);
        self.e
    }

    /// E(k) (J).
    pub fn energy(&self) -> f64 {
        self.e
    }

    /// min over j ≤ k of E(j) (J); < 0 means the channel generated energy.
    pub fn min(&self) -> f64 {
        self.min
    }
}

/// Running wave energy S(k) (J) from the four waves at the ports, one wave per
/// DOF, squared waves weighted by [`SI_POWER_WEIGHTS`] (passivity notes §1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaveEnergy {
    dt: f64,
    s: f64,
    min: f64,
}

impl WaveEnergy {
    /// Zero energy, sample period `dt` (s).
    pub fn new(dt: f64) -> Self {
        WaveEnergy {
            dt,
            s: 0.0,
            min: 0.0,
        }
    }

    /// Adds one tick of S(k) = (T/2)Σ[u_m² + u_s² − v_m² − v_s²]: `u_m` sent by the
    /// master, `v_m` received by it, `u_s` sent by the slave, `v_s` received by it.
    pub fn update(
        &mut self,
        u_m: &[f64; 6],
        v_m: &[f64; 6],
        u_s: &[f64; 6],
        v_s: &[f64; 6],
    ) -> f64 {
        let mut p = 0.0;
        for i in 0..6 {
            p += SI_POWER_WEIGHTS[i]
                * (u_m[i] * u_m[i] + u_s[i] * u_s[i] - v_m[i] * v_m[i] - v_s[i] * v_s[i]);
        }
        let ds = 0.5 * self.dt * p;
        if ds.is_finite() {
            self.s += ds;
        }
        self.min = self.min.min(self.s);
        self.s
    }

    /// S(k) (J).
    pub fn energy(&self) -> f64 {
        self.s
    }

    /// min over j ≤ k of S(j) (J).
    pub fn min(&self) -> f64 {
        self.min
    }
}
