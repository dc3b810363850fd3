//! The channel energy observer of passivity notes §1:
//!
//! S(k) = (T/2) Σ_{j≤k} [u_m(j)² + u_s(j)² − v_m(j)² − v_s(j)²] ≥ 0  ⇔  passive.
//!
//! Each end sees only its own waves: the master puts u_m into the channel and takes
//! v_m out of it; the slave puts u_s in and takes v_s out. So each end keeps a
//! [`PortEnergy`] of its own in/out wave energy (cheap enough for every tick, and
//! exportable as a metric), and S is the sum of the two ends' parts
//! ([`ChannelEnergy::observe`]). In tests both parts are at hand every tick; live,
//! one end combines its own part with the other's last reported value.
//!
//! Sums use Neumaier-compensated summation so that S, a small difference of two
//! large totals, keeps its accuracy over long sessions. Energies are in wave units²
//! × s (with the project's units, N·cm).

/// A compensated (Neumaier) running sum.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CompensatedSum {
    sum: f64,
    comp: f64,
}

impl CompensatedSum {
    /// Adds x (non-finite values are ignored, so the sum never becomes NaN).
    pub fn add(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.comp += (self.sum - t) + x;
        } else {
            self.comp += (x - t) + self.sum;
        }
        self.sum = t;
    }

    /// The sum.
    pub fn value(&self) -> f64 {
        self.sum + self.comp
    }
}

/// One end's share of the channel energy: what its waves put into the channel and
/// what they took out of it, each (T/2)·Σ(wave²) over all DOF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PortEnergy {
    half_period: f64,
    into_channel: CompensatedSum,
    out_of_channel: CompensatedSum,
    net: CompensatedSum,
}

impl PortEnergy {
    /// For sample period T (s).
    pub fn new(sample_period: f64) -> Self {
        PortEnergy {
            half_period: 0.5 * sample_period,
            into_channel: CompensatedSum::default(),
            out_of_channel: CompensatedSum::default(),
            net: CompensatedSum::default(),
        }
    }

    /// One tick at this end: `into` the waves it sent into the channel (u_m at the
    /// master, u_s at the slave), `out` the waves it received from it (v_m, v_s),
    /// per DOF, wave units.
    pub fn record<const N: usize>(&mut self, into: &[f64; N], out: &[f64; N]) {
        let mut e_in = 0.0;
        let mut e_out = 0.0;
        for d in 0..N {
            e_in += into[d] * into[d];
            e_out += out[d] * out[d];
        }
        self.record_energy(e_in, e_out);
    }

    /// One tick given the squared-wave sums directly (Σ_d u², Σ_d v²).
    pub fn record_energy(&mut self, sq_in: f64, sq_out: f64) {
        let a = self.half_period * sq_in;
        let b = self.half_period * sq_out;
        self.into_channel.add(a);
        self.out_of_channel.add(b);
        self.net.add(a);
        self.net.add(-b);
    }

    /// Energy this end put into the channel, (T/2)Σu².
    pub fn into_channel(&self) -> f64 {
        self.into_channel.value()
    }

    /// Energy this end took out of the channel, (T/2)Σv².
    pub fn out_of_channel(&self) -> f64 {
        self.out_of_channel.value()
    }

    /// This end's share of S: into − out.
    pub fn net(&self) -> f64 {
        self.net.value()
    }
}

/// Combines both ends into S(k) and remembers the smallest value seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelEnergy {
    last: f64,
    min: f64,
    min_at: u64,
    observations: u64,
}

impl Default for ChannelEnergy {
    fn default() -> Self {
        ChannelEnergy {
            last: 0.0,
            min: 0.0,
            min_at: 0,
            observations: 0,
        }
    }
}

impl ChannelEnergy {
    /// S(k) from the two ends' parts (wave units² × s); also tracks the minimum.
    pub fn observe(&mut self, master: &PortEnergy, slave: &PortEnergy) -> f64 {
        self.observe_value(master.net() + slave.net())
    }

    /// Records an S value computed elsewhere (e.g. from a remote end's report).
    pub fn observe_value(&mut self, s: f64) -> f64 {
        self.observations += 1;
        if s < self.min {
            self.min = s;
            self.min_at = self.observations;
        }
        self.last = s;
        s
    }

    /// The last S observed.
    pub fn last(&self) -> f64 {
        self.last
    }

    /// The smallest S observed (0 before any; S(0) = 0).
    pub fn min(&self) -> f64 {
        self.min
    }

    /// The observation number (1-based) at which the minimum was seen; 0 if S
    /// never went below 0.
    pub fn min_at(&self) -> u64 {
        self.min_at
    }
}
