//! The channel as a scheme sees it: one direction of the link carrying one
//! 6-vector per tick.
//!
//! A scheme's master and slave sides exchange [`Sample`]s; what sits between them
//! is a [`Channel`] per direction. The plain delayed stream ([`DelayLine`]) lives
//! here; the Communication Signal Management and wave-integral channels, and the
//! emulated internet link under them, are `teleop-net`'s implementations of the
//! same trait. In the sites the two ends of a channel run on different hosts; the
//! trait is then implemented by the sending and receiving halves around Zenoh.

/// Flags that travel with every sample (the wire carries them as bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Flags {
    /// Operator's button held (clutch).
    pub clutch: bool,
    /// Master → slave: the start-up button's state (5.6 item 3). Slave → master:
    /// the robot waits for the operator's start-up (after a lost link, or its
    /// contact-force guard), not merely holding.
    pub button: bool,
    /// E-stop pressed at the sender (latched by the receiver, appendix B.1).
    pub estop: bool,
}

/// What one side sends the other in one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// The transmitted signal per DOF [x y z φ θ ψ]: a pose (KFB forward), a force
    /// (KFB/PEB back), a velocity (PEB forward) or a wave (wave schemes); units per
    /// scheme (cm, rad, N, N·m, cm/s, rad/s, or √(N·cm/s)-like wave units).
    pub value: [f64; 6],
    /// A scalar side value: the sender's cumulative input energy (J) for TDPA,
    /// unused (0) otherwise.
    pub energy: f64,
    /// Flags.
    pub flags: Flags,
}

/// One direction of the link: every tick the sender's sample goes in, and what the
/// receiving end has for this tick comes out (`None`: nothing new arrived — the
/// scheme decides what that means: waves read zero, a pose is held).
pub trait Channel {
    /// Advances the channel by one tick `tick` (integer, period fixed by the caller)
    /// with the sender's `sample`; returns what the receiver gets this tick.
    fn transmit(&mut self, tick: u64, sample: &Sample) -> Option<Sample>;
}

/// A constant delay of `delay_ticks` ticks, lossless and in order: the plain delayed
/// stream of the thesis's experiments. `delay_ticks = 0` passes samples straight
/// through. Allocates its ring once, at construction.
#[derive(Debug, Clone)]
pub struct DelayLine {
    ring: Vec<Sample>,
    delay: usize,
    head: usize,
    filled: usize,
}

impl DelayLine {
    /// A delay of `delay_ticks` ticks.
    pub fn new(delay_ticks: usize) -> Self {
        DelayLine {
            ring: vec![Sample::default(); delay_ticks.max(1)],
            delay: delay_ticks,
            head: 0,
            filled: 0,
        }
    }

    /// The delay in ticks.
    pub fn delay_ticks(&self) -> usize {
        self.delay
    }
}

impl Channel for DelayLine {
    fn transmit(&mut self, _tick: u64, sample: &Sample) -> Option<Sample> {
        if self.delay == 0 {
            return Some(*sample);
        }
        let out = self.ring[self.head];
        self.ring[self.head] = *sample;
        self.head = (self.head + 1) % self.delay;
        if self.filled < self.delay {
            self.filled += 1;
            None
        } else {
            Some(out)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(x: f64) -> Sample {
        Sample {
            value: [x; 6],
            ..Sample::default()
        }
    }

    #[test]
    fn delay_line_delivers_each_sample_exactly_delay_ticks_later() {
        let mut d = DelayLine::new(3);
        let out: Vec<Option<f64>> = (0..6)
            .map(|k| d.transmit(k, &s(k as f64)).map(|x| x.value[0]))
            .collect();
        assert_eq!(out, vec![None, None, None, Some(0.0), Some(1.0), Some(2.0)]);
        let mut z = DelayLine::new(0);
        assert_eq!(z.transmit(0, &s(5.0)).map(|x| x.value[0]), Some(5.0));
    }
}
