//! The link state machine of a site, pure (time is an argument).
//!
//! | state        | when |
//! |--------------|------|
//! | `Connecting` | no Hello of the peer accepted yet, or no valid packets flowing since |
//! | `Engaged`    | Hello accepted, peer alive, newest valid packet at most `degraded_after` old |
//! | `Degraded`   | engaged, but the newest valid packet is older than `degraded_after` |
//! | `Lost`       | was engaged, and the newest valid packet is older than the watchdog, or the peer's liveliness token is gone |
//!
//! "Valid packet" is one the receive endpoint accepted (decoded, right session,
//! newer than the last): garbage, replays and other sessions never refresh the
//! link. From `Connecting` or `Lost` the link goes to `Engaged` only when valid
//! packets flow: [`ENGAGE_AFTER`] of them, each within the watchdog of the one
//! before. One stray packet does not: the sample Zenoh sends on the reliable link in
//! the instant its best-effort link closes (it falls back to any link) arrived a
//! whole delay after the loss and made the link engaged for 11 ms, and then lost
//! once more. Whether the robot may follow then is the site's start-up rule, not
//! the link's.

use serde::Serialize;

/// The link's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum LinkState {
    /// Waiting for the peer.
    #[default]
    Connecting = 0,
    /// Samples flowing.
    Engaged = 1,
    /// Samples late.
    Degraded = 2,
    /// Peer silent past the watchdog or gone.
    Lost = 3,
}

impl LinkState {
    /// Engaged or degraded: samples from the peer are in use.
    pub fn is_up(self) -> bool {
        matches!(self, LinkState::Engaged | LinkState::Degraded)
    }

    /// Lower-case name, as in the state JSON and the metrics.
    pub fn as_str(self) -> &'static str {
        match self {
            LinkState::Connecting => "connecting",
            LinkState::Engaged => "engaged",
            LinkState::Degraded => "degraded",
            LinkState::Lost => "lost",
        }
    }
}

/// Valid packets in a row (each within the watchdog of the one before) that take
/// the link from `Connecting` or `Lost` to `Engaged`.
pub const ENGAGE_AFTER: u32 = 3;

/// The link supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSupervisor {
    watchdog_us: u64,
    degraded_us: u64,
    hello_ok: bool,
    peer_alive: bool,
    last_valid_us: Option<u64>,
    /// Valid packets in a row, each within `watchdog_us` of the one before.
    streak: u32,
    ever_engaged: bool,
    state: LinkState,
    /// Times the link went to `Lost`.
    pub losses: u64,
}

impl LinkSupervisor {
    /// A supervisor with the watchdog `watchdog_us` and the degraded threshold
    /// `degraded_us` (µs, `degraded_us` ≤ `watchdog_us`).
    pub fn new(watchdog_us: u64, degraded_us: u64) -> Self {
        LinkSupervisor {
            watchdog_us,
            degraded_us: degraded_us.min(watchdog_us),
            hello_ok: false,
            peer_alive: true,
            last_valid_us: None,
            streak: 0,
            ever_engaged: false,
            state: LinkState::Connecting,
            losses: 0,
        }
    }

    /// The peer's Hello was accepted (true) or a new session starts (false).
    pub fn set_hello(&mut self, ok: bool) {
        self.hello_ok = ok;
        if !ok {
            self.last_valid_us = None;
            self.streak = 0;
        }
    }

    /// The peer's liveliness token appeared (true) or vanished (false).
    pub fn set_peer_alive(&mut self, alive: bool) {
        self.peer_alive = alive;
    }

    /// A valid packet was accepted at `now_us`.
    pub fn on_valid_packet(&mut self, now_us: u64) {
        let flowing = self
            .last_valid_us
            .is_some_and(|t| now_us.saturating_sub(t) <= self.watchdog_us);
        self.streak = if flowing {
            self.streak.saturating_add(1)
        } else {
            1
        };
        self.last_valid_us = Some(now_us);
    }

    /// µs since the newest valid packet (`None` before the first).
    pub fn age_us(&self, now_us: u64) -> Option<u64> {
        self.last_valid_us.map(|t| now_us.saturating_sub(t))
    }

    /// The state at `now_us`.
    pub fn update(&mut self, now_us: u64) -> LinkState {
        let age = self.age_us(now_us);
        // Up already, or packets flowing: a single one does not engage.
        let flows = matches!(self.state, LinkState::Engaged | LinkState::Degraded)
            || self.streak >= ENGAGE_AFTER;
        let next = match (self.hello_ok, age) {
            (true, Some(a)) if flows && self.peer_alive && a <= self.degraded_us => {
                LinkState::Engaged
            }
            (true, Some(a)) if flows && self.peer_alive && a <= self.watchdog_us => {
                LinkState::Degraded
            }
            _ if self.ever_engaged => LinkState::Lost,
            _ => LinkState::Connecting,
        };
        if matches!(next, LinkState::Engaged | LinkState::Degraded) {
            self.ever_engaged = true;
        }
        if next == LinkState::Lost && self.state != LinkState::Lost {
            self.losses += 1;
        }
        self.state = next;
        next
    }

    /// The state after the last update.
    pub fn state(&self) -> LinkState {
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_goes_connecting_engaged_degraded_lost_and_back() {
        let mut l = LinkSupervisor::new(30_000, 10_000);
        assert_eq!(l.update(0), LinkState::Connecting);
        l.on_valid_packet(1_000);
        assert_eq!(l.update(1_000), LinkState::Connecting, "no hello yet");
        l.set_hello(true);
        l.on_valid_packet(1_500);
        assert_eq!(l.update(1_500), LinkState::Connecting, "two packets");
        l.on_valid_packet(2_000);
        assert_eq!(l.update(2_000), LinkState::Engaged);
        assert_eq!(l.update(12_000), LinkState::Engaged, "age = degraded");
        assert_eq!(l.update(12_001), LinkState::Degraded);
        assert_eq!(l.update(32_000), LinkState::Degraded, "age = watchdog");
        assert_eq!(l.update(32_001), LinkState::Lost);
        assert_eq!(l.losses, 1);
        for t in [40_000, 41_000, 42_000] {
            l.on_valid_packet(t);
        }
        assert_eq!(l.update(42_500), LinkState::Engaged);
        // Once up, one packet within the watchdog keeps it up.
        assert_eq!(l.update(60_000), LinkState::Degraded);
        l.on_valid_packet(65_000);
        assert_eq!(l.update(65_000), LinkState::Engaged);
        l.set_peer_alive(false);
        assert_eq!(l.update(65_100), LinkState::Lost, "liveliness gone");
        assert_eq!(l.losses, 2);
    }

    #[test]
    fn a_stray_packet_after_a_loss_does_not_engage_the_link() {
        let mut l = LinkSupervisor::new(30_000, 10_000);
        l.set_hello(true);
        for t in (0..5_000).step_by(1_000) {
            l.on_valid_packet(t);
            assert_eq!(l.update(t).is_up(), t >= 2_000, "{t}");
        }
        assert_eq!(l.update(40_000), LinkState::Lost);
        // One packet a second later (a sample on the reliable link as the
        // best-effort one closed), then silence: the link stays lost, and
        // the loss is counted once.
        l.on_valid_packet(1_000_000);
        assert_eq!(l.update(1_000_000), LinkState::Lost);
        assert_eq!(l.update(1_020_000), LinkState::Lost);
        assert_eq!(l.update(1_040_000), LinkState::Lost);
        assert_eq!(l.losses, 1);
        // Packets farther apart than the watchdog never make a streak.
        for k in 1..10u64 {
            l.on_valid_packet(1_000_000 + k * 31_000);
            assert_eq!(l.update(1_000_000 + k * 31_000), LinkState::Lost, "{k}");
        }
        // A flow engages it again on its third packet.
        for (i, t) in [2_000_000u64, 2_001_000, 2_002_000].into_iter().enumerate() {
            l.on_valid_packet(t);
            assert_eq!(l.update(t).is_up(), i == 2, "{t}");
        }
        assert_eq!(l.losses, 1);
    }
}
